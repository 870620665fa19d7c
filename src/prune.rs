//! Tape pruning: the tape of f specialised to a box, shorter and equal to f
//! at every point of the box.
//!
//! One interval pass over the box encloses every op's value. Where it proves
//! a `min`/`max` operand below (or above) the other everywhere in the box, or
//! the operands of `smin`/`smax` at least the blend width apart (where the
//! blend is a plain `min`/`max`), the op is that operand; a `min`/`max` with a
//! constant that always wins is that constant; a blob set whose supports all
//! miss the box is 0. What then no longer reaches the output is dropped and
//! registers are allocated again. The tracer prunes a sample's tape over the
//! sample's view volume, and its children prune the result further.
//!
//! Interval arithmetic encloses an op's values only where no NaN arises on
//! the way, so only *sound* values ([`SoundInterval`]) decide.
//!
//! Not pruned: noise octaves. An octave's value is never exactly zero, so
//! dropping one would change f; a pruned tape here is always exact.
//! Blob sets are not cut down to the blobs that meet the box either: each
//! point already visits only its index cell's blobs, and a subset would sum
//! the same terms in another order (and, for Blinn blobs, truncate
//! differently).

use crate::eval::{run, SoundInterval};
use crate::interval::Interval;
use crate::tape::{BinaryOp, BlendOp, Op, Reg, Registers, Tape};

/// What pruning found over a box.
#[derive(Debug)]
pub struct Pruned {
    /// The shorter tape, equal to the original at every point of the box;
    /// `None` when nothing could be removed.
    pub tape: Option<Tape>,
    /// An enclosure of f over the box, when it is sound (finite, and no
    /// NaN can arise in the box).
    pub range: Option<Interval>,
}

/// What becomes of one op of the original tape.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Fate {
    /// Kept, reading the values its inputs became.
    Keep,
    /// Equal, in the box, to the value of an earlier op.
    Same(u32),
    /// Equal, in the box, to a constant.
    Const(f64),
}

/// The fate of the first choice whose condition holds, else [`Fate::Keep`].
fn pick(choices: [(bool, Fate); 2]) -> Fate {
    choices.into_iter().find(|c| c.0).map_or(Fate::Keep, |c| c.1)
}

/// Reusable scratch space for pruning tapes (one per thread).
#[derive(Default)]
pub struct Pruner {
    regs: Vec<SoundInterval>,
    values: Vec<Interval>,
    sound: Vec<bool>,
    /// Per op, the op numbers of its inputs (`u32::MAX` past the last).
    args: Vec<[u32; 3]>,
    fate: Vec<Fate>,
    /// Per op, the op whose value it is once choices are followed.
    same: Vec<u32>,
    live: Vec<bool>,
}

impl Pruner {
    /// A pruner with empty scratch space.
    pub fn new() -> Self {
        Pruner::default()
    }

    /// `tape` specialised to the box `[lo, hi]`.
    pub fn prune(&mut self, tape: &Tape, lo: [f64; 3], hi: [f64; 3]) -> Pruned {
        let n = tape.len();
        self.number_inputs(tape);
        self.values.clear();
        self.sound.clear();
        let inputs = [0, 1, 2].map(|a| Interval::new(lo[a], hi[a]));
        let (values, sound) = (&mut self.values, &mut self.sound);
        run(tape, &mut self.regs, inputs, |_, v: &SoundInterval| {
            values.push(v.v);
            sound.push(v.sound);
        });
        self.fate.clear();
        for (i, op) in tape.ops().iter().enumerate() {
            let fate = self.decide(tape, i, op);
            self.fate.push(fate);
        }
        let root = n - 1;
        let range = self.sound[root].then_some(self.values[root]);
        // Follow choices to the op each value is, then mark what the output needs.
        self.same.clear();
        for i in 0..n {
            let s = match self.fate[i] {
                Fate::Same(j) => self.same[j as usize],
                _ => i as u32,
            };
            self.same.push(s);
        }
        let out = self.same[root] as usize;
        self.live.clear();
        self.live.resize(n, false);
        self.live[out] = true;
        let mut changed = out != root;
        for i in (0..=out).rev() {
            if !self.live[i] {
                changed = true;
                continue;
            }
            match self.fate[i] {
                Fate::Keep => {
                    for a in 0..3 {
                        let arg = self.args[i][a];
                        if arg != u32::MAX {
                            self.live[self.same[arg as usize] as usize] = true;
                        }
                    }
                }
                Fate::Const(_) => changed = true,
                Fate::Same(_) => unreachable!("a live op is its own value"),
            }
        }
        let tape = if changed { self.emit(tape, out) } else { None };
        Pruned { tape, range }
    }

