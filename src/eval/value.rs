//! The one interpreter loop of the single-value evaluators.
//!
//! Point, interval, gradient and jet evaluation differ only in the number
//! type that flows through the registers; [`run`] walks the tape once for all
//! of them, so no evaluator can disagree with another on operands, immediates
//! or register use. (The batch evaluator has its own loop: it applies each op
//! to a whole slice.)

use crate::blobs::BlobSet;
use crate::noise::Noise;
use crate::tape::{box_distance, BinaryOp, BlendOp, Op, Tape, UnaryOp};

/// A number type the tape can be evaluated in.
pub trait TapeValue: Copy {
    /// What each of x, y, z is given as (a number, or an interval).
    type Input: Copy;
    /// A constant.
    fn constant(v: f64) -> Self;
    /// The input along `axis` (0, 1, 2) with value `v`.
    fn input(v: Self::Input, axis: usize) -> Self;
    /// `op(self)`.
    fn unary(self, op: UnaryOp) -> Self;
    /// `op(self, b)`.
    fn binary(self, op: BinaryOp, b: Self) -> Self;
    /// `op(self, b, k)`.
    fn blend(self, op: BlendOp, b: Self, k: f64) -> Self;
    /// `noise(args)`.
    fn noise(noise: &Noise, args: [Self; 3]) -> Self;
    /// `blobs(args)`.
    fn blobs(set: &BlobSet, args: [Self; 3]) -> Self;
    /// The distance to the box of half extents `h` at `args`.
    fn box_sdf(h: [f64; 3], args: [Self; 3]) -> Self;
}

/// Runs `tape` on `inputs` in the register file `regs` (grown as needed),
/// calling `inspect(i, value)` after op `i`; returns the output.
pub fn run<T: TapeValue>(
    tape: &Tape,
    regs: &mut Vec<T>,
    inputs: [T::Input; 3],
    mut inspect: impl FnMut(usize, &T),
) -> T {
    if regs.len() < tape.registers() {
        regs.resize(tape.registers(), T::constant(0.0));
    }
    let r = regs;
    for (i, op) in tape.ops().iter().enumerate() {
        let v = match *op {
            Op::Const { value, .. } => T::constant(value),
            Op::Input { axis, .. } => T::input(inputs[axis as usize], axis as usize),
            Op::Unary { op, a, .. } => r[a as usize].unary(op),
            Op::Binary { op, a, b, .. } => r[a as usize].binary(op, r[b as usize]),
            Op::BinaryImm {
                op, imm_left, a, imm, ..
            } => {
                let c = T::constant(imm);
                if imm_left {
                    c.binary(op, r[a as usize])
                } else {
                    r[a as usize].binary(op, c)
                }
            }
            Op::Blend { op, a, b, k, .. } => r[a as usize].blend(op, r[b as usize], k),
            Op::Noise { x, y, z, index, .. } => T::noise(
                &tape.noises()[index as usize],
                [r[x as usize], r[y as usize], r[z as usize]],
            ),
            Op::Box { x, y, z, index, .. } => T::box_sdf(
                tape.boxes()[index as usize],
                [r[x as usize], r[y as usize], r[z as usize]],
            ),
            Op::Blobs { x, y, z, index, .. } => T::blobs(
                &tape.blob_sets()[index as usize],
                [r[x as usize], r[y as usize], r[z as usize]],
            ),
        };
        inspect(i, &v);
        r[op.out() as usize] = v;
    }
    r[tape.output() as usize]
}

impl TapeValue for f64 {
    type Input = f64;
    fn constant(v: f64) -> f64 {
        v
    }
    fn input(v: f64, _axis: usize) -> f64 {
        v
    }
    fn unary(self, op: UnaryOp) -> f64 {
        op.apply(self)
    }
    fn binary(self, op: BinaryOp, b: f64) -> f64 {
        op.apply(self, b)
    }
    fn blend(self, op: BlendOp, b: f64, k: f64) -> f64 {
        op.apply(self, b, k)
    }
    fn noise(noise: &Noise, args: [f64; 3]) -> f64 {
        noise.value(args)
    }
    fn blobs(set: &BlobSet, args: [f64; 3]) -> f64 {
        set.value(args)
    }
    fn box_sdf(h: [f64; 3], args: [f64; 3]) -> f64 {
        box_distance(args, h)
    }
}
