//! Evaluation over slices of points, structure of arrays.
//!
//! Each register holds [`BATCH`] values; an op is dispatched once per batch
//! and then runs a tight loop over the batch that the compiler vectorises.
//! That pays the interpreter's dispatch cost once per op per `BATCH` points.

use crate::tape::{box_distance, compare, max_nan, min_nan, BinaryOp, Op, Tape};

/// Points per batch. Each register then holds 256 f64 (2 KiB), which keeps
/// the register file of typical tapes in L1/L2 while amortising dispatch.
pub const BATCH: usize = 256;

/// Evaluates a tape over many points at once.
pub struct BatchEval<'a> {
    tape: &'a Tape,
    regs: Vec<f64>,
}

impl<'a> BatchEval<'a> {
    /// An evaluator for `tape`.
    pub fn new(tape: &'a Tape) -> Self {
        BatchEval {
            tape,
            regs: vec![0.0; tape.registers() * BATCH],
        }
    }

    /// `out[i] = f(xs[i], ys[i], zs[i])`. All slices must have one length.
    pub fn eval(&mut self, xs: &[f64], ys: &[f64], zs: &[f64], out: &mut [f64]) {
        eval_with_registers(self.tape, &mut self.regs, xs, ys, zs, out);
    }
}

/// [`BatchEval::eval`] with a caller-owned register file (grown as needed),
/// for callers that keep one buffer per thread across tapes.
pub fn eval_with_registers(tape: &Tape, regs: &mut Vec<f64>, xs: &[f64], ys: &[f64], zs: &[f64], out: &mut [f64]) {
    assert!(xs.len() == ys.len() && ys.len() == zs.len() && zs.len() == out.len());
    if regs.len() < tape.registers() * BATCH {
        regs.resize(tape.registers() * BATCH, 0.0);
    }
    let wide = has_avx2();
    let mut start = 0;
    while start < out.len() {
        let end = (start + BATCH).min(out.len());
        let (x, y, z) = (&xs[start..end], &ys[start..end], &zs[start..end]);
        if wide {
            // SAFETY: `eval_chunk_avx2` only differs from `eval_chunk` in
            // being compiled for AVX2, and `has_avx2` checked that this CPU
            // has it. Measured gain: see BENCHMARKS.md (batch evaluation).
            #[cfg(target_arch = "x86_64")]
            unsafe {
                eval_chunk_avx2(tape, regs, x, y, z)
            };
        } else {
            eval_chunk(tape, regs, x, y, z);
        }
        let o = tape.output() as usize * BATCH;
        out[start..end].copy_from_slice(&regs[o..o + end - start]);
        start = end;
    }
}

/// True when the CPU runs AVX2 (cached by the standard library after the first call).
fn has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// [`eval_chunk`] compiled with 4-wide f64 vectors. Rust never contracts
/// `a * b + c` into a fused multiply-add, so results are bit-identical to the
/// baseline build: only the vector width changes.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn eval_chunk_avx2(tape: &Tape, regs: &mut [f64], xs: &[f64], ys: &[f64], zs: &[f64]) {
    eval_chunk(tape, regs, xs, ys, zs)
}

#[inline(always)]
fn eval_chunk(tape: &Tape, regs: &mut [f64], xs: &[f64], ys: &[f64], zs: &[f64]) {
    {
        let n = xs.len();
        for op in tape.ops() {
            match *op {
                Op::Const { out, value } => reg_mut(regs, out as usize, n).fill(value),
                Op::Input { out, axis } => {
                    let src = [xs, ys, zs][axis as usize];
                    reg_mut(regs, out as usize, n).copy_from_slice(src);
                }
                Op::Unary { op, out, a } => {
                    let (o, a) = split1(regs, out as usize, a as usize, n);
                    map1(o, a, |v| op.apply(v));
                }
                Op::Binary { op, out, a, b } => {
                    let (o, a, b) = split2(regs, out as usize, a as usize, b as usize, n);
                    binary(op, o, a, b);
                }
                Op::BinaryImm {
                    op,
                    imm_left,
                    out,
                    a,
                    imm,
                } => {
                    let (o, a) = split1(regs, out as usize, a as usize, n);
                    binary_imm(op, imm_left, o, a, imm);
                }
                Op::Blend { op, out, a, b, k } => {
                    let (o, a, b) = split2(regs, out as usize, a as usize, b as usize, n);
                    for ((o, &a), &b) in o.iter_mut().zip(a).zip(b) {
                        *o = op.apply(a, b, k);
                    }
                }
                Op::Noise { out, x, y, z, index } => {
                    let (o, [x, y, z]) = split3(regs, out as usize, [x, y, z], n);
                    tape.noises()[index as usize].eval_batch(x, y, z, o);
                }
                Op::Box { out, x, y, z, index } => {
                    let h = tape.boxes()[index as usize];
                    let (o, [x, y, z]) = split3(regs, out as usize, [x, y, z], n);
                    for (i, o) in o.iter_mut().enumerate() {
                        *o = box_distance([x[i], y[i], z[i]], h);
                    }
                }
                Op::Blobs { out, x, y, z, index } => {
                    let (o, [x, y, z]) = split3(regs, out as usize, [x, y, z], n);
                    tape.blob_sets()[index as usize].eval_batch(x, y, z, o);
                }
            }
        }
    }
}

