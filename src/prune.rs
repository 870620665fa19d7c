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

use crate::eval::{apply_op, SoundInterval, TapeValue};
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
    /// Equal, in the box, to its `k`-th input.
    Input(usize),
    /// Equal, in the box, to a constant.
    Const(f64),
}

/// The fate of the first choice whose condition holds, else [`Fate::Keep`].
fn pick(choices: [(bool, Fate); 2]) -> Fate {
    let [(first, a), (second, b)] = choices;
    if first {
        a
    } else if second {
        b
    } else {
        Fate::Keep
    }
}

/// No op: an input slot past the last, or an op no live op reads.
const NONE: u32 = u32::MAX;
/// The `last_use` of the output op, which no op reads.
const OUTPUT: u32 = u32::MAX - 1;
/// In an op's first input slot: the op is a constant in the box.
const CONSTANT: u32 = u32::MAX - 2;

/// Reusable scratch space for pruning tapes (one per thread): every buffer
/// is kept from prune to prune, so a prune allocates only the tape it
/// returns.
#[derive(Default)]
pub struct Pruner {
    /// The interval register file.
    regs: Vec<SoundInterval>,
    /// Per register, the op whose value it holds in the box (decided
    /// choices followed).
    source: Vec<u32>,
    /// Per op, the ops its inputs are in the box ([`NONE`] past the last;
    /// [`CONSTANT`] first: the op is a constant there).
    args: Vec<[u32; 3]>,
    /// The ops that are constants in the box, in order, with their values.
    consts: Vec<(u32, f64)>,
    /// Per op, the last op of the pruned tape that reads it ([`NONE`]: not
    /// in the pruned tape; [`OUTPUT`]: its output).
    last_use: Vec<u32>,
}

impl Pruner {
    /// A pruner with empty scratch space.
    pub fn new() -> Self {
        Pruner::default()
    }

    /// `tape` specialised to the box `[lo, hi]`, in three linear passes:
    /// forward, the intervals and what each op is in the box; backward,
    /// which ops the output still needs; forward, those ops with registers
    /// allocated anew.
    pub fn prune(&mut self, tape: &Tape, lo: [f64; 3], hi: [f64; 3]) -> Pruned {
        let inputs = [0, 1, 2].map(|a| Interval::new(lo[a], hi[a]));
        self.decide_all(tape, inputs);
        let output = usize::from(tape.output());
        let out = self.source[output] as usize;
        let range = Some(self.regs[output]).filter(|v| v.sound).map(|v| v.v);
        let kept = self.mark_live(out);
        let constants = self.consts.iter().any(|&(i, _)| self.is_live(i as usize));
        let tape = if kept < tape.len() || constants {
            self.emit(tape, out, kept)
        } else {
            None
        };
        Pruned { tape, range }
    }

    /// The forward pass: encloses every op's value over the box and decides
    /// what it is there, with its inputs (`args`) already followed through
    /// earlier decisions.
    fn decide_all(&mut self, tape: &Tape, inputs: [Interval; 3]) {
        self.regs.resize(tape.registers(), SoundInterval::constant(0.0));
        self.source.resize(tape.registers(), NONE);
        self.args.clear();
        self.args.reserve(tape.len());
        self.consts.clear();
        for (i, op) in tape.ops().iter().enumerate() {
            let mut args = [NONE; 3];
            for (slot, r) in args.iter_mut().zip(op.inputs()) {
                *slot = self.source[usize::from(r)];
            }
            let source = match decide(tape, op, &self.regs) {
                Fate::Keep => i as u32,
                Fate::Input(k) => args[k],
                Fate::Const(c) => {
                    self.consts.push((i as u32, c));
                    args = [CONSTANT, NONE, NONE];
                    i as u32
                }
            };
            self.args.push(args);
            let out = usize::from(op.out());
            self.regs[out] = apply_op(tape, op, &inputs, &self.regs);
            self.source[out] = source;
        }
    }

    fn is_live(&self, i: usize) -> bool {
        self.last_use.get(i).is_some_and(|&u| u != NONE)
    }

    /// The backward pass from the output op `out`: sets `last_use` of every
    /// op the output needs, and returns how many there are.
    fn mark_live(&mut self, out: usize) -> usize {
        self.last_use.clear();
        self.last_use.resize(out + 1, NONE);
        self.last_use[out] = OUTPUT;
        let mut kept = 0;
        for i in (0..=out).rev() {
            if self.last_use[i] == NONE {
                continue;
            }
            kept += 1;
            for a in self.args[i].iter().take_while(|&&a| a < CONSTANT) {
                let u = &mut self.last_use[*a as usize];
                if *u == NONE {
                    *u = i as u32;
                }
            }
        }
        kept
    }

