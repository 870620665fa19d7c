//! Evaluation over a box with interval arithmetic: a sound enclosure of f.

use super::value::{run, TapeValue};
use crate::blobs::BlobSet;
use crate::interval::Interval;
use crate::noise::Noise;
use crate::tape::{BinaryOp, BlendOp, Tape, TapeParam, UnaryOp};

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
            UnaryOp::Ln => a.ln(),
            UnaryOp::Sin => a.sin(),
            UnaryOp::Cos => a.cos(),
            UnaryOp::Tan => a.tan(),
            UnaryOp::Asin => a.asin(),
            UnaryOp::Acos => a.acos(),
            UnaryOp::Atan => a.atan(),
            UnaryOp::Floor | UnaryOp::Ceil | UnaryOp::Round => a.step(|x| self.apply(x)),
            UnaryOp::Not => a.not(),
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
            BinaryOp::Compare => a.compare(b),
            BinaryOp::Atan2 => a.atan2(b),
            BinaryOp::Mod => a.rem_euclid(b),
            BinaryOp::And => a.and(b),
            BinaryOp::Or => a.or(b),
            BinaryOp::Fold => a.fold(b),
            BinaryOp::PolarX(n) => Interval::polar_fold(a, b, n).0,
            BinaryOp::PolarZ(n) => Interval::polar_fold(a, b, n).1,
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

impl TapeValue for Interval {
    type Input = Interval;
    fn constant(v: f64) -> Interval {
        Interval::point(v)
    }
    fn input(v: Interval, _axis: usize) -> Interval {
        v
    }
    fn param(p: &TapeParam) -> Interval {
        Interval::new(p.low, p.high)
    }
    fn unary(self, op: UnaryOp) -> Interval {
        op.apply_interval(self)
    }
    fn binary(self, op: BinaryOp, b: Interval) -> Interval {
        op.apply_interval(self, b)
    }
    fn blend(self, op: BlendOp, b: Interval, k: f64) -> Interval {
        op.apply_interval(self, b, k)
    }
    fn noise(noise: &Noise, args: [Interval; 3]) -> Interval {
        let (l, h) = corners(args);
        noise.range(l, h)
    }
    fn blobs(set: &BlobSet, args: [Interval; 3]) -> Interval {
        let (l, h) = corners(args);
        set.range(l, h)
    }
    fn box_sdf(h: [f64; 3], args: [Interval; 3]) -> Interval {
        box_interval(h, args)
    }
}

/// An interval that also says whether it is *sound*: finite, with no NaN on
/// the way to it anywhere in the box. Interval arithmetic encloses an op's
/// values only where no NaN arises: the interval square root drops the
/// negative part of its argument, and an op may turn a NaN back into a
/// number (a blob set at NaN coordinates is 0), so `b([sqrt(x), y, z])`
/// where `x < 0` need not lie in its interval. Only a sound interval proves
/// where f is or is not 0. An op is
/// sound when its inputs are, it cannot make a NaN itself (a square root,
/// logarithm, arc sine or arc cosine of a value possibly outside its
/// domain, a remainder by a divisor possibly 0; a quotient by an interval
/// holding 0 is the whole line, not finite) and its interval is finite.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SoundInterval {
    /// The enclosure (of f's values where no NaN arises).
    pub v: Interval,
    /// Whether it is sound.
    pub sound: bool,
}

impl SoundInterval {
    fn of(v: Interval, inputs_sound: bool) -> SoundInterval {
        SoundInterval {
            v,
            sound: inputs_sound && v.lo.is_finite() && v.hi.is_finite(),
        }
    }

    /// True when f surely keeps one sign (is never 0) all over the box.
    pub fn one_signed(self) -> bool {
        self.sound && (self.v.lo > 0.0 || self.v.hi < 0.0)
    }
}

impl TapeValue for SoundInterval {
    type Input = Interval;
    fn constant(v: f64) -> SoundInterval {
        SoundInterval::of(Interval::point(v), true)
    }
    fn input(v: Interval, _axis: usize) -> SoundInterval {
        SoundInterval::of(v, true)
    }
    fn param(p: &TapeParam) -> SoundInterval {
        SoundInterval::of(Interval::new(p.low, p.high), true)
    }
    fn unary(self, op: UnaryOp) -> SoundInterval {
        let makes_nan = match op {
            UnaryOp::Sqrt | UnaryOp::Ln => self.v.lo < 0.0,
            UnaryOp::Asin | UnaryOp::Acos => self.v.lo < -1.0 || self.v.hi > 1.0,
            _ => false,
        };
        SoundInterval::of(op.apply_interval(self.v), self.sound && !makes_nan)
    }
    fn binary(self, op: BinaryOp, b: SoundInterval) -> SoundInterval {
        // A remainder by 0 is NaN, and so is a fold of period 0.
        let makes_nan = matches!(op, BinaryOp::Mod | BinaryOp::Fold) && b.v.contains(0.0);
        SoundInterval::of(op.apply_interval(self.v, b.v), self.sound && b.sound && !makes_nan)
    }
    fn blend(self, op: BlendOp, b: SoundInterval, k: f64) -> SoundInterval {
        SoundInterval::of(op.apply_interval(self.v, b.v, k), self.sound && b.sound)
    }
    fn noise(noise: &Noise, args: [SoundInterval; 3]) -> SoundInterval {
        SoundInterval::of(Interval::noise(noise, args.map(|a| a.v)), args.iter().all(|a| a.sound))
    }
    fn blobs(set: &BlobSet, args: [SoundInterval; 3]) -> SoundInterval {
        SoundInterval::of(Interval::blobs(set, args.map(|a| a.v)), args.iter().all(|a| a.sound))
    }
    fn box_sdf(h: [f64; 3], args: [SoundInterval; 3]) -> SoundInterval {
        SoundInterval::of(Interval::box_sdf(h, args.map(|a| a.v)), args.iter().all(|a| a.sound))
    }
}

impl<'a> IntervalEval<'a> {
    /// An evaluator for `tape`.
    pub fn new(tape: &'a Tape) -> Self {
        IntervalEval { tape, regs: Vec::new() }
    }

    /// An interval holding f at every point of the box `[lo, hi]`.
    pub fn eval(&mut self, lo: [f64; 3], hi: [f64; 3]) -> Interval {
        let inputs = [0, 1, 2].map(|i| Interval::new(lo[i], hi[i]));
        run(self.tape, &mut self.regs, inputs, |_, _| {})
    }
}

/// The box distance over intervals, from its formula (sound).
pub(crate) fn box_interval(h: [f64; 3], v: [Interval; 3]) -> Interval {
    let zero = Interval::point(0.0);
    let q = [0, 1, 2].map(|i| v[i].abs().sub(Interval::point(h[i])));
    let o = q.map(|c| c.max(zero).square());
    let len = o[0].add(o[1]).add(o[2]).sqrt();
    len.add(q[0].max(q[1]).max(q[2]).min(zero))
}

/// The box spanned by three intervals.
pub(crate) fn corners(v: [Interval; 3]) -> ([f64; 3], [f64; 3]) {
    (v.map(|i| i.lo), v.map(|i| i.hi))
}
