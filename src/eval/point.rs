//! Evaluation at one point, in `f64`.

use crate::tape::{Op, Tape};

/// Evaluates a tape at single points; keeps its register file between calls.
pub struct PointEval<'a> {
    tape: &'a Tape,
    regs: Vec<f64>,
}

impl<'a> PointEval<'a> {
    /// An evaluator for `tape`.
    pub fn new(tape: &'a Tape) -> Self {
        PointEval {
            tape,
            regs: vec![0.0; tape.registers()],
        }
    }

    /// f at `p`.
    pub fn eval(&mut self, p: [f64; 3]) -> f64 {
        let r = &mut self.regs;
        for op in self.tape.ops() {
            let v = match *op {
                Op::Const { value, .. } => value,
                Op::Input { axis, .. } => p[axis as usize],
                Op::Unary { op, a, .. } => op.apply(r[a as usize]),
                Op::Binary { op, a, b, .. } => op.apply(r[a as usize], r[b as usize]),
                Op::BinaryImm {
                    op, imm_left, a, imm, ..
                } => {
                    if imm_left {
                        op.apply(imm, r[a as usize])
                    } else {
                        op.apply(r[a as usize], imm)
                    }
                }
                Op::Blend { op, a, b, k, .. } => op.apply(r[a as usize], r[b as usize], k),
                Op::Noise { x, y, z, index, .. } => {
                    self.tape.noises()[index as usize].value([r[x as usize], r[y as usize], r[z as usize]])
                }
                Op::Blobs { x, y, z, index, .. } => {
                    self.tape.blob_sets()[index as usize].value([r[x as usize], r[y as usize], r[z as usize]])
                }
            };
            r[op.out() as usize] = v;
        }
        r[self.tape.output() as usize]
    }
}