    /// Fills `args`: for each op, the ops that wrote the registers it reads.
    fn number_inputs(&mut self, tape: &Tape) {
        let mut writer = vec![u32::MAX; tape.registers()];
        self.args.clear();
        for (i, op) in tape.ops().iter().enumerate() {
            let mut a = [u32::MAX; 3];
            for (slot, r) in a.iter_mut().zip(op.inputs()) {
                *slot = writer[r as usize];
            }
            self.args.push(a);
            writer[op.out() as usize] = i as u32;
        }
    }

    /// The op numbers of op `i`'s inputs.
    fn inputs_of(&self, i: usize) -> impl Iterator<Item = usize> + '_ {
        self.args[i].iter().take_while(|&&a| a != u32::MAX).map(|&a| a as usize)
    }

    /// The interval of op `i`'s `k`-th input.
    fn value(&self, i: usize, k: usize) -> Interval {
        self.values[self.args[i][k] as usize]
    }

    /// The fate of op `i`, from the sound intervals of its inputs.
    fn decide(&mut self, tape: &Tape, i: usize, op: &Op) -> Fate {
        let sound = |k: usize| self.sound[self.args[i][k] as usize];
        let arg = |k: usize| Fate::Same(self.args[i][k]);
        match *op {
            Op::Binary {
                op: op @ (BinaryOp::Min | BinaryOp::Max),
                ..
            } if sound(0) && sound(1) => {
                let (a, b) = (self.value(i, 0), self.value(i, 1));
                let (first, second) = match op {
                    BinaryOp::Min => (a.hi <= b.lo, b.hi <= a.lo),
                    _ => (a.lo >= b.hi, b.lo >= a.hi),
                };
                pick([(first, arg(0)), (second, arg(1))])
            }
            Op::BinaryImm {
                op: op @ (BinaryOp::Min | BinaryOp::Max),
                imm,
                ..
            } if sound(0) => {
                let a = self.value(i, 0);
                let (operand, constant) = match op {
                    BinaryOp::Min => (a.hi <= imm, a.lo >= imm),
                    _ => (a.lo >= imm, a.hi <= imm),
                };
                pick([(operand, arg(0)), (constant, Fate::Const(imm))])
            }
            Op::Blend { op, k, .. } if sound(0) && sound(1) => {
                // Where |a - b| >= k the blend is exactly min (smin) or max
                // (smax). The relative margin makes the float difference at
                // every point at least k: `fl(b - a) >= fl(b.lo - a.hi)` by
                // monotone rounding.
                let (a, b) = (self.value(i, 0), self.value(i, 1));
                let apart = |low: Interval, high: Interval| high.lo - low.hi >= k * (1.0 + 1e-9);
                let (first, second) = match op {
                    BlendOp::SMin => (apart(a, b), apart(b, a)),
                    BlendOp::SMax => (apart(b, a), apart(a, b)),
                };
                pick([(first, arg(0)), (second, arg(1))])
            }
            Op::Blobs { index, .. } if (0..3).all(sound) => {
                let lo = [0, 1, 2].map(|k| self.value(i, k).lo);
                let hi = [0, 1, 2].map(|k| self.value(i, k).hi);
                // No support meets the box: the sum is 0 at every point of it.
                if !tape.blob_sets()[index as usize].meets_any(lo, hi) {
                    Fate::Const(0.0)
                } else {
                    Fate::Keep
                }
            }
            _ => Fate::Keep,
        }
    }

    /// The tape of the live ops up to `out` (its output), registers allocated
    /// anew; `None` in the unlikely case that it needs more than 65 536.
    fn emit(&self, tape: &Tape, out: usize) -> Option<Tape> {
        let mut last_use = vec![u32::MAX; out + 1];
        for i in (0..=out).filter(|&i| self.live[i] && self.fate[i] == Fate::Keep) {
            for a in self.inputs_of(i) {
                last_use[self.same[a] as usize] = i as u32;
            }
        }
        let mut regs = Registers::new(last_use);
        let mut ops = Vec::new();
        let mut spans = Vec::new();
        for i in (0..=out).filter(|&i| self.live[i]) {
            let r = regs.take(i)?;
            let op = match self.fate[i] {
                Fate::Const(value) => Op::Const { out: r, value },
                _ => {
                    let mut inputs: [Reg; 3] = [0; 3];
                    for (slot, a) in inputs.iter_mut().zip(self.inputs_of(i)) {
                        *slot = regs.of(self.same[a] as usize);
                    }
                    tape.ops()[i].with_registers(r, inputs)
                }
            };
            ops.push(op);
            spans.push(tape.span(i));
            if self.fate[i] == Fate::Keep {
                regs.release(i, self.inputs_of(i).map(|a| self.same[a] as usize));
            }
        }
        Some(tape.with_ops(ops, spans, regs.count()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::compile::{compile_named, compile_source};
    use crate::eval::{suite::expr, suite::vm_tape, BatchEval};
    use crate::lipschitz::Rng;
    use proptest::prelude::*;

    fn tape_of(src: &str) -> Tape {
        compile_source(src).unwrap_or_else(|e| panic!("{src}: {e:?}")).tape
    }

    /// Points of the box: its corners, its centre and `n` random ones.
    fn points_in(lo: [f64; 3], hi: [f64; 3], rng: &mut Rng, n: usize) -> Vec<[f64; 3]> {
        let corners = (0..8).map(|c| [0, 1, 2].map(|a| if c >> a & 1 == 1 { hi[a] } else { lo[a] }));
        let centre = [0, 1, 2].map(|a| 0.5 * (lo[a] + hi[a]));
        corners
            .chain(std::iter::once(centre))
            .chain((0..n).map(|_| rng.point(lo, hi)))
            .collect()
    }

    fn eval_at(tape: &Tape, points: &[[f64; 3]]) -> Vec<f64> {
        let [xs, ys, zs] = [0, 1, 2].map(|a| points.iter().map(|p| p[a]).collect::<Vec<f64>>());
        let mut out = vec![0.0; points.len()];
        BatchEval::new(tape).eval(&xs, &ys, &zs, &mut out);
        out
    }

    /// Prunes `tape` over the box and checks, at points of the box, that the
    /// pruned tape gives exactly f and that a sound range holds f; then
    /// prunes the pruned tape over a sub-box and checks that too. Returns the
    /// pruned length.
    fn check_box(tape: &Tape, lo: [f64; 3], hi: [f64; 3], rng: &mut Rng, depth: u32) -> usize {
        let pruned = Pruner::new().prune(tape, lo, hi);
        let points = points_in(lo, hi, rng, 200);
        let full = eval_at(tape, &points);
        let short = pruned.tape.as_ref().unwrap_or(tape);
        assert!(short.len() <= tape.len());
        for ((p, &f), g) in points.iter().zip(&full).zip(eval_at(short, &points)) {
            assert!(
                f.to_bits() == g.to_bits() || f == g || (f.is_nan() && g.is_nan()),
                "at {p:?} in {lo:?}..{hi:?}: f = {f}, pruned {g}\n{}",
                short.disassemble()
            );
            if let Some(r) = pruned.range {
                assert!(r.lo <= f && f <= r.hi, "f = {f} outside the sound range {r:?}");
            }
        }
        if depth > 0 {
            let (a, b) = (rng.point(lo, hi), rng.point(lo, hi));
            let (sub_lo, sub_hi) = ([0, 1, 2].map(|i| a[i].min(b[i])), [0, 1, 2].map(|i| a[i].max(b[i])));
            check_box(short, sub_lo, sub_hi, rng, depth - 1);
        }
        short.len()
    }

    fn random_box(rng: &mut Rng, lo: [f64; 3], hi: [f64; 3]) -> ([f64; 3], [f64; 3]) {
        let c = rng.point(lo, hi);
        let w = [0, 1, 2].map(|a| (hi[a] - lo[a]) * 0.5 * rng.unit().powi(2));
        (
            [0, 1, 2].map(|a| (c[a] - w[a]).max(lo[a])),
            [0, 1, 2].map(|a| (c[a] + w[a]).min(hi[a])),
        )
    }

    #[test]
    fn pruned_example_tapes_equal_the_full_tape_in_their_boxes() {
        let mut rng = Rng::new(11);
        let mut shortened = 0;
        for entry in std::fs::read_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/examples")).unwrap() {
            let path = entry.unwrap().path();
            let text = std::fs::read_to_string(&path).unwrap();
            let surface = compile_named(&path.to_string_lossy(), &text).unwrap();
            let (lo, hi) = (surface.bounds.lo, surface.bounds.hi);
            for _ in 0..12 {
                let (l, h) = random_box(&mut rng, lo, hi);
                if check_box(&surface.tape, l, h, &mut rng, 2) < surface.tape.len() {
                    shortened += 1;
                }
            }
        }
        assert!(shortened > 10, "pruning shortened only {shortened} example tapes");
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 128, .. ProptestConfig::default() })]

        /// The property of the issue: every pruned tape equals the full tape
        /// inside its region (and in the regions of its own prunings).
        #[test]
        fn pruned_random_tapes_equal_the_full_tape_in_their_boxes(e in expr(), seed in 0u64..1000) {
            let tape = tape_of(&format!("surface {e};"));
            let mut rng = Rng::new(seed);
            let (lo, hi) = random_box(&mut rng, [-2.0; 3], [2.0; 3]);
            check_box(&tape, lo, hi, &mut rng, 2);
        }

        /// The same over random `.vm` tapes of every opcode.
        #[test]
        fn pruned_random_vm_tapes_equal_the_full_tape_in_their_boxes(text in vm_tape(), seed in 0u64..1000) {
            let tape = crate::compile::compile_vm(&text).expect("compiles").tape;
            let mut rng = Rng::new(seed);
            let (lo, hi) = random_box(&mut rng, [-2.0; 3], [2.0; 3]);
            check_box(&tape, lo, hi, &mut rng, 2);
        }
    }

    #[test]
    fn a_decided_union_keeps_one_side() {
        // Two spheres 4 apart: near the first, the second is never the min.
        let tape = tape_of("surface min(length(p) - 1, length(p - [4, 0, 0]) - 1);");
        let pruned = Pruner::new().prune(&tape, [-1.2; 3], [1.2; 3]);
        let short = pruned.tape.expect("the far sphere is pruned");
        assert!(short.len() < tape.len() / 2 + 2, "{}", short.disassemble());
        assert!(!short
            .ops()
            .iter()
            .any(|op| matches!(op, Op::Binary { op: BinaryOp::Min, .. })));
        // Between them, both matter: nothing to prune.
        assert!(Pruner::new()
            .prune(&tape, [1.5, -1.0, -1.0], [2.5, 1.0, 1.0])
            .tape
            .is_none());
        let range = pruned.range.expect("sound");
        assert!(range.lo <= -1.0 && range.hi >= 1.07);
    }

    #[test]
    fn blends_beyond_their_width_and_clamps_prune() {
        let tape = tape_of("surface smax(clamp(x, -1, 1), y - 5, 0.5) + smin(z, 3, 0.25);");
        let mut rng = Rng::new(5);
        let len = check_box(&tape, [2.0, 0.0, 0.0], [3.0, 1.0, 1.0], &mut rng, 0);
        // clamp is the constant 1, smax is its first operand, smin is z.
        let short = Pruner::new()
            .prune(&tape, [2.0, 0.0, 0.0], [3.0, 1.0, 1.0])
            .tape
            .unwrap();
        assert_eq!(len, short.len());
        assert!(
            !short.ops().iter().any(|op| matches!(op, Op::Blend { .. })),
            "{}",
            short.disassemble()
        );
    }

    #[test]
    fn possible_nans_decide_nothing() {
        // sqrt(x) is NaN for x < 0, where min(NaN, 5) = 5: the interval [0, 1]
        // of sqrt(x) must not prune the min to it.
        let tape = tape_of("surface min(sqrt(x), 5) - 2;");
        let mut rng = Rng::new(7);
        check_box(&tape, [-1.0, -1.0, -1.0], [1.0, 1.0, 1.0], &mut rng, 0);
        let pruned = Pruner::new().prune(&tape, [-1.0; 3], [1.0; 3]);
        assert!(pruned.tape.is_none() && pruned.range.is_none());
        // Where x > 0 it is sound, and the min goes.
        let pruned = Pruner::new().prune(&tape, [0.5, -1.0, -1.0], [1.0, 1.0, 1.0]);
        assert!(pruned.tape.is_some() && pruned.range.is_some());
    }

    #[test]
    fn blobs_out_of_reach_are_zero() {
        let src = "blobs b { kernel wyvill; blob [0, 0, 0] radius 1; blob [0.5, 0, 0] radius 1; } surface 0.5 - b(p);";
        let tape = tape_of(src);
        let far = Pruner::new().prune(&tape, [2.0, 2.0, 2.0], [3.0, 3.0, 3.0]);
        let short = far.tape.expect("no blob reaches the box");
        assert!(!short.ops().iter().any(|op| matches!(op, Op::Blobs { .. })));
        let range = far.range.unwrap();
        assert!(
            range.lo <= 0.5 && range.hi >= 0.5 && range.hi - range.lo < 1e-15,
            "{range:?}"
        );
        let mut rng = Rng::new(9);
        check_box(&tape, [-0.5, -0.5, -0.5], [2.0, 2.0, 2.0], &mut rng, 2);
    }
}
