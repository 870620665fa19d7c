//! Gradients over slices of points, structure of arrays: the batch
//! evaluator's layout for forward-mode differentiation.
//!
//! Each register holds [`BATCH`] values and the three partials of each, as
//! four arrays; an op is dispatched once per batch and its loop over the
//! points is monomorphic (each arm below passes its op as a constant, so
//! the shared per-op rules of [`Grad`] fold to straight-line code the
//! compiler vectorises). The rules are [`Grad`]'s own (`unary_slope`,
//! `binary_slopes`, blend weights, the chain rule of vector functions), in
//! the same float operations, so the results equal [`GradEval`]'s bit for
//! bit.
//!
//! [`GradEval`]: super::GradEval

use super::grad::{binary_slopes, unary_slope, Grad};
use crate::tape::{box_distance, box_gradient, BinaryOp, Op, Tape, UnaryOp};

/// Points per batch: each register holds 4 x 256 f64 (8 KiB).
pub const BATCH: usize = 256;

/// One register: values and partials of up to [`BATCH`] points.
#[derive(Clone)]
struct Lanes {
    v: [f64; BATCH],
    d: [[f64; BATCH]; 3],
}

impl Default for Lanes {
    fn default() -> Lanes {
        Lanes {
            v: [0.0; BATCH],
            d: [[0.0; BATCH]; 3],
        }
    }
}

/// The register file of [`eval_grads_with_registers`] (empty until used;
/// one per thread can serve every tape).
#[derive(Clone, Default)]
pub struct GradRegisters {
    lanes: Vec<Lanes>,
}

/// `out[i]` = f and its gradient at `(xs[i], ys[i], zs[i])`, in batches of
/// [`BATCH`], with a caller-owned register file (grown as needed).
pub fn eval_grads_with_registers(
    tape: &Tape,
    regs: &mut GradRegisters,
    xs: &[f64],
    ys: &[f64],
    zs: &[f64],
    out: &mut [Grad],
) {
    assert!(xs.len() == ys.len() && ys.len() == zs.len() && zs.len() == out.len());
    let regs = &mut regs.lanes;
    if regs.len() < tape.registers() {
        regs.resize(tape.registers(), Lanes::default());
    }
    let mut start = 0;
    while start < out.len() {
        let end = (start + BATCH).min(out.len());
        let inputs = [&xs[start..end], &ys[start..end], &zs[start..end]];
        eval_chunk(tape, regs, inputs);
        let o = &regs[tape.output() as usize];
        for (i, g) in out[start..end].iter_mut().enumerate() {
            *g = Grad {
                v: o.v[i],
                d: [o.d[0][i], o.d[1][i], o.d[2][i]],
            };
        }
        start = end;
    }
}

/// Register `out` mutably and the registers `ins` (none equal to `out`,
/// which the scheduler guarantees) shared.
#[inline(always)]
fn split<const N: usize>(regs: &mut [Lanes], out: usize, ins: [u16; N]) -> (&mut Lanes, [&Lanes; N]) {
    let (below, rest) = regs.split_at_mut(out);
    let (o, above) = rest.split_first_mut().expect("the output register exists");
    let ins = ins.map(|r| {
        let r = r as usize;
        debug_assert_ne!(r, out, "an op's output aliases its input");
        if r < out {
            &below[r]
        } else {
            &above[r - out - 1]
        }
    });
    (o, ins)
}

/// `o = op(a)` over the first `n` points, `op` a constant after inlining.
#[inline(always)]
fn unary(op: UnaryOp, o: &mut Lanes, a: &Lanes, n: usize) {
    for i in 0..n {
        let x = a.v[i];
        let v = op.apply(x);
        let s = unary_slope(op, x, v);
        o.v[i] = v;
        for k in 0..3 {
            o.d[k][i] = a.d[k][i] * s;
        }
    }
}

/// `o = op(a, b)` over the first `n` points.
#[inline(always)]
fn binary(op: BinaryOp, o: &mut Lanes, a: &Lanes, b: &Lanes, n: usize) {
    for i in 0..n {
        let (x, y) = (a.v[i], b.v[i]);
        let (sa, sb) = binary_slopes(op, x, y);
        o.v[i] = op.apply(x, y);
        for k in 0..3 {
            o.d[k][i] = a.d[k][i] * sa + b.d[k][i] * sb;
        }
    }
}

/// `o = op(a, c)` (or `op(c, a)` if `left`) for the constant `c`, as
/// [`Grad`] computes it: `c` is a constant with zero partials.
#[inline(always)]
fn binary_imm(op: BinaryOp, left: bool, o: &mut Lanes, a: &Lanes, c: f64, n: usize) {
    for i in 0..n {
        let x = a.v[i];
        let (v, sa, sc) = if left {
            let (sc, sa) = binary_slopes(op, c, x);
            (op.apply(c, x), sa, sc)
        } else {
            let (sa, sc) = binary_slopes(op, x, c);
            (op.apply(x, c), sa, sc)
        };
        o.v[i] = v;
        for k in 0..3 {
            // The constant's partial is 0; `0 * sc` is kept (NaN where sc is
            // infinite), and the sum is the same in either order.
            o.d[k][i] = a.d[k][i] * sa + 0.0 * sc;
        }
    }
}

