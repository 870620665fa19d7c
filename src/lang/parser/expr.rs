//! Expressions. pest hands over an expression as a stream of start and
//! end tokens. The builder keeps one [`Frame`] per open bracket on an
//! explicit stack, so that nothing recurses, whatever the depth; within a
//! frame the operator chain is folded into [`ExprKind`] nodes level by
//! level as operands arrive.

use super::{internal, Rule};
use crate::lang::ast::{AddOp, Expr, ExprKind, Ident, MulOp};
use crate::lang::{Diagnostic, Span};

/// One open bracket (or the whole expression) while an expression is built.
pub(super) enum Frame {
    /// An `expr` or `paren` pair: a chain of operands and operators.
    Chain(Box<Chain>),
    /// A `call` pair: its name once seen, and the arguments so far.
    Call {
        /// Where the call starts.
        start: usize,
        /// The function's name.
        name: Option<Ident>,
        /// The arguments so far.
        args: Vec<Expr>,
    },
    /// A `vector` pair: the components so far.
    Vector {
        /// Where the `[` is.
        start: usize,
        /// The components so far.
        items: Vec<Expr>,
    },
}

impl Frame {
    /// The frame for a pair of rule `rule` starting at `start`, if it is a
    /// bracket or an expression.
    pub(super) fn open(rule: Rule, start: usize) -> Option<Frame> {
        match rule {
            Rule::expr | Rule::paren => Some(Frame::Chain(Box::new(Chain::new(start)))),
            Rule::call => Some(Frame::Call {
                start,
                name: None,
                args: Vec::new(),
            }),
            Rule::vector => Some(Frame::Vector {
                start,
                items: Vec::new(),
            }),
            _ => None,
        }
    }

    /// The expression of a frame whose pair, of rule `rule`, ends at `end`.
    ///
    /// The parentheses of a `paren` belong to the span of the operand they
    /// enclose. An `expr` pair may end after trailing whitespace (pest skips
    /// it before trying a repetition that then fails), so its span is the
    /// one of its contents.
    pub(super) fn finish(self, rule: Rule, end: usize) -> Result<Expr, Diagnostic> {
        match self {
            Frame::Chain(chain) => {
                let start = chain.start;
                let mut e = chain.finish(end)?;
                if rule == Rule::paren {
                    e.span = Span::new(start, end);
                }
                Ok(e)
            }
            Frame::Call { start, name, args } => {
                let span = Span::new(start, end);
                let name = name.ok_or_else(|| internal(span))?;
                Ok(Expr {
                    kind: ExprKind::Call { name, args },
                    span,
                })
            }
            Frame::Vector { start, items } => {
                let span = Span::new(start, end);
                let n = items.len();
                let kind = match <Box<[Expr; 2]>>::try_from(items.into_boxed_slice()) {
                    Ok(two) => ExprKind::Vector2(two),
                    Err(items) => ExprKind::Vector(items.try_into().map_err(|_| {
                        Diagnostic::new(span, format!("a vector has 2 or 3 components, this one has {n}"))
                    })?),
                };
                Ok(Expr { kind, span })
            }
        }
    }
}

/// `count` minus signs, the first starting at `start`.
#[derive(Clone, Copy, Default)]
struct Signs {
    /// How many.
    count: usize,
    /// Where the first one starts.
    start: usize,
}

impl Signs {
    /// Counts one more sign, at `at`.
    fn add(&mut self, at: Span) {
        if self.count == 0 {
            self.start = at.start;
        }
        self.count += 1;
    }

    /// Wraps `operand` in these signs (none: `operand` itself).
    fn apply(self, operand: Expr) -> Expr {
        if self.count == 0 {
            return operand;
        }
        let span = Span::new(self.start, operand.span.end);
        Expr {
            kind: ExprKind::Neg {
                count: self.count,
                operand: Box::new(operand),
            },
            span,
        }
    }
}

/// One level of a left-to-right chain (`+ -` or `* /`) being built.
struct Level<Op> {
    /// The first operand.
    first: Option<Expr>,
    /// The others, with the operator before each.
    rest: Vec<(Op, Expr)>,
    /// The operator seen after the last operand.
    pending: Option<Op>,
}

impl<Op> Level<Op> {
    /// An empty level.
    fn new() -> Self {
        Level {
            first: None,
            rest: Vec::new(),
            pending: None,
        }
    }

    /// Adds an operand, after the pending operator if there is a first one.
    fn push(&mut self, e: Expr) -> Result<(), Diagnostic> {
        if self.first.is_none() {
            self.first = Some(e);
            return Ok(());
        }
        match self.pending.take() {
            Some(op) => {
                self.rest.push((op, e));
                Ok(())
            }
            None => Err(internal(e.span)),
        }
    }

    /// The chain so far as one expression, leaving the level empty.
    fn take(&mut self, wrap: fn(Box<Expr>, Vec<(Op, Expr)>) -> ExprKind) -> Option<Expr> {
        let first = self.first.take()?;
        let rest = std::mem::take(&mut self.rest);
        Some(match rest.last() {
            None => first,
            Some((_, last)) => Expr {
                span: first.span.to(last.span),
                kind: wrap(Box::new(first), rest),
            },
        })
    }
}

