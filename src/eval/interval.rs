//! Evaluation over a box with interval arithmetic: a sound enclosure of f.

use crate::interval::Interval;
use crate::tape::{BinaryOp, BlendOp, Op, Tape, UnaryOp};

/// Evaluates a tape over axis-aligned boxes.
pub struct IntervalEval<'a> {
    tape: &'a Tape,
    regs: Vec<Interval>,
}

impl UnaryOp {
    /// The op over an interval (sound: holds `apply` of every point).
    pub fn apply_interval(self, a: Interval) -> Interval {
        match self {
            UnaryOp::Neg => a.neg(),
            UnaryOp::Abs => a.abs(),
            UnaryOp::Sqrt => a.sqrt(),
            UnaryOp::Square => a.square(),
            UnaryOp::Exp => a.exp(),
            UnaryOp::Sin => a.sin(),
            UnaryOp::Cos => a.cos(),
        }
    }
}

impl BinaryOp {
    /// The op over intervals (sound).
    pub fn apply_interval(self, a: Interval, b: Interval) -> Interval {
        match self {
            BinaryOp::Add => a.add(b),
            BinaryOp::Sub => a.sub(b),
            BinaryOp::Mul => a.mul(b),
            BinaryOp::Div => a.div(b),
            BinaryOp::Min => a.min(b),
            BinaryOp::Max => a.max(b),
            BinaryOp::Hypot => a.square().add(b.square()).sqrt(),
        }
    }
}

impl BlendOp {
    /// The op over intervals (sound): the blend lies between
    /// `min - k/4` and `min` (smin), or `max` and `max + k/4` (smax), and the
    /// correction `h^2 / 4k` is bounded with `h = max(k - |a - b|, 0)`.
    pub fn apply_interval(self, a: Interval, b: Interval, k: f64) -> Interval {
        let (a, b) = match self {
            BlendOp::SMin => (a, b),
            BlendOp::SMax => (a.neg(), b.neg()),
        };
        let d = a.sub(b).abs();
        let h = Interval::point(k).sub(d).max(Interval::point(0.0));
        let corr = h.square().mul(Interval::point(0.25).div(Interval::point(k)));
        let r = a.min(b).sub(corr);
        match self {
            BlendOp::SMin => r,
            BlendOp::SMax => r.neg(),
        }
    }
}

impl<'a> IntervalEval<'a> {
    /// An evaluator for `tape`.
    pub fn new(tape: &'a Tape) -> Self {
        IntervalEval {
            tape,
            regs: vec![Interval::point(0.0); tape.registers()],
        }
    }

    /// An interval holding f at every point of the box `[lo, hi]`.
    pub fn eval(&mut self, lo: [f64; 3], hi: [f64; 3]) -> Interval {
        let r = &mut self.regs;
        for op in self.tape.ops() {
            let v = match *op {
                Op::Const { value, .. } => Interval::point(value),
                Op::Input { axis, .. } => Interval::new(lo[axis as usize], hi[axis as usize]),
                Op::Unary { op, a, .. } => op.apply_interval(r[a as usize]),
                Op::Binary { op, a, b, .. } => op.apply_interval(r[a as usize], r[b as usize]),
                Op::BinaryImm {
                    op, imm_left, a, imm, ..
                } => {
                    let c = Interval::point(imm);
                    if imm_left {
                        op.apply_interval(c, r[a as usize])
                    } else {
                        op.apply_interval(r[a as usize], c)
                    }
                }
                Op::Blend { op, a, b, k, .. } => op.apply_interval(r[a as usize], r[b as usize], k),
                Op::Noise { x, y, z, index, .. } => {
                    let (l, h) = corners([r[x as usize], r[y as usize], r[z as usize]]);
                    self.tape.noises()[index as usize].range(l, h)
                }
                Op::Blobs { x, y, z, index, .. } => {
                    let (l, h) = corners([r[x as usize], r[y as usize], r[z as usize]]);
                    self.tape.blob_sets()[index as usize].range(l, h)
                }
            };
            r[op.out() as usize] = v;
        }
        r[self.tape.output() as usize]
    }
}

/// The box spanned by three intervals.
pub(crate) fn corners(v: [Interval; 3]) -> ([f64; 3], [f64; 3]) {
    (v.map(|i| i.lo), v.map(|i| i.hi))
}
