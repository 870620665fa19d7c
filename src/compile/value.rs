//! Typed values during lowering: a scalar node, or a vec3 or vec2 of scalar
//! nodes.

use super::graph::{Graph, NodeId};
use crate::lang::{Diagnostic, Span};

/// What an expression evaluates to.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Value {
    /// One number.
    Scalar(NodeId),
    /// Three numbers (vec3 is lowered to scalars at once).
    Vector([NodeId; 3]),
    /// Two numbers: a point of a 2D profile.
    Vec2([NodeId; 2]),
}

impl Value {
    /// The type's name for error messages.
    pub fn type_name(&self) -> &'static str {
        match self {
            Value::Scalar(_) => "a scalar",
            Value::Vector(_) => "a vector",
            Value::Vec2(_) => "a 2-vector",
        }
    }

    /// The components: one, three or two.
    pub fn components(&self) -> &[NodeId] {
        match self {
            Value::Scalar(n) => std::slice::from_ref(n),
            Value::Vector(c) => c,
            Value::Vec2(c) => c,
        }
    }

    /// The 2-vector's nodes, or a type error naming `what` at `span`.
    pub fn vec2(self, span: Span, what: &str) -> Result<[NodeId; 2], Diagnostic> {
        match self {
            Value::Vec2(v) => Ok(v),
            other => Err(Diagnostic::new(
                span,
                format!("type mismatch: {what} must be a 2-vector, found {}", other.type_name()),
            )),
        }
    }

    /// The scalar node, or a type error naming `what` at `span`.
    pub fn scalar(self, span: Span, what: &str) -> Result<NodeId, Diagnostic> {
        match self {
            Value::Scalar(n) => Ok(n),
            other => Err(Diagnostic::new(
                span,
                format!("type mismatch: {what} must be a scalar, found {}", other.type_name()),
            )),
        }
    }

    /// The vector's nodes, or a type error naming `what` at `span`.
    pub fn vector(self, span: Span, what: &str) -> Result<[NodeId; 3], Diagnostic> {
        match self {
            Value::Vector(v) => Ok(v),
            other => Err(Diagnostic::new(
                span,
                format!("type mismatch: {what} must be a vector, found {}", other.type_name()),
            )),
        }
    }

    /// The constant value of a scalar, or an error naming `what`.
    pub fn constant_scalar(self, graph: &Graph, span: Span, what: &str) -> Result<f64, Diagnostic> {
        let n = self.scalar(span, what)?;
        graph.constant(n).ok_or_else(|| not_constant(span, what))
    }

    /// The constant value of a vector, or an error naming `what`.
    pub fn constant_vector(self, graph: &Graph, span: Span, what: &str) -> Result<[f64; 3], Diagnostic> {
        let n = self.vector(span, what)?;
        let mut out = [0.0; 3];
        for (o, c) in out.iter_mut().zip(n) {
            *o = graph.constant(c).ok_or_else(|| not_constant(span, what))?;
        }
        Ok(out)
    }
}

fn not_constant(span: Span, what: &str) -> Diagnostic {
    Diagnostic::new(span, format!("{what} must be a constant (it depends on x, y or z)"))
}
