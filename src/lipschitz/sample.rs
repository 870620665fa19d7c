//! Empirical max |grad f|: random samples plus local hill climbing. A lower
//! bound of the true maximum, used to judge (never to make) a bound.

use crate::eval::{eval_grads_with_registers, Grad, GradRegisters};
use crate::tape::{Tape, TapeParam};
use rayon::prelude::*;

/// A small deterministic generator (SplitMix64), so reports are repeatable.
#[derive(Clone, Debug)]
pub struct Rng(u64);

impl Rng {
    /// A generator from a seed.
    pub fn new(seed: u64) -> Rng {
        Rng(seed)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform point of the box.
    pub fn point(&mut self, lo: [f64; 3], hi: [f64; 3]) -> [f64; 3] {
        [0, 1, 2].map(|i| lo[i] + (hi[i] - lo[i]) * self.unit())
    }
}

/// Values of `params` to sample gradients at, one value per param in
/// each setting: all at their low ends, all at their middles, all at their
/// high ends, then `mixed` settings of random points of each range (a fixed
/// seed). Fixed points of the ranges, not the compiled values, so what is
/// found is the same whatever values are given.
pub fn param_settings(params: &[TapeParam], mixed: usize) -> Vec<Vec<f64>> {
    let mut rng = Rng::new(1);
    let mut settings: Vec<Vec<f64>> = [0.0, 0.5, 1.0]
        .iter()
        .map(|&t| params.iter().map(|p| p.at(t)).collect())
        .collect();
    for _ in 0..mixed {
        settings.push(params.iter().map(|p| p.at(rng.unit())).collect());
    }
    settings
}

/// The |grad f| a sample counts: 0 where f or it is NaN or infinite (f is
/// undefined there, and the partials of what is defined are not its).
pub(crate) fn sample_norm(g: &Grad) -> f64 {
    let n = g.norm();
    if n.is_finite() && g.v.is_finite() {
        n
    } else {
        0.0
    }
}

/// Candidates kept from the random samples for hill climbing.
const KEEP: usize = 16;

/// Hill-climbing steps from each candidate.
const CLIMB_STEPS: usize = 200;

/// Random points drawn and evaluated at a time: bounded memory for any
/// number of samples, and long enough to keep every thread busy.
const BLOCK: usize = 1 << 16;

/// Most points per parallel job (a few batches of the gradient evaluator);
/// fewer where that would leave a thread idle.
const JOB: usize = 1024;

/// What random samples of a box found: the largest |grad f| (after hill
/// climbing), and at how many of the random points f was defined.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GradientSample {
    /// The largest |grad f| found (0 where f is nowhere defined).
    pub max: f64,
    /// Random points where f is a number (not NaN).
    pub defined: usize,
    /// Random points drawn.
    pub samples: usize,
}

/// Random points drawn by default for the empirical max |grad f|: `imp
/// check`'s, and the one `imp render` and `imp view` suggest a bound from
/// where the automatic bound is unbounded. One count for both, so that the
/// suggestion is what `imp check` finds (see [`empirical_max`]).
pub const SAMPLES: usize = 10_000;

/// The empirical max |grad f| over the box, as `imp check` reports it and
/// `imp render` and `imp view` suggest a bound from it: the
/// [`sample_gradients`] of `samples` random points (seed 1), its `max` raised
/// to `found`, the largest |grad f| a bound search sampled, where that is
/// larger.
pub fn empirical_max(tape: &Tape, lo: [f64; 3], hi: [f64; 3], samples: usize, found: f64) -> GradientSample {
    let mut s = sample_gradients(tape, lo, hi, samples, 1);
    s.max = s.max.max(found);
    s
}