/// An operator chain being built. Its grammar is flat:
/// `neg* postfix ("^" neg* postfix)*` makes a unary, unaries joined by
/// `* /` make a product, products joined by `+ -` make the sum.
pub(super) struct Chain {
    /// Where the chain (or its `(`) starts.
    start: usize,
    /// End of the last token seen, to find the next operator.
    last_end: usize,
    /// Finished products.
    sum: Level<AddOp>,
    /// Finished unaries of the current product.
    product: Level<MulOp>,
    /// Minus signs of the current unary.
    signs: Signs,
    /// The base of the current power, once its postfix is finished.
    base: Option<Expr>,
    /// Finished exponents of the current power.
    exps: Vec<Expr>,
    /// Whether the current postfix is an exponent (it followed a `^`).
    in_exponent: bool,
    /// Minus signs of the current exponent.
    exp_signs: Signs,
    /// The primary of the current postfix.
    operand: Option<Expr>,
    /// Its components.
    components: Vec<Ident>,
}

impl Chain {
    /// An empty chain starting at `start`.
    fn new(start: usize) -> Self {
        Chain {
            start,
            last_end: start,
            sum: Level::new(),
            product: Level::new(),
            signs: Signs::default(),
            base: None,
            exps: Vec::new(),
            in_exponent: false,
            exp_signs: Signs::default(),
            operand: None,
            components: Vec::new(),
        }
    }

    /// A `-` sign at `at`.
    pub(super) fn neg(&mut self, at: Span, src: &str) -> Result<(), Diagnostic> {
        self.operator_before(at.start, src)?;
        if self.in_exponent {
            self.exp_signs.add(at);
        } else {
            self.signs.add(at);
        }
        self.last_end = at.end;
        Ok(())
    }

    /// A finished primary: number, name, call, vector or parenthesised chain.
    pub(super) fn operand(&mut self, e: Expr, src: &str) -> Result<(), Diagnostic> {
        self.operator_before(e.span.start, src)?;
        self.last_end = e.span.end;
        self.operand = Some(e);
        Ok(())
    }

    /// A `.x`-style component of the current primary; `at` is the `.x`.
    pub(super) fn component(&mut self, name: Ident, at: Span) -> Result<(), Diagnostic> {
        if self.operand.is_none() {
            return Err(internal(at));
        }
        self.components.push(name);
        self.last_end = at.end;
        Ok(())
    }

    /// Before a token at `at`: if a postfix is finished, the text since it
    /// holds a binary operator; fold the levels it closes.
    fn operator_before(&mut self, at: usize, src: &str) -> Result<(), Diagnostic> {
        if self.operand.is_none() {
            return Ok(());
        }
        let gap = src.get(self.last_end..at).unwrap_or("");
        let op = first_code_byte(gap);
        self.close_postfix(at)?;
        match op {
            Some(b'^') => self.in_exponent = true,
            Some(op @ (b'*' | b'/')) => {
                self.close_unary(at)?;
                self.product.pending = Some(if op == b'*' { MulOp::Mul } else { MulOp::Div });
            }
            Some(op @ (b'+' | b'-')) => {
                self.close_unary(at)?;
                self.close_product(at)?;
                self.sum.pending = Some(if op == b'+' { AddOp::Add } else { AddOp::Sub });
            }
            _ => return Err(internal(Span::new(self.last_end, at))),
        }
        Ok(())
    }

    /// Moves the finished postfix into the current power, as its base or as
    /// an exponent.
    fn close_postfix(&mut self, at: usize) -> Result<(), Diagnostic> {
        let base = self.operand.take().ok_or_else(|| internal(Span::new(at, at)))?;
        let names = std::mem::take(&mut self.components);
        let e = match names.last() {
            None => base,
            Some(last) => Expr {
                span: base.span.to(last.span),
                kind: ExprKind::Component(Box::new(base), names),
            },
        };
        if self.in_exponent {
            self.exps.push(std::mem::take(&mut self.exp_signs).apply(e));
            self.in_exponent = false;
        } else if self.base.is_none() {
            self.base = Some(e);
        } else {
            return Err(internal(e.span));
        }
        Ok(())
    }

    /// Moves the finished power, with its minus signs, into the product.
    fn close_unary(&mut self, at: usize) -> Result<(), Diagnostic> {
        let base = self.base.take().ok_or_else(|| internal(Span::new(at, at)))?;
        let exps = std::mem::take(&mut self.exps);
        let power = match exps.last() {
            None => base,
            Some(last) => Expr {
                span: base.span.to(last.span),
                kind: ExprKind::Pow(Box::new(base), exps),
            },
        };
        self.product.push(std::mem::take(&mut self.signs).apply(power))
    }

    /// Moves the finished product into the sum.
    fn close_product(&mut self, at: usize) -> Result<(), Diagnostic> {
        let product = self
            .product
            .take(ExprKind::Product)
            .ok_or_else(|| internal(Span::new(at, at)))?;
        self.sum.push(product)
    }

    /// The whole chain, which ends at `end`.
    fn finish(mut self, end: usize) -> Result<Expr, Diagnostic> {
        self.close_postfix(end)?;
        if self.in_exponent {
            return Err(internal(Span::new(end, end)));
        }
        self.close_unary(end)?;
        self.close_product(end)?;
        self.sum
            .take(ExprKind::Sum)
            .ok_or_else(|| internal(Span::new(end, end)))
    }
}

/// Whether `b` is whitespace for the grammar: space, or tab to carriage
/// return (tab, line feed, vertical tab, form feed, carriage return).
pub(super) fn is_layout_space(b: u8) -> bool {
    b == b' ' || (b'\t'..=b'\r').contains(&b)
}

/// The first byte of `text` that is not whitespace or part of a comment.
fn first_code_byte(text: &str) -> Option<u8> {
    let bytes = text.as_bytes();
    let mut i = 0;
    while i < bytes.len() {
        match bytes[i] {
            b if is_layout_space(b) => i += 1,
            b'#' => match bytes[i..].iter().position(|&b| b == b'\n') {
                Some(n) => i += n,
                None => return None,
            },
            b => return Some(b),
        }
    }
    None
}
