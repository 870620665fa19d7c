//! Evaluators of a [`Tape`](crate::tape::Tape), named by what they compute on:
//!
//! | evaluator | input | output |
//! | --- | --- | --- |
//! | [`PointEval`] | one point | f |
//! | [`BatchEval`] | slices of x, y, z | f per point (the tracers' hot path) |
//! | [`IntervalEval`] | a box | an interval holding f over the box |
//! | [`GradEval`] | one point, or slices | f and its gradient (forward mode) |
//! | [`eval_grads_with_registers`] | slices of x, y, z | f and its gradient per point, in batches (shading normals) |
//! | [`SoundInterval`] (through [`run`]) | a box | an interval holding f, and whether it is sound |
//!
//! All of them share the per-op semantics of [`crate::tape`] (`apply`) or of
//! the number types ([`Interval`](crate::interval::Interval), [`Grad`]), so the
//! evaluators cannot disagree on what an op means.

mod batch;
mod grad;
mod grad_batch;
mod interval;
mod point;
#[cfg(test)]
pub(crate) mod suite;
mod value;

pub use batch::{eval_with_registers, BatchEval, LANES};
pub use grad::{eval_grad_with_registers, Grad, GradEval};
pub use grad_batch::{eval_grads_with_registers, GradRegisters, BATCH};
pub(crate) use interval::box_interval;
pub use interval::{IntervalEval, SoundInterval};
pub use point::PointEval;
pub use value::{apply_op, apply_op_with_params, run, run_lanes, run_with_params, TapeValue};