/// [`GradientSample`] of `samples` random points of the box (at least 1).
///
/// The points are drawn in order from one generator and evaluated in
/// batches on all threads ([`eval_grads_with_registers`], bit for bit the
/// point evaluator's values), so the result is the same on any number of
/// threads. The climbs run side by side, one batch of [`KEEP`] points a
/// step, each drawing from its own generator seeded from the first.
pub fn sample_gradients(tape: &Tape, lo: [f64; 3], hi: [f64; 3], samples: usize, seed: u64) -> GradientSample {
    let mut rng = Rng::new(seed);
    let samples = samples.max(1);
    let (best, defined) = best_samples(tape, lo, hi, samples, &mut rng);
    let max = best.first().map_or(0.0, |b| b.0);
    GradientSample {
        max: max.max(climb(tape, lo, hi, best, &mut rng)),
        defined,
        samples,
    }
}

/// The [`KEEP`] largest |grad f| of `samples` points drawn from `rng`, with
/// their points, largest first (ties: the earlier drawn first), and how many
/// points had f defined.
fn best_samples(
    tape: &Tape,
    lo: [f64; 3],
    hi: [f64; 3],
    samples: usize,
    rng: &mut Rng,
) -> (Vec<(f64, [f64; 3])>, usize) {
    let mut best: Vec<(f64, [f64; 3])> = Vec::with_capacity(KEEP + 1);
    let mut defined = 0;
    let mut left = samples;
    while left > 0 {
        let points: Vec<[f64; 3]> = (0..left.min(BLOCK)).map(|_| rng.point(lo, hi)).collect();
        left -= points.len();
        for ((n, d), p) in norms(tape, &points).into_iter().zip(points) {
            defined += usize::from(d);
            if best.len() < KEEP || n > best[best.len() - 1].0 {
                let at = best.partition_point(|b| b.0 >= n);
                best.insert(at, (n, p));
                best.truncate(KEEP);
            }
        }
    }
    (best, defined)
}

/// Random local search about each candidate: a step to a random point
/// within `radius` is taken when |grad f| grows there, and `radius` shrinks
/// after each step that is not. The largest |grad f| reached.
fn climb(tape: &Tape, lo: [f64; 3], hi: [f64; 3], starts: Vec<(f64, [f64; 3])>, rng: &mut Rng) -> f64 {
    let diag = (0..3).map(|i| (hi[i] - lo[i]).powi(2)).sum::<f64>().sqrt();
    struct Climb {
        n: f64,
        p: [f64; 3],
        radius: f64,
        rng: Rng,
    }
    let mut climbs: Vec<Climb> = starts
        .into_iter()
        .map(|(n, p)| Climb {
            n,
            p,
            radius: 0.05 * diag,
            rng: Rng::new(rng.next_u64()),
        })
        .collect();
    for _ in 0..CLIMB_STEPS {
        climbs.retain(|c| c.radius >= 1e-9 * diag);
        if climbs.is_empty() {
            break;
        }
        let trials: Vec<[f64; 3]> = climbs
            .iter_mut()
            .map(|c| [0, 1, 2].map(|i| (c.p[i] + c.radius * (2.0 * c.rng.unit() - 1.0)).clamp(lo[i], hi[i])))
            .collect();
        for ((c, q), (m, _)) in climbs.iter_mut().zip(&trials).zip(norms(tape, &trials)) {
            if m > c.n {
                (c.n, c.p) = (m, *q);
            } else {
                c.radius *= 0.93;
            }
        }
    }
    climbs.iter().map(|c| c.n).fold(0.0, f64::max)
}