/// Calls `f` with the unary op `$op` as a constant of its variant.
macro_rules! each_unary {
    ($op:expr, $f:expr) => {
        match $op {
            UnaryOp::Neg => $f(UnaryOp::Neg),
            UnaryOp::Abs => $f(UnaryOp::Abs),
            UnaryOp::Sqrt => $f(UnaryOp::Sqrt),
            UnaryOp::Square => $f(UnaryOp::Square),
            UnaryOp::Exp => $f(UnaryOp::Exp),
            UnaryOp::Ln => $f(UnaryOp::Ln),
            UnaryOp::Sin => $f(UnaryOp::Sin),
            UnaryOp::Cos => $f(UnaryOp::Cos),
            UnaryOp::Tan => $f(UnaryOp::Tan),
            UnaryOp::Asin => $f(UnaryOp::Asin),
            UnaryOp::Acos => $f(UnaryOp::Acos),
            UnaryOp::Atan => $f(UnaryOp::Atan),
            UnaryOp::Floor => $f(UnaryOp::Floor),
            UnaryOp::Ceil => $f(UnaryOp::Ceil),
            UnaryOp::Round => $f(UnaryOp::Round),
            UnaryOp::Not => $f(UnaryOp::Not),
        }
    };
}

/// Calls `f` with the binary op `$op` as a constant of its variant.
macro_rules! each_binary {
    ($op:expr, $f:expr) => {
        match $op {
            BinaryOp::Add => $f(BinaryOp::Add),
            BinaryOp::Sub => $f(BinaryOp::Sub),
            BinaryOp::Mul => $f(BinaryOp::Mul),
            BinaryOp::Div => $f(BinaryOp::Div),
            BinaryOp::Min => $f(BinaryOp::Min),
            BinaryOp::Max => $f(BinaryOp::Max),
            BinaryOp::Hypot => $f(BinaryOp::Hypot),
            BinaryOp::Compare => $f(BinaryOp::Compare),
            BinaryOp::Atan2 => $f(BinaryOp::Atan2),
            BinaryOp::Mod => $f(BinaryOp::Mod),
            BinaryOp::And => $f(BinaryOp::And),
            BinaryOp::Or => $f(BinaryOp::Or),
            BinaryOp::Fold => $f(BinaryOp::Fold),
            BinaryOp::PolarX(n) => $f(BinaryOp::PolarX(n)),
            BinaryOp::PolarZ(n) => $f(BinaryOp::PolarZ(n)),
        }
    };
}

#[inline(always)]
fn eval_chunk(tape: &Tape, regs: &mut [Lanes], inputs: [&[f64]; 3]) {
    let n = inputs[0].len();
    for op in tape.ops() {
        match *op {
            Op::Const { out, value } => constant(regs, out, value, n),
            Op::Param { out, index } => constant(regs, out, tape.params()[usize::from(index)].value, n),
            Op::Input { out, axis } => {
                let o = &mut regs[out as usize];
                o.v[..n].copy_from_slice(inputs[axis as usize]);
                for (k, d) in o.d.iter_mut().enumerate() {
                    d[..n].fill(if k == axis as usize { 1.0 } else { 0.0 });
                }
            }
            Op::Unary { op, out, a } => {
                let (o, [a]) = split(regs, out as usize, [a]);
                each_unary!(op, |op| unary(op, o, a, n));
            }
            Op::Binary { op, out, a, b } => {
                let (o, [a, b]) = split(regs, out as usize, [a, b]);
                each_binary!(op, |op| binary(op, o, a, b, n));
            }
            Op::BinaryImm {
                op,
                imm_left,
                out,
                a,
                imm,
            } => {
                let (o, [a]) = split(regs, out as usize, [a]);
                each_binary!(op, |op| binary_imm(op, imm_left, o, a, imm, n));
            }
            Op::Blend { op, out, a, b, k } => {
                let (o, [a, b]) = split(regs, out as usize, [a, b]);
                for i in 0..n {
                    let (x, y) = (a.v[i], b.v[i]);
                    let s = op.weight(x, y, k);
                    o.v[i] = op.apply(x, y, k);
                    for c in 0..3 {
                        o.d[c][i] = a.d[c][i] * s + b.d[c][i] * (1.0 - s);
                    }
                }
            }
            Op::Noise { out, x, y, z, index } => {
                let noise = &tape.noises()[index as usize];
                vector(regs, out, [x, y, z], n, |p| noise.value_grad(p));
            }
            Op::Box { out, x, y, z, index } => {
                let h = tape.boxes()[index as usize];
                vector(regs, out, [x, y, z], n, |p| (box_distance(p, h), box_gradient(p, h)));
            }
            Op::Blobs { out, x, y, z, index } => {
                let set = &tape.blob_sets()[index as usize];
                vector(regs, out, [x, y, z], n, |p| set.value_grad(p));
            }
        }
    }
}

/// `o = value` with a zero gradient.
#[inline(always)]
fn constant(regs: &mut [Lanes], out: u16, value: f64, n: usize) {
    let o = &mut regs[out as usize];
    o.v[..n].fill(value);
    for d in &mut o.d {
        d[..n].fill(0.0);
    }
}

/// `o = g(args)` for a function `g` of a vector giving its value and
/// gradient, by the chain rule (as [`Grad::vector`]).
#[inline(always)]
fn vector(regs: &mut [Lanes], out: u16, args: [u16; 3], n: usize, g: impl Fn([f64; 3]) -> (f64, [f64; 3])) {
    let (o, [x, y, z]) = split(regs, out as usize, args);
    let args = [x, y, z];
    for i in 0..n {
        let (v, dg) = g([x.v[i], y.v[i], z.v[i]]);
        o.v[i] = v;
        for k in 0..3 {
            o.d[k][i] = dg[0] * args[0].d[k][i] + dg[1] * args[1].d[k][i] + dg[2] * args[2].d[k][i];
        }
    }
}
