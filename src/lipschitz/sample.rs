//! Empirical max |grad f|: random samples plus local hill climbing. A lower
//! bound of the true maximum, used to judge (never to make) a bound.

use crate::eval::{Grad, GradEval};
use crate::tape::Tape;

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

/// |grad f| at `p` (see [`sample_norm`]).
fn grad_norm(eval: &mut GradEval, p: [f64; 3]) -> f64 {
    sample_norm(&eval.eval(p))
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

/// The largest |grad f| found at `samples` random points of the box, then
/// improved by hill climbing from the best few of them.
pub fn empirical_max_gradient(tape: &Tape, lo: [f64; 3], hi: [f64; 3], samples: usize, seed: u64) -> f64 {
    let mut eval = GradEval::new(tape);
    let mut rng = Rng::new(seed);
    let mut best: Vec<(f64, [f64; 3])> = Vec::new();
    const KEEP: usize = 16;
    for _ in 0..samples.max(1) {
        let p = rng.point(lo, hi);
        let n = grad_norm(&mut eval, p);
        if best.len() < KEEP || n > best[best.len() - 1].0 {
            best.push((n, p));
            best.sort_by(|a, b| b.0.total_cmp(&a.0));
            best.truncate(KEEP);
        }
    }
    let diag = (0..3).map(|i| (hi[i] - lo[i]).powi(2)).sum::<f64>().sqrt();
    let mut max = best.first().map_or(0.0, |b| b.0);
    for (mut n, mut p) in best {
        let mut radius = 0.05 * diag;
        for _ in 0..200 {
            let q = [0, 1, 2].map(|i| (p[i] + radius * (2.0 * rng.unit() - 1.0)).clamp(lo[i], hi[i]));
            let m = grad_norm(&mut eval, q);
            if m > n {
                n = m;
                p = q;
            } else {
                radius *= 0.93;
            }
            if radius < 1e-9 * diag {
                break;
            }
        }
        max = max.max(n);
    }
    max
}
