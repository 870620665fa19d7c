//! The `.imp` language: grammar, syntax tree and errors with spans.

pub mod ast;
mod diagnostic;
mod parser;

pub use diagnostic::{decode_source, Diagnostic, SourceError, Span};
pub use parser::parse;