    /// The tape of the `kept` live ops up to `out` (its output), registers
    /// allocated anew: an op's register is taken before its inputs' are
    /// released, so that no output aliases an input. `None` in the
    /// unlikely case that it needs more than 65 536 registers.
    fn emit(&self, tape: &Tape, out: usize, kept: usize) -> Option<Tape> {
        // `Registers` reads `u32::MAX` as never read: the output, and the
        // ops left out (which it never sees).
        let last_use = self.last_use.iter().map(|&u| if u == OUTPUT { NONE } else { u });
        let mut regs = Registers::new(last_use.collect());
        let mut ops = Vec::with_capacity(kept);
        let mut spans = Vec::with_capacity(kept);
        let mut consts = self.consts.iter();
        for i in (0..=out).filter(|&i| self.last_use[i] != NONE) {
            let r = regs.take(i)?;
            let op = if self.args[i][0] == CONSTANT {
                let value = consts.find(|c| c.0 as usize == i).map_or(0.0, |c| c.1);
                Op::Const { out: r, value }
            } else {
                let args = self.args[i];
                let inputs = args.map(|a| if a < CONSTANT { regs.of(a as usize) } else { 0 });
                regs.release(i, args.iter().take_while(|&&a| a < CONSTANT).map(|&a| a as usize));
                tape.ops()[i].with_registers(r, inputs)
            };
            ops.push(op);
            spans.push(tape.span(i));
        }
        Some(tape.with_ops(ops, spans, regs.count()))
    }
}

/// The fate of `op` in the box, from the sound intervals of its inputs in
/// `regs` (read before the op writes its output).
fn decide(tape: &Tape, op: &Op, regs: &[SoundInterval]) -> Fate {
    let reg = |r: Reg| regs[usize::from(r)];
    let both = |a: Reg, b: Reg| (reg(a).sound && reg(b).sound).then(|| (reg(a).v, reg(b).v));
    match *op {
        Op::Binary {
            op: op @ (BinaryOp::Min | BinaryOp::Max),
            a,
            b,
            ..
        } => {
            let Some((a, b)) = both(a, b) else { return Fate::Keep };
            let (first, second) = match op {
                BinaryOp::Min => (a.hi <= b.lo, b.hi <= a.lo),
                _ => (a.lo >= b.hi, b.lo >= a.hi),
            };
            pick([(first, Fate::Input(0)), (second, Fate::Input(1))])
        }
        Op::BinaryImm {
            op: op @ (BinaryOp::Min | BinaryOp::Max),
            a,
            imm,
            ..
        } if reg(a).sound => {
            let a = reg(a).v;
            let (operand, constant) = match op {
                BinaryOp::Min => (a.hi <= imm, a.lo >= imm),
                _ => (a.lo >= imm, a.hi <= imm),
            };
            pick([(operand, Fate::Input(0)), (constant, Fate::Const(imm))])
        }
        Op::Blend { op, a, b, k, .. } => {
            // Where |a - b| >= k the blend is exactly min (smin) or max
            // (smax). The relative margin makes the float difference at
            // every point at least k: `fl(b - a) >= fl(b.lo - a.hi)` by
            // monotone rounding.
            let Some((a, b)) = both(a, b) else { return Fate::Keep };
            let apart = |low: Interval, high: Interval| high.lo - low.hi >= k * (1.0 + 1e-9);
            let (first, second) = match op {
                BlendOp::SMin => (apart(a, b), apart(b, a)),
                BlendOp::SMax => (apart(b, a), apart(a, b)),
            };
            pick([(first, Fate::Input(0)), (second, Fate::Input(1))])
        }
        Op::Blobs { x, y, z, index, .. } if [x, y, z].iter().all(|&r| reg(r).sound) => {
            let lo = [x, y, z].map(|r| reg(r).v.lo);
            let hi = [x, y, z].map(|r| reg(r).v.hi);
            // No support meets the box: the sum is 0 at every point of it.
            if tape.blob_sets()[index as usize].meets_any(lo, hi) {
                Fate::Keep
            } else {
                Fate::Const(0.0)
            }
        }
        _ => Fate::Keep,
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

    /// A tape over a param's range is pruned by the range: what it keeps
    /// is f at every value of it. In the second file only the value (the
    /// top of the range) would let the second branch go.
    #[test]
    fn pruning_by_a_range_holds_at_every_value_of_it() {
        let (lo, hi) = ([-0.5; 3], [0.5; 3]);
        let points = points_in(lo, hi, &mut Rng::new(3), 50);
        for (src, shorter) in [
            ("param a = 0.5 in [0, 1]; surface min(length(p) - a, x + 3 + a);", true),
            ("param a = 1 in [0, 1]; surface min(length(p) - 1, x + 2 * a);", false),
        ] {
            let crate::compile::RangeBound::Tape(tape) = compile_source(src).unwrap().range_bound else {
                panic!("{src}: no tape over the range")
            };
            let pruned = Pruner::new().prune(&tape, lo, hi).tape;
            assert_eq!(pruned.is_some(), shorter, "{src}");
            let short = pruned.as_ref().unwrap_or(&tape);
            for a in [0.0, 0.3, 1.0] {
                let (full, short) = (tape.with_param_values(&[a]), short.with_param_values(&[a]));
                assert_eq!(eval_at(&full, &points), eval_at(&short, &points), "{src} at a = {a}");
            }
        }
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
