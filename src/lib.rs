//! imp: implicit surfaces from a small language to a progressive render.
//!
//! The pipeline, one module a stage: [`lang`] (grammar, syntax tree, errors
//! with spans) -> [`compile`] (graph, folding, sharing, registers) -> [`tape`]
//! (the bytecode) -> [`eval`] (point, batch, interval and gradient
//! evaluators) -> [`prune`] (shorter tapes over boxes) -> [`lipschitz`] (sound bounds of |grad f|) -> [`render`] and [`mesh`], and [`view`], the
//! live preview window.

#![warn(missing_docs)]

pub mod blobs;
pub mod cache;
/// The `imp` command line, for the binary (`src/main.rs`): its types are
/// not part of the library's interface.
#[doc(hidden)]
pub mod cli;
pub mod compile;
pub mod eval;
pub mod interval;
pub mod json;
pub mod lang;
pub mod lipschitz;
pub mod mesh;
pub mod noise;
pub mod prune;
pub mod render;
pub mod tape;
pub mod view;
