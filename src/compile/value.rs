//! Typed values during lowering: a scalar node or a vec3 of scalar nodes.

use super::graph::NodeId;
use crate::lang::{Diagnostic, Span};

/// What an expression evaluates to.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Value {
    /// One number.
    Scalar(NodeId),
    /// Three numbers (vec3 is lowered to scalars at once).
    Vector([NodeId; 3]),
}

impl Value {
    /// The type's name for error messages.
    pub fn type_name(&self) -> &'static str {
        match self {
            Value::Scalar(_) => "a scalar",
            Value::Vector(_) => "a vector",
        }
    }

    /// The scalar node, or a type error naming `what` at `span`.
    pub fn scalar(self, span: Span, what: &str) -> Result<NodeId, Diagnostic> {
        match self {
            Value::Scalar(n) => Ok(n),
            Value::Vector(_) => Err(Diagnostic::new(
                span,
                format!("type mismatch: {what} must be a scalar, found a vector"),
            )),
        }
    }

    /// The vector's nodes, or a type error naming `what` at `span`.
    pub fn vector(self, span: Span, what: &str) -> Result<[NodeId; 3], Diagnostic> {
        match self {
            Value::Vector(v) => Ok(v),
            Value::Scalar(_) => Err(Diagnostic::new(
                span,
                format!("type mismatch: {what} must be a vector, found a scalar"),
            )),
        }
    }
}
