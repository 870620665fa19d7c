//! Evaluation over slices of points, structure of arrays.
//!
//! The points go through the tape in chunks of 4, 8, 16 or [`LANES`]: each
//! register holds one fixed-width array, and each instruction of
//! [`Tape::code`] is one dispatch and then a fixed-length loop that the
//! compiler turns into a few vector instructions. A fixed width has no loop
//! prologue or remainder, so a chunk of 8 points costs little more than one
//! point; the width follows the number of points so that few lanes go
//! unused (BENCHMARKS.md, "Batch evaluation").

use crate::tape::{box_distance, max_nan, min_nan, Code, Instr, Tape};

/// The widest chunk: points per pass over the tape.
pub const LANES: usize = 32;

/// Evaluates a tape over many points at once.
pub struct BatchEval<'a> {
    tape: &'a Tape,
    regs: Vec<f64>,
}

impl<'a> BatchEval<'a> {
    /// An evaluator for `tape`.
    pub fn new(tape: &'a Tape) -> Self {
        BatchEval { tape, regs: Vec::new() }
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
    if regs.len() < tape.registers() * LANES {
        regs.resize(tape.registers() * LANES, 0.0);
    }
    let wide = has_avx2();
    let mut start = 0;
    while start < out.len() {
        let n = (out.len() - start).min(LANES);
        let end = start + n;
        let chunk = Chunk {
            tape,
            xs: &xs[start..end],
            ys: &ys[start..end],
            zs: &zs[start..end],
            out: &mut out[start..end],
        };
        match n {
            1..=4 => chunk.run::<4>(regs, wide),
            5..=8 => chunk.run::<8>(regs, wide),
            9..=16 => chunk.run::<16>(regs, wide),
            _ => chunk.run::<LANES>(regs, wide),
        }
        start = end;
    }
}

/// Up to `W` points and where their values go.
struct Chunk<'a> {
    tape: &'a Tape,
    xs: &'a [f64],
    ys: &'a [f64],
    zs: &'a [f64],
    out: &'a mut [f64],
}

impl Chunk<'_> {
    /// Runs the tape on the chunk with registers of `W` lanes; lanes past the
    /// chunk's points compute from zeros and are not read.
    fn run<const W: usize>(self, regs: &mut [f64], wide: bool) {
        let (regs, _) = regs.as_chunks_mut::<W>();
        let regs = &mut regs[..self.tape.registers()];
        let mut inputs = [[0.0; W]; 3];
        for (lane, src) in inputs.iter_mut().zip([self.xs, self.ys, self.zs]) {
            lane[..src.len()].copy_from_slice(src);
        }
        if wide {
            // SAFETY: `run_avx2` only differs from `run_code` in being
            // compiled for AVX2, and `has_avx2` checked that this CPU has
            // it. Measured gain: BENCHMARKS.md, "Batch evaluation".
            #[cfg(target_arch = "x86_64")]
            unsafe {
                run_avx2(self.tape, regs, &inputs)
            };
        } else {
            run_code(self.tape, regs, &inputs);
        }
        let n = self.out.len();
        self.out.copy_from_slice(&regs[usize::from(self.tape.output())][..n]);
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

/// [`run_code`] compiled with 4-wide f64 vectors. Rust never contracts
/// `a * b + c` into a fused multiply-add, so results are bit-identical to the
/// baseline build: only the vector width changes.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn run_avx2<const W: usize>(tape: &Tape, regs: &mut [[f64; W]], inputs: &[[f64; W]; 3]) {
    run_code(tape, regs, inputs)
}

/// `out = f(a)` lane by lane.
#[inline(always)]
fn unary<const W: usize>(regs: &mut [[f64; W]], i: &Instr, f: impl Fn(f64) -> f64) {
    let a = regs[usize::from(i.a)];
    let o = &mut regs[usize::from(i.out)];
    for k in 0..W {
        o[k] = f(a[k]);
    }
}

/// `out = f(a, b)` lane by lane.
#[inline(always)]
fn binary<const W: usize>(regs: &mut [[f64; W]], i: &Instr, f: impl Fn(f64, f64) -> f64) {
    let (a, b) = (regs[usize::from(i.a)], regs[usize::from(i.b)]);
    let o = &mut regs[usize::from(i.out)];
    for k in 0..W {
        o[k] = f(a[k], b[k]);
    }
}

#[inline(always)]
fn run_code<const W: usize>(tape: &Tape, regs: &mut [[f64; W]], inputs: &[[f64; W]; 3]) {
    for i in tape.code() {
        let c = i.imm;
        match i.code {
            Code::Const => regs[usize::from(i.out)] = [c; W],
            Code::X => regs[usize::from(i.out)] = inputs[0],
            Code::Y => regs[usize::from(i.out)] = inputs[1],
            Code::Z => regs[usize::from(i.out)] = inputs[2],
            Code::Neg => unary(regs, i, |x| -x),
            Code::Abs => unary(regs, i, f64::abs),
            Code::Sqrt => unary(regs, i, f64::sqrt),
            Code::Square => unary(regs, i, |x| x * x),
            Code::Unary(op) => unary(regs, i, |x| op.apply(x)),
            Code::Add => binary(regs, i, |x, y| x + y),
            Code::Sub => binary(regs, i, |x, y| x - y),
            Code::Mul => binary(regs, i, |x, y| x * y),
            Code::Div => binary(regs, i, |x, y| x / y),
            Code::Min => binary(regs, i, min_nan),
            Code::Max => binary(regs, i, max_nan),
            Code::Hypot => binary(regs, i, |x, y| (x * x + y * y).sqrt()),
            Code::Binary(op) => binary(regs, i, |x, y| op.apply(x, y)),
            Code::AddImm => unary(regs, i, |x| x + c),
            Code::MulImm => unary(regs, i, |x| x * c),
            Code::SubImm => unary(regs, i, |x| x - c),
            Code::ImmSub => unary(regs, i, |x| c - x),
            Code::DivImm => unary(regs, i, |x| x / c),
            Code::ImmDiv => unary(regs, i, |x| c / x),
            Code::MinImm => unary(regs, i, |x| min_nan(x, c)),
            Code::ImmMin => unary(regs, i, |x| min_nan(c, x)),
            Code::MaxImm => unary(regs, i, |x| max_nan(x, c)),
            Code::ImmMax => unary(regs, i, |x| max_nan(c, x)),
            Code::BinaryImm(op) => unary(regs, i, |x| op.apply(x, c)),
            Code::ImmBinary(op) => unary(regs, i, |x| op.apply(c, x)),
            Code::Blend(op) => binary(regs, i, |x, y| op.apply(x, y, c)),
            Code::Box(index) => {
                let h = tape.boxes()[usize::from(index)];
                let [x, y, z] = [i.a, i.b, i.c].map(|r| regs[usize::from(r)]);
                let o = &mut regs[usize::from(i.out)];
                for k in 0..W {
                    o[k] = box_distance([x[k], y[k], z[k]], h);
                }
            }
            Code::Noise(index) => {
                let [x, y, z] = [i.a, i.b, i.c].map(|r| regs[usize::from(r)]);
                tape.noises()[usize::from(index)].eval_batch(&x, &y, &z, &mut regs[usize::from(i.out)]);
            }
            Code::Blobs(index) => {
                let [x, y, z] = [i.a, i.b, i.c].map(|r| regs[usize::from(r)]);
                tape.blob_sets()[usize::from(index)].eval_batch(&x, &y, &z, &mut regs[usize::from(i.out)]);
            }
        }
    }
}
