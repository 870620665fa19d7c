//! The one interpreter loop of the single-value evaluators.
//!
//! Point, interval, gradient and jet evaluation differ only in the number
//! type that flows through the registers; [`run`] walks the tape once for all
//! of them, so no evaluator can disagree with another on operands, immediates
//! or register use. (The batch evaluator has its own loop: it applies each op
//! to a whole slice.)

use crate::blobs::BlobSet;
use crate::noise::Noise;
use crate::tape::{box_distance, BinaryOp, BlendOp, Op, Tape, TapeParam, UnaryOp};

/// A number type the tape can be evaluated in.
pub trait TapeValue: Copy {
    /// What each of x, y, z is given as (a number, or an interval).
    type Input: Copy;
    /// A constant.
    fn constant(v: f64) -> Self;
    /// The input along `axis` (0, 1, 2) with value `v`.
    fn input(v: Self::Input, axis: usize) -> Self;
    /// A param: a number type of points takes its value, one of boxes its
    /// range, and either has a zero gradient (it does not vary with x, y, z).
    fn param(p: &TapeParam) -> Self;
    /// `op(self)`.
    fn unary(self, op: UnaryOp) -> Self;
    /// `op(self, b)`.
    fn binary(self, op: BinaryOp, b: Self) -> Self;
    /// `op(c, self)` if `imm_left`, else `op(self, c)`, for a constant `c`
    /// (by default through [`constant`](Self::constant) and
    /// [`binary`](Self::binary); a type may do less work).
    fn binary_imm(self, op: BinaryOp, c: f64, imm_left: bool) -> Self {
        let c = Self::constant(c);
        if imm_left {
            c.binary(op, self)
        } else {
            self.binary(op, c)
        }
    }
    /// `op(self, b, k)`.
    fn blend(self, op: BlendOp, b: Self, k: f64) -> Self;
    /// `noise(args)`.
    fn noise(noise: &Noise, args: [Self; 3]) -> Self;
    /// `blobs(args)`.
    fn blobs(set: &BlobSet, args: [Self; 3]) -> Self;
    /// The distance to the box of half extents `h` at `args`.
    fn box_sdf(h: [f64; 3], args: [Self; 3]) -> Self;
}

/// The value of `op` (an op of `tape`), reading registers through `reg`
/// and its params from `params` (the tape's own, or a part of their ranges).
#[inline(always)]
fn apply<T: TapeValue>(
    tape: &Tape,
    op: &Op,
    inputs: &[T::Input; 3],
    params: &[TapeParam],
    reg: impl Fn(u16) -> T,
) -> T {
    match *op {
        Op::Const { value, .. } => T::constant(value),
        Op::Param { index, .. } => T::param(&params[usize::from(index)]),
        Op::Input { axis, .. } => T::input(inputs[axis as usize], axis as usize),
        Op::Unary { op, a, .. } => reg(a).unary(op),
        Op::Binary { op, a, b, .. } => reg(a).binary(op, reg(b)),
        Op::BinaryImm {
            op, imm_left, a, imm, ..
        } => reg(a).binary_imm(op, imm, imm_left),
        Op::Blend { op, a, b, k, .. } => reg(a).blend(op, reg(b), k),
        Op::Noise { x, y, z, index, .. } => T::noise(&tape.noises()[index as usize], [reg(x), reg(y), reg(z)]),
        Op::Box { x, y, z, index, .. } => T::box_sdf(tape.boxes()[index as usize], [reg(x), reg(y), reg(z)]),
        Op::Blobs { x, y, z, index, .. } => T::blobs(&tape.blob_sets()[index as usize], [reg(x), reg(y), reg(z)]),
    }
}

/// The value of `op` (an op of `tape`) reading the register file `regs`:
/// one step of [`run`], for a caller that runs its own loop (the pruner
/// looks at an op's inputs before the op writes its output).
#[inline(always)]
pub fn apply_op<T: TapeValue>(tape: &Tape, op: &Op, inputs: &[T::Input; 3], regs: &[T]) -> T {
    apply(tape, op, inputs, tape.params(), |a| regs[usize::from(a)])
}

/// [`apply_op`] with the tape's params replaced by `params` (one for each).
#[inline(always)]
pub fn apply_op_with_params<T: TapeValue>(
    tape: &Tape,
    op: &Op,
    inputs: &[T::Input; 3],
    params: &[TapeParam],
    regs: &[T],
) -> T {
    apply(tape, op, inputs, params, |a| regs[usize::from(a)])
}

/// Runs `tape` on `inputs` in the register file `regs` (grown as needed),
/// calling `inspect(i, value)` after op `i`; returns the output.
pub fn run<T: TapeValue>(tape: &Tape, regs: &mut Vec<T>, inputs: [T::Input; 3], inspect: impl FnMut(usize, &T)) -> T {
    run_with_params(tape, regs, inputs, tape.params(), inspect)
}

/// [`run`] with the tape's params replaced by `params` (one for each): the
/// bound search runs a tape over parts of the params' ranges.
pub fn run_with_params<T: TapeValue>(
    tape: &Tape,
    regs: &mut Vec<T>,
    inputs: [T::Input; 3],
    params: &[TapeParam],
    mut inspect: impl FnMut(usize, &T),
) -> T {
    assert_eq!(params.len(), tape.params().len(), "one for each param");
    if regs.len() < tape.registers() {
        regs.resize(tape.registers(), T::constant(0.0));
    }
    for (i, op) in tape.ops().iter().enumerate() {
        let v = apply(tape, op, &inputs, params, |a| regs[a as usize]);
        inspect(i, &v);
        regs[op.out() as usize] = v;
    }
    regs[tape.output() as usize]
}

/// [`run`] on many inputs at once, op by op over all of them (`out[l]` is
/// the output for `inputs[l]`); `regs` holds `inputs.len()` lanes per
/// register. The same per-op code as [`run`], so the results are the same
/// bit for bit; the lanes of an op are independent, so the processor can
/// overlap them, and the op is decoded once for all.
pub fn run_lanes<T: TapeValue>(tape: &Tape, regs: &mut Vec<T>, inputs: &[[T::Input; 3]], out: &mut [T]) {
    let lanes = inputs.len();
    assert_eq!(out.len(), lanes, "one output per input");
    if regs.len() < tape.registers() * lanes {
        regs.resize(tape.registers() * lanes, T::constant(0.0));
    }
    for op in tape.ops() {
        let o = op.out() as usize * lanes;
        // Lane l reads and writes only lane l, so an op may overwrite its operand.
        for (l, input) in inputs.iter().enumerate() {
            let v = apply(tape, op, input, tape.params(), |a| regs[a as usize * lanes + l]);
            regs[o + l] = v;
        }
    }
    let o = tape.output() as usize * lanes;
    out.copy_from_slice(&regs[o..o + lanes]);
}

impl TapeValue for f64 {
    type Input = f64;
    fn constant(v: f64) -> f64 {
        v
    }
    fn input(v: f64, _axis: usize) -> f64 {
        v
    }
    fn param(p: &TapeParam) -> f64 {
        p.value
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