/// Dispatches on the op outside the loop so each loop is monomorphic.
#[inline(always)]
fn binary(op: BinaryOp, o: &mut [f64], a: &[f64], b: &[f64]) {
    match op {
        BinaryOp::Add => map2(o, a, b, |x, y| x + y),
        BinaryOp::Sub => map2(o, a, b, |x, y| x - y),
        BinaryOp::Mul => map2(o, a, b, |x, y| x * y),
        BinaryOp::Div => map2(o, a, b, |x, y| x / y),
        BinaryOp::Min => map2(o, a, b, min_nan),
        BinaryOp::Max => map2(o, a, b, max_nan),
        BinaryOp::Hypot => map2(o, a, b, |x, y| (x * x + y * y).sqrt()),
        BinaryOp::Compare => map2(o, a, b, compare),
        BinaryOp::Atan2 => map2(o, a, b, f64::atan2),
        BinaryOp::Mod | BinaryOp::And | BinaryOp::Or => map2(o, a, b, |x, y| op.apply(x, y)),
    }
}

#[inline(always)]
fn binary_imm(op: BinaryOp, imm_left: bool, o: &mut [f64], a: &[f64], c: f64) {
    match (op, imm_left) {
        (BinaryOp::Add, _) => map1(o, a, |x| x + c),
        (BinaryOp::Mul, _) => map1(o, a, |x| x * c),
        // Operands in order: at a tie of zeros min and max give their second.
        (BinaryOp::Min, false) => map1(o, a, |x| min_nan(x, c)),
        (BinaryOp::Min, true) => map1(o, a, |x| min_nan(c, x)),
        (BinaryOp::Max, false) => map1(o, a, |x| max_nan(x, c)),
        (BinaryOp::Max, true) => map1(o, a, |x| max_nan(c, x)),
        (BinaryOp::Hypot, _) => map1(o, a, |x| (x * x + c * c).sqrt()),
        (BinaryOp::Sub, false) => map1(o, a, |x| x - c),
        (BinaryOp::Sub, true) => map1(o, a, |x| c - x),
        (BinaryOp::Div, false) => map1(o, a, |x| x / c),
        (BinaryOp::Div, true) => map1(o, a, |x| c / x),
        (BinaryOp::Compare, false) => map1(o, a, |x| compare(x, c)),
        (BinaryOp::Compare, true) => map1(o, a, |x| compare(c, x)),
        (BinaryOp::Atan2, false) => map1(o, a, |x| x.atan2(c)),
        (BinaryOp::Atan2, true) => map1(o, a, |x| c.atan2(x)),
        (BinaryOp::Mod | BinaryOp::And | BinaryOp::Or, false) => map1(o, a, |x| op.apply(x, c)),
        (BinaryOp::Mod | BinaryOp::And | BinaryOp::Or, true) => map1(o, a, |x| op.apply(c, x)),
    }
}

#[inline(always)]
fn map1(o: &mut [f64], a: &[f64], f: impl Fn(f64) -> f64) {
    for (o, &a) in o.iter_mut().zip(a) {
        *o = f(a);
    }
}

#[inline(always)]
fn map2(o: &mut [f64], a: &[f64], b: &[f64], f: impl Fn(f64, f64) -> f64) {
    for ((o, &a), &b) in o.iter_mut().zip(a).zip(b) {
        *o = f(a, b);
    }
}

#[inline(always)]
fn reg_mut(regs: &mut [f64], r: usize, n: usize) -> &mut [f64] {
    &mut regs[r * BATCH..r * BATCH + n]
}

/// Register `out` mutably and register `a` (`a != out`) shared.
#[inline(always)]
fn split1(regs: &mut [f64], out: usize, a: usize, n: usize) -> (&mut [f64], &[f64]) {
    let (o, [a]) = split3(regs, out, [a], n);
    (o, a)
}

/// Register `out` mutably and registers `a`, `b` (both `!= out`) shared.
#[inline(always)]
fn split2(regs: &mut [f64], out: usize, a: usize, b: usize, n: usize) -> (&mut [f64], &[f64], &[f64]) {
    let (o, [a, b]) = split3(regs, out, [a, b], n);
    (o, a, b)
}

/// Register `out` mutably and `N` input registers (none equal to `out`,
/// which the scheduler guarantees) shared.
#[inline(always)]
fn split3<const N: usize>(
    regs: &mut [f64],
    out: usize,
    inputs: [impl Into<usize>; N],
    n: usize,
) -> (&mut [f64], [&[f64]; N]) {
    let (below, rest) = regs.split_at_mut(out * BATCH);
    let (o, above) = rest.split_at_mut(BATCH);
    let (below, above): (&[f64], &[f64]) = (below, above);
    let ins = inputs.map(|r| {
        let r: usize = r.into();
        debug_assert_ne!(r, out, "an op's output aliases its input");
        if r < out {
            &below[r * BATCH..r * BATCH + n]
        } else {
            &above[(r - out - 1) * BATCH..(r - out - 1) * BATCH + n]
        }
    });
    (&mut o[..n], ins)
}
