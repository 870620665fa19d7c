//! Evaluation at one point, in `f64`.

use super::value::run;
use crate::tape::Tape;

/// Evaluates a tape at single points; keeps its register file between calls.
pub struct PointEval<'a> {
    tape: &'a Tape,
    regs: Vec<f64>,
}

impl<'a> PointEval<'a> {
    /// An evaluator for `tape`.
    pub fn new(tape: &'a Tape) -> Self {
        PointEval { tape, regs: Vec::new() }
    }

    /// f at `p`.
    pub fn eval(&mut self, p: [f64; 3]) -> f64 {
        run(self.tape, &mut self.regs, p, |_, _| {})
    }
}