/// [`sample_norm`] at each point, and whether f is defined (not NaN)
/// there, in parallel jobs of at most [`JOB`] points.
fn norms(tape: &Tape, points: &[[f64; 3]]) -> Vec<(f64, bool)> {
    let mut out = vec![(0.0, false); points.len()];
    let job = points.len().div_ceil(rayon::current_num_threads()).clamp(8, JOB);
    out.par_chunks_mut(job)
        .zip(points.par_chunks(job))
        .for_each_init(GradRegisters::default, |regs, (out, points)| {
            let [xs, ys, zs] = [0, 1, 2].map(|a| points.iter().map(|p| p[a]).collect::<Vec<f64>>());
            let mut grads = vec![Grad::constant(0.0); points.len()];
            eval_grads_with_registers(tape, regs, &xs, &ys, &zs, &mut grads);
            for (o, g) in out.iter_mut().zip(&grads) {
                *o = (sample_norm(g), !g.v.is_nan());
            }
        });
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::compile::compile_source;
    use crate::eval::GradEval;

    fn tape(src: &str) -> Tape {
        compile_source(src).expect("compiles").tape
    }

    const BOX: ([f64; 3], [f64; 3]) = ([-1.0; 3], [1.0; 3]);

    #[test]
    fn the_kept_samples_are_the_largest_in_the_order_drawn() {
        // A reference: every point by the point evaluator, a stable sort.
        let check = |src: &str, samples: usize| {
            let t = tape(src);
            let (lo, hi) = BOX;
            let mut rng = Rng::new(7);
            let points: Vec<[f64; 3]> = (0..samples).map(|_| rng.point(lo, hi)).collect();
            let mut eval = GradEval::new(&t);
            let mut want: Vec<(f64, [f64; 3])> = points.iter().map(|&p| (sample_norm(&eval.eval(p)), p)).collect();
            want.sort_by(|a, b| b.0.total_cmp(&a.0));
            want.truncate(KEEP);
            let (got, _) = best_samples(&t, lo, hi, samples, &mut Rng::new(7));
            assert_eq!(got, want, "{src}");
        };
        check("surface x * x * y - sin(3 * z) + x * z * z;", 3 * BLOCK + 5);
        // Every norm ties (and one is undefined): the first drawn are kept.
        check("surface x + y;", 100);
        check("surface sqrt(x) + y;", 100);
    }

    #[test]
    fn the_climb_reaches_the_maximum_and_not_beyond() {
        // |grad f| = sqrt(9 x^4 + 1), largest (sqrt 10) on the faces x = +-1.
        let t = tape("bounds [-1, -1, -1] .. [1, 1, 1]; surface x ^ 3 + y;");
        let (lo, hi) = BOX;
        let max = 10f64.sqrt();
        let found = sample_gradients(&t, lo, hi, 20, 3).max;
        assert!(found >= 0.9999 * max && found <= max * (1.0 + 1e-12), "{found}");
        // Few samples found less than the climb does from them.
        let mut rng = Rng::new(3);
        let sampled = best_samples(&t, lo, hi, 20, &mut rng).0[0].0;
        assert!(sampled < 0.999 * max, "{sampled}: the climb is not tested");
    }

    #[test]
    fn the_points_where_f_is_defined_are_counted() {
        let (lo, hi) = BOX;
        let count = |src: &str| sample_gradients(&tape(src), lo, hi, 1000, 1);
        // sqrt(x) is defined on half of the box, NaN elsewhere; 0/0 nowhere.
        let half = count("surface sqrt(x) + y;");
        assert_eq!(half.samples, 1000);
        assert!((400..600).contains(&half.defined), "{half:?}");
        assert_eq!(count("surface 0 / 0 + x;").defined, 0);
        assert_eq!(count("surface sqrt(-1 - x * x) + y;").defined, 0);
        let everywhere = count("surface 1 / x;");
        assert_eq!(everywhere.defined, 1000, "infinite is defined: {everywhere:?}");
    }

    #[test]
    fn the_result_is_the_same_on_any_number_of_threads() {
        let t = tape("surface sin(5 * x) * cos(4 * y) + z * z * x;");
        let (lo, hi) = BOX;
        let on = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .expect("a pool");
            pool.install(|| empirical_max(&t, lo, hi, 50_000, 0.0).max)
        };
        let one = on(1);
        assert!(one > 0.0);
        for threads in [2, 3, 8] {
            assert_eq!(on(threads).to_bits(), one.to_bits(), "{threads} threads");
        }
    }
}
