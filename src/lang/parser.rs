//! Source text to [`ast::Program`]: the pest grammar `grammar/imp.pest`, a
//! bracket-depth prescan, a tree builder and readable syntax errors.
//!
//! Depth. [`parse`] rejects brackets nested deeper than [`ast::MAX_NESTING`]
//! before pest starts, so pest's recursion (one level per bracket) stays
//! small; pest's own stack guard turns a too small native stack into an
//! error instead of a crash. The grammar writes operator chains as
//! repetitions, so pest hands them over as flat sequences of operands, and
//! the builder does not recurse at all: it keeps one frame per open bracket
//! on an explicit stack and folds each chain into the flat [`ExprKind`]
//! nodes as operands arrive. Each bracket level adds at most 7 levels to
//! the tree (Sum, Product, Neg, Pow, Neg of an exponent, Component, then a
//! Call or Vector), so code that walks the tree recursively needs at most
//! about `7 * (MAX_NESTING + 1)` levels.
//!
//! Memory. Binary operators are silent in the grammar, to keep pest's queue
//! at one pair per operand: the builder reads each operator from the source
//! text between two operands, where only whitespace, comments and the
//! operator can be.

use std::iter::Peekable;

use pest::error::{ErrorVariant, InputLocation};
use pest::iterators::{Pair, Pairs};
use pest::Parser as _;

use super::ast::{self, AddOp, BlobDef, Expr, ExprKind, Ident, MulOp, Program, Stmt, StmtKind};
use super::{Diagnostic, Span};

/// The pest parser generated from `grammar/imp.pest`.
///
/// pest_derive looks the path up relative to the crate root first (and then
/// relative to `src/`), so this names `<crate>/grammar/imp.pest`.
#[derive(pest_derive::Parser)]
#[grammar = "grammar/imp.pest"]
struct ImpParser;

/// A pair of the grammar.
type P<'s> = Pair<'s, Rule>;

/// Parses a whole `.imp` source text.
///
/// Returns the statements in source order, or the first syntax error. Only
/// syntax is checked here: unknown names, arity, types and the number of
/// `surface` statements are the compiler's business. Besides the grammar,
/// this rejects brackets nested deeper than [`ast::MAX_NESTING`], a `camera`
/// without `eye` or with a part given twice, a second `kernel` line in a
/// `blobs` block, vector literals without exactly 3 components and number
/// literals too large for an `f64`.
///
/// Never panics and never overflows the stack, whatever the input.
pub fn parse(source: &str) -> Result<Program, Diagnostic> {
    check_nesting(source)?;
    let mut pairs = ImpParser::parse(Rule::program, source).map_err(|e| syntax_error(source, &e))?;
    let program = pairs.next().ok_or_else(|| internal(Span::new(0, 0)))?;
    Builder { src: source }.program(program)
}

// ------------------------------------------------------------------ prescan

/// Rejects `(` / `[` nesting deeper than [`ast::MAX_NESTING`], pointing at the
/// first bracket that goes too deep. Brackets inside comments do not count;
/// unbalanced closing brackets are left to the grammar.
fn check_nesting(source: &str) -> Result<(), Diagnostic> {
    let bytes = source.as_bytes();
    let mut depth = 0usize;
    let mut i = 0;
    while i < bytes.len() {
        match bytes[i] {
            b'#' => match bytes[i..].iter().position(|&b| b == b'\n') {
                Some(n) => i += n,
                None => break,
            },
            b'(' | b'[' => {
                depth += 1;
                if depth > ast::MAX_NESTING {
                    return Err(Diagnostic::new(
                        Span::new(i, i + 1),
                        format!("nesting deeper than {} brackets", ast::MAX_NESTING),
                    ));
                }
            }
            b')' | b']' => depth = depth.saturating_sub(1),
            _ => {}
        }
        i += 1;
    }
    Ok(())
}

// ------------------------------------------------------------------ builder

/// The diagnostic for a parse tree the grammar should not produce.
fn internal(span: Span) -> Diagnostic {
    Diagnostic::new(span, "internal parser error: unexpected syntax tree")
}

/// The byte span of a pair.
fn span_of(pair: &P<'_>) -> Span {
    let s = pair.as_span();
    Span::new(s.start(), s.end())
}

/// Whether a rule is a keyword that only marks its statement's form.
fn is_marker_keyword(rule: Rule) -> bool {
    matches!(
        rule,
        Rule::kw_bounds
            | Rule::kw_let
            | Rule::kw_fn
            | Rule::kw_blobs
            | Rule::kw_kernel
            | Rule::kw_blob
            | Rule::kw_radius
            | Rule::kw_strength
            | Rule::kw_surface
            | Rule::kw_lipschitz
            | Rule::kw_camera
            | Rule::kw_light
            | Rule::kw_color
            | Rule::kw_background
            | Rule::kw_seed
    )
}

/// The children of a statement pair without its marker keywords.
struct Parts<'s> {
    /// The remaining children.
    inner: Peekable<Pairs<'s, Rule>>,
    /// The statement, for internal errors.
    span: Span,
}

impl<'s> Parts<'s> {
    /// The children of `pair` that are not marker keywords.
    fn of(pair: P<'s>) -> Self {
        let span = span_of(&pair);
        Parts {
            inner: pair.into_inner().peekable(),
            span,
        }
    }

    /// The next child that is not a marker keyword.
    fn next(&mut self) -> Option<P<'s>> {
        self.inner.find(|p| !is_marker_keyword(p.as_rule()))
    }

    /// The next child, which must be of rule `rule`.
    fn expect(&mut self, rule: Rule) -> Result<P<'s>, Diagnostic> {
        match self.next() {
            Some(p) if p.as_rule() == rule => Ok(p),
            _ => Err(internal(self.span)),
        }
    }

    /// The next child if it is of rule `rule`.
    fn next_if(&mut self, rule: Rule) -> Option<P<'s>> {
        while self.inner.next_if(|p| is_marker_keyword(p.as_rule())).is_some() {}
        self.inner.next_if(|p| p.as_rule() == rule)
    }
}

/// Builds the syntax tree from pest's pairs.
struct Builder<'s> {
    /// The whole source, to read the silent operators from.
    src: &'s str,
}

impl<'s> Builder<'s> {
    /// The `program` pair.
    fn program(&self, pair: P<'s>) -> Result<Program, Diagnostic> {
        let mut stmts = Vec::new();
        for p in pair.into_inner() {
            if p.as_rule() != Rule::EOI {
                stmts.push(self.stmt(p)?);
            }
        }
        Ok(Program { stmts })
    }

    /// One statement pair.
    fn stmt(&self, pair: P<'s>) -> Result<Stmt, Diagnostic> {
        let span = span_of(&pair);
        let rule = pair.as_rule();
        let kind = match rule {
            Rule::camera_stmt => self.camera(pair)?,
            Rule::blobs_stmt => self.blobs(pair)?,
            Rule::fn_stmt => self.function(pair)?,
            _ => self.simple_stmt(rule, Parts::of(pair), span)?,
        };
        Ok(Stmt { kind, span })
    }

    /// The statements made of a keyword and a fixed list of parts.
    fn simple_stmt(&self, rule: Rule, mut parts: Parts<'s>, span: Span) -> Result<StmtKind, Diagnostic> {
        Ok(match rule {
            Rule::bounds_stmt => StmtKind::Bounds {
                lo: self.next_expr(&mut parts)?,
                hi: self.next_expr(&mut parts)?,
            },
            Rule::let_stmt => StmtKind::Let {
                name: ident(parts.expect(Rule::ident)?),
                value: self.next_expr(&mut parts)?,
            },
            Rule::surface_stmt => StmtKind::Surface(self.next_expr(&mut parts)?),
            Rule::lipschitz_stmt => StmtKind::Lipschitz(self.next_expr(&mut parts)?),
            Rule::light_stmt => StmtKind::Light {
                position: self.next_expr(&mut parts)?,
                intensity: self.opt_expr(&mut parts)?,
            },
            Rule::color_stmt => StmtKind::Color(self.next_expr(&mut parts)?),
            Rule::background_stmt => StmtKind::Background(self.next_expr(&mut parts)?),
            Rule::seed_stmt => StmtKind::Seed(self.next_expr(&mut parts)?),
            _ => return Err(internal(span)),
        })
    }

    /// `fn NAME(PARAMS) = BODY;`
    fn function(&self, pair: P<'s>) -> Result<StmtKind, Diagnostic> {
        let mut parts = Parts::of(pair);
        let name = ident(parts.expect(Rule::ident)?);
        let mut params = Vec::new();
        while let Some(p) = parts.next_if(Rule::ident) {
            params.push(ident(p));
        }
        let body = self.next_expr(&mut parts)?;
        Ok(StmtKind::Fn { name, params, body })
    }

    /// `blobs NAME { kernel K; blob C radius R [strength S]; ... }`
    fn blobs(&self, pair: P<'s>) -> Result<StmtKind, Diagnostic> {
        let mut parts = Parts::of(pair);
        let name = ident(parts.expect(Rule::ident)?);
        let mut kernel: Option<Ident> = None;
        let mut blobs = Vec::new();
        while let Some(line) = parts.next() {
            match line.as_rule() {
                Rule::kernel_line => {
                    let line_span = span_of(&line);
                    let k = ident(Parts::of(line).expect(Rule::ident)?);
                    if kernel.is_some() {
                        return Err(Diagnostic::new(
                            line_span,
                            format!("second `kernel` line in `blobs {}`", name.name),
                        ));
                    }
                    kernel = Some(k);
                }
                Rule::blob_line => blobs.push(self.blob(line)?),
                _ => return Err(internal(span_of(&line))),
            }
        }
        Ok(StmtKind::Blobs { name, kernel, blobs })
    }

    /// `blob C radius R [strength S];`
    fn blob(&self, line: P<'s>) -> Result<BlobDef, Diagnostic> {
        let span = span_of(&line);
        let mut parts = Parts::of(line);
        Ok(BlobDef {
            center: self.next_expr(&mut parts)?,
            radius: self.next_expr(&mut parts)?,
            strength: self.opt_expr(&mut parts)?,
            span,
        })
    }

    /// `camera eye E [target T] [fov F];`, parts in any order, each at most
    /// once, `eye` required.
    fn camera(&self, pair: P<'s>) -> Result<StmtKind, Diagnostic> {
        let stmt_span = span_of(&pair);
        let mut camera_kw = Span::new(stmt_span.start, stmt_span.start);
        let (mut eye, mut target, mut fov) = (None, None, None);
        let mut inner = pair.into_inner();
        while let Some(p) = inner.next() {
            let slot = match p.as_rule() {
                Rule::kw_camera => {
                    camera_kw = span_of(&p);
                    continue;
                }
                Rule::kw_eye => &mut eye,
                Rule::kw_target => &mut target,
                Rule::kw_fov => &mut fov,
                _ => return Err(internal(span_of(&p))),
            };
            let value = match inner.next() {
                Some(e) => self.expr(e)?,
                None => return Err(internal(stmt_span)),
            };
            if slot.is_some() {
                return Err(Diagnostic::new(
                    span_of(&p),
                    format!("`{}` given twice in `camera`", p.as_str()),
                ));
            }
            *slot = Some(value);
        }
        if eye.is_none() {
            return Err(Diagnostic::new(
                camera_kw,
                "`camera` needs an `eye` position, e.g. `camera eye [0, 1, 5];`",
            ));
        }
        Ok(StmtKind::Camera { eye, target, fov })
    }

    /// The next part, which must be an expression.
    fn next_expr(&self, parts: &mut Parts<'s>) -> Result<Expr, Diagnostic> {
        self.expr(parts.expect(Rule::expr)?)
    }

    /// The next part if there is one left: an expression.
    fn opt_expr(&self, parts: &mut Parts<'s>) -> Result<Option<Expr>, Diagnostic> {
        parts.next().map(|p| self.expr(p)).transpose()
    }

    /// An `expr` pair, built without recursion: one [`Open`] bracket per
    /// level on an explicit stack.
    fn expr(&self, pair: P<'s>) -> Result<Expr, Diagnostic> {
        let whole = span_of(&pair);
        let mut stack = vec![Open::of(pair).ok_or_else(|| internal(whole))?];
        loop {
            let next = match stack.last_mut() {
                Some(top) => top.children.next(),
                None => return Err(internal(whole)),
            };
            match next {
                Some(child) => match Open::of(child.clone()) {
                    Some(open) => stack.push(open),
                    None => self.leaf(child, &mut stack)?,
                },
                None => {
                    let open = stack.pop().ok_or_else(|| internal(whole))?;
                    let e = open.frame.finish(open.rule, open.end)?;
                    if let Some(done) = deliver(&mut stack, open.rule, e, self.src)? {
                        return Ok(done);
                    }
                }
            }
        }
    }

    /// A pair without children: number, name, minus sign or component.
    fn leaf(&self, pair: P<'s>, stack: &mut [Open<'s>]) -> Result<(), Diagnostic> {
        let span = span_of(&pair);
        let leaf_expr = |kind| Expr { kind, span };
        let e = match pair.as_rule() {
            Rule::number => leaf_expr(ExprKind::Num(number(pair.as_str(), span)?)),
            Rule::ident => {
                let name = pair.as_str().to_string();
                if let Some(Open {
                    frame: Frame::Call { name: slot @ None, .. },
                    ..
                }) = stack.last_mut()
                {
                    *slot = Some(Ident { name, span });
                    return Ok(());
                }
                leaf_expr(ExprKind::Name(name))
            }
            Rule::neg => return chain_of(stack, span)?.neg(span, self.src),
            Rule::component => {
                let name = pair.as_str().trim_start_matches('.').to_string();
                let ident = Ident {
                    name,
                    span: Span::new(span.start + 1, span.end),
                };
                return chain_of(stack, span)?.component(ident, span);
            }
            _ => return Err(internal(span)),
        };
        chain_of(stack, span)?.operand(e, self.src)
    }
}

/// A bracket (or the whole expression) whose children are being read.
struct Open<'s> {
    /// What is being built.
    frame: Frame,
    /// The rule of the pair.
    rule: Rule,
    /// Where the pair ends.
    end: usize,
    /// The children not yet read.
    children: Pairs<'s, Rule>,
}

impl<'s> Open<'s> {
    /// Opens `pair` if it is an expression or a bracket.
    fn of(pair: P<'s>) -> Option<Open<'s>> {
        let span = span_of(&pair);
        let rule = pair.as_rule();
        Some(Open {
            frame: Frame::open(rule, span.start)?,
            rule,
            end: span.end,
            children: pair.into_inner(),
        })
    }
}

/// Gives a finished operand or argument to the frame below it; returns it
/// instead when there is no such frame (the whole expression is done).
fn deliver(stack: &mut [Open<'_>], rule: Rule, e: Expr, src: &str) -> Result<Option<Expr>, Diagnostic> {
    match (stack.last_mut().map(|open| &mut open.frame), rule) {
        (None, Rule::expr) => Ok(Some(e)),
        (Some(Frame::Call { args: items, .. }), Rule::expr) | (Some(Frame::Vector { items, .. }), Rule::expr) => {
            items.push(e);
            Ok(None)
        }
        (Some(Frame::Chain(chain)), r) if r != Rule::expr => {
            chain.operand(e, src)?;
            Ok(None)
        }
        _ => Err(internal(e.span)),
    }
}

/// The chain on top of the stack, which must be one.
fn chain_of<'a>(stack: &'a mut [Open<'_>], at: Span) -> Result<&'a mut Chain, Diagnostic> {
    match stack.last_mut().map(|open| &mut open.frame) {
        Some(Frame::Chain(chain)) => Ok(chain),
        _ => Err(internal(at)),
    }
}

/// A name pair.
fn ident(pair: P<'_>) -> Ident {
    Ident {
        name: pair.as_str().to_string(),
        span: span_of(&pair),
    }
}

/// The value of a number literal; rejects literals that overflow `f64`.
fn number(text: &str, span: Span) -> Result<f64, Diagnostic> {
    match text.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        Ok(_) => Err(Diagnostic::new(span, format!("number `{text}` is too large"))),
        Err(_) => Err(internal(span)),
    }
}

// -------------------------------------------------------------- expressions
//
// pest hands over an expression as a stream of start and end tokens. The
// builder keeps one `Frame` per open bracket on an explicit stack, so that
// nothing recurses, whatever the depth; within a frame the operator chain
// is folded level by level as operands arrive.

/// One open bracket (or the whole expression) while an expression is built.
enum Frame {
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
    fn open(rule: Rule, start: usize) -> Option<Frame> {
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
    fn finish(self, rule: Rule, end: usize) -> Result<Expr, Diagnostic> {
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
                let three: Box<[Expr; 3]> = items
                    .into_boxed_slice()
                    .try_into()
                    .map_err(|_| Diagnostic::new(span, format!("a vector has 3 components, this one has {n}")))?;
                Ok(Expr {
                    kind: ExprKind::Vector(three),
                    span,
                })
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
struct Chain {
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
    fn neg(&mut self, at: Span, src: &str) -> Result<(), Diagnostic> {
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
    fn operand(&mut self, e: Expr, src: &str) -> Result<(), Diagnostic> {
        self.operator_before(e.span.start, src)?;
        self.last_end = e.span.end;
        self.operand = Some(e);
        Ok(())
    }

    /// A `.x`-style component of the current primary; `at` is the `.x`.
    fn component(&mut self, name: Ident, at: Span) -> Result<(), Diagnostic> {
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
fn is_layout_space(b: u8) -> bool {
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

// ------------------------------------------------------------- syntax errors

/// What the grammar wanted where it failed, in words.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
enum Wanted {
    /// A statement keyword or the end of the file.
    Statement,
    /// The start of an expression.
    Expression,
    /// An identifier.
    Name,
    /// A keyword or punctuation rule (in grammar order), see [`token_word`].
    Token(Rule),
    /// A `.x`-style component: a possible continuation, shown only alone.
    Component,
}

impl Wanted {
    /// The word for a rule pest reports, if it has one.
    fn of(rule: Rule) -> Option<Wanted> {
        use Rule as R;
        Some(match rule {
            R::program
            | R::EOI
            | R::kw_bounds
            | R::kw_let
            | R::kw_fn
            | R::kw_blobs
            | R::kw_surface
            | R::kw_lipschitz
            | R::kw_camera
            | R::kw_light
            | R::kw_color
            | R::kw_background
            | R::kw_seed => Wanted::Statement,
            R::expr | R::number | R::call | R::vector | R::paren | R::neg => Wanted::Expression,
            R::ident => Wanted::Name,
            R::component => Wanted::Component,
            other => {
                token_word(other)?;
                Wanted::Token(other)
            }
        })
    }

    /// The description used in the message.
    fn describe(self) -> &'static str {
        match self {
            Wanted::Statement => "a statement",
            Wanted::Expression => "an expression",
            Wanted::Name => "a name",
            Wanted::Token(rule) => token_word(rule).unwrap_or("a token"),
            Wanted::Component => "`.x`, `.y` or `.z`",
        }
    }
}

/// The quoted spelling of a keyword or punctuation rule.
fn token_word(rule: Rule) -> Option<&'static str> {
    use Rule as R;
    Some(match rule {
        R::t_semi => "`;`",
        R::t_comma => "`,`",
        R::t_eq => "`=`",
        R::t_dotdot => "`..`",
        R::t_lparen => "`(`",
        R::t_rparen => "`)`",
        R::t_rbracket => "`]`",
        R::t_lbrace => "`{`",
        R::t_rbrace => "`}`",
        R::kw_kernel => "`kernel`",
        R::kw_blob => "`blob`",
        R::kw_radius => "`radius`",
        R::kw_strength => "`strength`",
        R::kw_eye => "`eye`",
        R::kw_target => "`target`",
        R::kw_fov => "`fov`",
        _ => return None,
    })
}

/// What was wanted at the failure, cleaned up: a name is implied by an
/// expression, and a possible `.x` continuation only matters when nothing
/// else fits or when `found` looks like a component (`.w`).
fn wanted_set(positives: &[Rule], found: &str) -> Vec<Wanted> {
    let mut wanted: Vec<Wanted> = positives.iter().filter_map(|&r| Wanted::of(r)).collect();
    wanted.sort();
    wanted.dedup();
    if wanted.contains(&Wanted::Expression) {
        wanted.retain(|w| *w != Wanted::Name);
    }
    let looks_like_component = found.starts_with("`.")
        && found
            .get(2..)
            .is_some_and(|rest| rest.starts_with(|c: char| c.is_ascii_alphabetic() || c == '_'));
    if looks_like_component && wanted.contains(&Wanted::Component) {
        wanted = vec![Wanted::Component];
    } else if wanted.len() > 1 {
        wanted.retain(|w| *w != Wanted::Component);
    }
    wanted
}

/// `a`, `a or b`, `a, b or c`.
fn join_or(words: &[&str]) -> String {
    match words {
        [] => String::new(),
        [one] => (*one).to_string(),
        [init @ .., last] => format!("{} or {last}", init.join(", ")),
    }
}

/// The diagnostic for a pest error.
fn syntax_error(src: &str, err: &pest::error::Error<Rule>) -> Diagnostic {
    let pos = match err.location {
        InputLocation::Pos(p) => p,
        InputLocation::Span((s, _)) => s,
    }
    .min(src.len());
    match &err.variant {
        ErrorVariant::ParsingError { positives, .. } => expected_error(src, pos, positives),
        ErrorVariant::CustomError { message } => {
            // pest's own guards: native stack or call budget exhausted.
            Diagnostic::new(
                Span::new(pos, pos),
                format!("input too deeply nested for the parser ({message})"),
            )
        }
    }
}

/// "expected X, found Y", at Y, or just after the previous token when Y is
/// the end of the file or a missing `;` is followed by a line break.
fn expected_error(src: &str, pos: usize, positives: &[Rule]) -> Diagnostic {
    let (found, len) = found_token(src, pos);
    let wanted = wanted_set(positives, &found);
    let words: Vec<&str> = wanted.iter().map(|w| w.describe()).collect();
    let expected = if words.is_empty() {
        "unexpected input".to_string()
    } else {
        format!("expected {}", join_or(&words))
    };
    let message = format!("{expected}, found {found}");
    let prev_end = previous_token_end(src, pos);
    let missing_semi =
        wanted.contains(&Wanted::Token(Rule::t_semi)) && src.get(prev_end..pos).is_some_and(|gap| gap.contains('\n'));
    if pos >= src.len() || missing_semi {
        Diagnostic::new(Span::new(prev_end, prev_end), message)
    } else {
        Diagnostic::new(Span::new(pos, pos + len), message)
    }
}

/// The words of the grammar that cannot be names.
const RESERVED: &[&str] = &[
    "bounds",
    "let",
    "fn",
    "blobs",
    "blob",
    "kernel",
    "surface",
    "lipschitz",
    "camera",
    "light",
    "color",
    "background",
    "seed",
];

/// Describes the token at `pos` ("`foo`", "keyword `let`", "end of file")
/// and gives its length in bytes.
fn found_token(src: &str, pos: usize) -> (String, usize) {
    let Some(rest) = src.get(pos..) else {
        return ("end of file".to_string(), 0);
    };
    let Some(c) = rest.chars().next() else {
        return ("end of file".to_string(), 0);
    };
    let word_len =
        |skip: usize, pred: fn(char) -> bool| rest[skip..].find(|ch: char| !pred(ch)).map_or(rest.len(), |n| n + skip);
    let after_dot = rest[c.len_utf8()..].chars().next();
    let word = |ch: char| ch.is_ascii_alphanumeric() || ch == '_';
    let number = |ch: char| ch.is_ascii_alphanumeric() || ch == '.';
    let len = match c {
        'a'..='z' | 'A'..='Z' | '_' => word_len(0, word),
        '0'..='9' => word_len(0, number),
        '.' if after_dot.is_some_and(|d| d.is_ascii_digit()) => word_len(1, number),
        '.' if after_dot.is_some_and(word) => word_len(1, word),
        _ => c.len_utf8(),
    };
    let token = &rest[..len];
    if RESERVED.contains(&token) {
        (format!("keyword `{token}`"), len)
    } else {
        (format!("`{}`", token.escape_debug()), len)
    }
}

/// The end of the last token before `pos`, skipping back over whitespace
/// and comments (a `#` always starts a comment: the language has no
/// strings).
fn previous_token_end(src: &str, pos: usize) -> usize {
    let mut end = pos.min(src.len());
    while !src.is_char_boundary(end) {
        end -= 1;
    }
    loop {
        let line_start = src[..end].rfind('\n').map_or(0, |i| i + 1);
        let line = &src[line_start..end];
        let code = line.split('#').next().unwrap_or("");
        let code = code.trim_end_matches(|c: char| c.is_ascii() && is_layout_space(c as u8));
        if !code.is_empty() || line_start == 0 {
            return line_start + code.len();
        }
        end = line_start - 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    // ------------------------------------------------------------ helpers

    /// A compact s-expression of an expression, to check shapes.
    fn sx(e: &Expr) -> String {
        let list = |head: String, items: Vec<String>| format!("({head} {})", items.join(" "));
        match &e.kind {
            ExprKind::Num(v) => format!("{v}"),
            ExprKind::Name(n) => n.clone(),
            ExprKind::Vector(v) => format!("[{} {} {}]", sx(&v[0]), sx(&v[1]), sx(&v[2])),
            ExprKind::Sum(first, rest) => {
                let mut items = vec![sx(first)];
                for (op, t) in rest {
                    items.push(if *op == AddOp::Add { "+" } else { "-" }.into());
                    items.push(sx(t));
                }
                list("sum".into(), items)
            }
            ExprKind::Product(first, rest) => {
                let mut items = vec![sx(first)];
                for (op, t) in rest {
                    items.push(if *op == MulOp::Mul { "*" } else { "/" }.into());
                    items.push(sx(t));
                }
                list("prod".into(), items)
            }
            ExprKind::Neg { count, operand } => list(format!("neg{count}"), vec![sx(operand)]),
            ExprKind::Pow(base, exps) => list(
                "pow".into(),
                std::iter::once(base.as_ref()).chain(exps).map(sx).collect(),
            ),
            ExprKind::Component(base, names) => list(
                "comp".into(),
                std::iter::once(sx(base))
                    .chain(names.iter().map(|n| n.name.clone()))
                    .collect(),
            ),
            ExprKind::Call { name, args } => list(format!("call {}", name.name), args.iter().map(sx).collect()),
        }
    }

    /// Parses `src`, which must be valid.
    fn ok(src: &str) -> Program {
        match parse(src) {
            Ok(p) => p,
            Err(e) => panic!("{}", e.locate("t.imp", src)),
        }
    }

    /// The only statement of `src`.
    fn one(src: &str) -> Stmt {
        let mut p = ok(src);
        assert_eq!(p.stmts.len(), 1, "{src}");
        p.stmts.remove(0)
    }

    /// The expression of `surface <e>;`.
    fn surf(e: &str) -> Expr {
        match one(&format!("surface {e};")).kind {
            StmtKind::Surface(e) => e,
            other => panic!("{other:?}"),
        }
    }

    /// The s-expression of `surface <e>;`.
    fn sxs(e: &str) -> String {
        sx(&surf(e))
    }

    /// The error of `src` (which must be invalid), located in `t.imp`.
    fn err(src: &str) -> ast_error::Located {
        match parse(src) {
            Ok(p) => panic!("{src:?} parsed: {p:?}"),
            Err(d) => {
                let located = d.locate("t.imp", src);
                ast_error::Located {
                    text: located.to_string(),
                    line: located.line,
                    column: located.column,
                    diag: d,
                }
            }
        }
    }

    mod ast_error {
        /// A diagnostic with its rendering.
        pub struct Located {
            pub text: String,
            pub line: usize,
            pub column: usize,
            pub diag: super::Diagnostic,
        }
    }

    /// Asserts that `src` fails at `line:col` with `message`, and that the
    /// rendering shows `caret_line` (the `  | ...^` line).
    fn fails(src: &str, line: usize, col: usize, message: &str, caret_line: &str) {
        let e = err(src);
        assert_eq!((e.line, e.column), (line, col), "{}", e.text);
        assert_eq!(e.diag.message, message, "{}", e.text);
        assert!(
            e.text.starts_with(&format!("t.imp:{line}:{col}: error: {message}")),
            "{}",
            e.text
        );
        assert!(
            e.text.ends_with(&format!("\n{caret_line}")),
            "{}\nwanted\n{caret_line}",
            e.text
        );
    }

    fn sp(start: usize, end: usize) -> Span {
        Span::new(start, end)
    }

    /// Sets every span to the default, to compare trees modulo layout.
    fn strip(p: &mut Program) {
        for s in &mut p.stmts {
            s.span = Span::default();
            match &mut s.kind {
                StmtKind::Bounds { lo, hi } => {
                    strip_expr(lo);
                    strip_expr(hi);
                }
                StmtKind::Let { name, value } => {
                    name.span = Span::default();
                    strip_expr(value);
                }
                StmtKind::Fn { name, params, body } => {
                    name.span = Span::default();
                    params.iter_mut().for_each(|p| p.span = Span::default());
                    strip_expr(body);
                }
                StmtKind::Blobs { name, kernel, blobs } => {
                    name.span = Span::default();
                    if let Some(k) = kernel {
                        k.span = Span::default();
                    }
                    for b in blobs {
                        b.span = Span::default();
                        strip_expr(&mut b.center);
                        strip_expr(&mut b.radius);
                        b.strength.iter_mut().for_each(strip_expr);
                    }
                }
                StmtKind::Surface(e)
                | StmtKind::Lipschitz(e)
                | StmtKind::Color(e)
                | StmtKind::Background(e)
                | StmtKind::Seed(e) => strip_expr(e),
                StmtKind::Camera { eye, target, fov } => {
                    for e in [eye, target, fov].into_iter().flatten() {
                        strip_expr(e);
                    }
                }
                StmtKind::Light { position, intensity } => {
                    strip_expr(position);
                    intensity.iter_mut().for_each(strip_expr);
                }
            }
        }
    }

    fn strip_expr(e: &mut Expr) {
        e.span = Span::default();
        match &mut e.kind {
            ExprKind::Num(_) | ExprKind::Name(_) => {}
            ExprKind::Vector(v) => v.iter_mut().for_each(strip_expr),
            ExprKind::Sum(first, rest) => {
                strip_expr(first);
                rest.iter_mut().for_each(|(_, t)| strip_expr(t));
            }
            ExprKind::Product(first, rest) => {
                strip_expr(first);
                rest.iter_mut().for_each(|(_, t)| strip_expr(t));
            }
            ExprKind::Neg { operand, .. } => strip_expr(operand),
            ExprKind::Pow(base, exps) => {
                strip_expr(base);
                exps.iter_mut().for_each(strip_expr);
            }
            ExprKind::Component(base, names) => {
                strip_expr(base);
                names.iter_mut().for_each(|n| n.span = Span::default());
            }
            ExprKind::Call { name, args } => {
                name.span = Span::default();
                args.iter_mut().for_each(strip_expr);
            }
        }
    }

    // --------------------------------------------------------- statements

    #[test]
    fn empty_and_comment_only_files_have_no_statements() {
        assert!(ok("").stmts.is_empty());
        assert!(ok("  # nothing here\n\n# nor here").stmts.is_empty());
    }

    #[test]
    fn bounds_statement() {
        let s = one("bounds [-2, -2, -2] .. [2, 2, 2];");
        assert_eq!(s.span, sp(0, 33));
        let StmtKind::Bounds { lo, hi } = s.kind else { panic!() };
        assert_eq!(sx(&lo), "[(neg1 2) (neg1 2) (neg1 2)]");
        assert_eq!(lo.span, sp(7, 19));
        assert_eq!(sx(&hi), "[2 2 2]");
        assert_eq!(hi.span, sp(23, 32));
        // `..` right after a name or a number is not a component or a decimal point.
        let StmtKind::Bounds { lo, hi } = one("bounds lo..hi;").kind else {
            panic!()
        };
        assert_eq!((sx(&lo), sx(&hi)), ("lo".into(), "hi".into()));
        let StmtKind::Bounds { lo, hi } = one("bounds -1..1;").kind else {
            panic!()
        };
        assert_eq!((sx(&lo), sx(&hi)), ("(neg1 1)".into(), "1".into()));
    }

    #[test]
    fn let_statement() {
        let s = one("let phi = (1 + sqrt(5)) / 2;");
        assert_eq!(s.span, sp(0, 28));
        let StmtKind::Let { name, value } = s.kind else {
            panic!()
        };
        assert_eq!((name.name.as_str(), name.span), ("phi", sp(4, 7)));
        assert_eq!(sx(&value), "(prod (sum 1 + (call sqrt 5)) / 2)");
        assert_eq!(value.span, sp(10, 27));
    }

    #[test]
    fn fn_statement() {
        let src = "fn ring(q, R, r) = hypot(hypot(q.x, q.z) - R, q.y) - r;";
        let s = one(src);
        assert_eq!(s.span, sp(0, src.len()));
        let StmtKind::Fn { name, params, body } = s.kind else {
            panic!()
        };
        assert_eq!((name.name.as_str(), name.span), ("ring", sp(3, 7)));
        let names: Vec<_> = params.iter().map(|p| (p.name.as_str(), p.span)).collect();
        assert_eq!(names, [("q", sp(8, 9)), ("R", sp(11, 12)), ("r", sp(14, 15))]);
        assert_eq!(
            sx(&body),
            "(sum (call hypot (sum (call hypot (comp q x) (comp q z)) - R) (comp q y)) - r)"
        );
        // No parameters is fine for the grammar.
        let StmtKind::Fn { params, .. } = one("fn two() = 2;").kind else {
            panic!()
        };
        assert!(params.is_empty());
    }

    #[test]
    fn blobs_statement() {
        let src = "blobs cluster {\n  kernel wyvill;\n  blob [0, 0, 0] radius 1.0 strength 2;\n  blob c radius 0.7;  # strength defaults to 1\n}";
        let s = one(src);
        assert_eq!(s.span, sp(0, src.len()));
        let StmtKind::Blobs { name, kernel, blobs } = s.kind else {
            panic!()
        };
        assert_eq!((name.name.as_str(), name.span), ("cluster", sp(6, 13)));
        let kernel = kernel.unwrap();
        assert_eq!((kernel.name.as_str(), kernel.span), ("wyvill", sp(25, 31)));
        assert_eq!(blobs.len(), 2);
        let first = &src[blobs[0].span.start..blobs[0].span.end];
        assert_eq!(first, "blob [0, 0, 0] radius 1.0 strength 2;");
        assert_eq!(sx(&blobs[0].center), "[0 0 0]");
        assert_eq!(sx(&blobs[0].radius), "1");
        assert_eq!(blobs[0].strength.as_ref().map(sx).as_deref(), Some("2"));
        assert_eq!(sx(&blobs[1].center), "c");
        assert_eq!(blobs[1].strength, None);
        // Kernel optional, any order, empty blocks are the compiler's business.
        let StmtKind::Blobs { kernel, blobs, .. } = one("blobs b { blob p radius 1; kernel blinn; }").kind else {
            panic!()
        };
        assert_eq!(kernel.unwrap().name, "blinn");
        assert_eq!(blobs.len(), 1);
        let StmtKind::Blobs { kernel, blobs, .. } = one("blobs b {}").kind else {
            panic!()
        };
        assert!(kernel.is_none() && blobs.is_empty());
    }

    #[test]
    fn surface_lipschitz_color_background_seed_statements() {
        let p = ok("surface x - 1; lipschitz 4.5; color [0.8, 0.6, 0.4]; background [0.1, 0.1, 0.12]; seed 7;");
        let kinds: Vec<String> = p
            .stmts
            .iter()
            .map(|s| match &s.kind {
                StmtKind::Surface(e) => format!("surface {}", sx(e)),
                StmtKind::Lipschitz(e) => format!("lipschitz {}", sx(e)),
                StmtKind::Color(e) => format!("color {}", sx(e)),
                StmtKind::Background(e) => format!("background {}", sx(e)),
                StmtKind::Seed(e) => format!("seed {}", sx(e)),
                other => panic!("{other:?}"),
            })
            .collect();
        assert_eq!(
            kinds,
            [
                "surface (sum x - 1)",
                "lipschitz 4.5",
                "color [0.8 0.6 0.4]",
                "background [0.1 0.1 0.12]",
                "seed 7"
            ]
        );
        let spans: Vec<Span> = p.stmts.iter().map(|s| s.span).collect();
        assert_eq!(spans, [sp(0, 14), sp(15, 29), sp(30, 52), sp(53, 81), sp(82, 89)]);
    }

    #[test]
    fn camera_statement_parts_in_any_order() {
        let s = one("camera eye [0, 1.5, 5] target [0, 0, 0] fov 35;");
        let StmtKind::Camera { eye, target, fov } = s.kind else {
            panic!()
        };
        assert_eq!(eye.map(|e| sx(&e)).as_deref(), Some("[0 1.5 5]"));
        assert_eq!(target.map(|e| sx(&e)).as_deref(), Some("[0 0 0]"));
        assert_eq!(fov.map(|e| (sx(&e), e.span)), Some(("35".into(), sp(44, 46))));
        let StmtKind::Camera { eye, target, fov } = one("camera fov 20 eye e;").kind else {
            panic!()
        };
        assert_eq!(eye.map(|e| sx(&e)).as_deref(), Some("e"));
        assert!(target.is_none());
        assert_eq!(fov.map(|e| sx(&e)).as_deref(), Some("20"));
        // `eye`, `target` and `fov` are ordinary names elsewhere.
        let StmtKind::Camera { eye, target, .. } = one("camera target eye eye target;").kind else {
            panic!()
        };
        assert_eq!(eye.map(|e| sx(&e)).as_deref(), Some("target"));
        assert_eq!(target.map(|e| sx(&e)).as_deref(), Some("eye"));
    }

    #[test]
    fn camera_part_twice_is_an_error_at_the_second() {
        fails(
            "camera eye [0, 0, 5] fov 30\n       fov 40;",
            2,
            8,
            "`fov` given twice in `camera`",
            "  |        fov 40;\n  |        ^^^",
        );
    }

    #[test]
    fn camera_without_eye_is_an_error() {
        fails(
            "camera target [0, 0, 0];",
            1,
            1,
            "`camera` needs an `eye` position, e.g. `camera eye [0, 1, 5];`",
            "  | camera target [0, 0, 0];\n  | ^^^^^^",
        );
        fails(
            "camera;",
            1,
            7,
            "expected `eye`, `target` or `fov`, found `;`",
            "  | camera;\n  |       ^",
        );
    }

    #[test]
    fn light_statement() {
        let s = one("light [4, 6, 5] 0.9;");
        let StmtKind::Light { position, intensity } = s.kind else {
            panic!()
        };
        assert_eq!(sx(&position), "[4 6 5]");
        assert_eq!(intensity.map(|e| (sx(&e), e.span)), Some(("0.9".into(), sp(16, 19))));
        let StmtKind::Light { intensity, .. } = one("light [4, 6, 5];").kind else {
            panic!()
        };
        assert!(intensity.is_none());
        // Two names side by side: position and intensity.
        let StmtKind::Light { position, intensity } = one("light pos k;").kind else {
            panic!()
        };
        assert_eq!(
            (sx(&position), intensity.map(|e| sx(&e))),
            ("pos".into(), Some("k".into()))
        );
        // Documented pitfalls of juxtaposition: a leading `-` subtracts and a
        // parenthesis after a name calls.
        let StmtKind::Light { position, intensity } = one("light [1, 2, 3] -1;").kind else {
            panic!()
        };
        assert_eq!((sx(&position), intensity), ("(sum [1 2 3] - 1)".into(), None));
        let StmtKind::Light { position, intensity } = one("light pos (0.5);").kind else {
            panic!()
        };
        assert_eq!((sx(&position), intensity), ("(call pos 0.5)".into(), None));
    }

    #[test]
    fn statements_keep_source_order_and_may_repeat() {
        let p = ok("light [1,1,1]; let a = 1; light [2,2,2] 0.5; surface a; surface x;");
        assert_eq!(p.stmts.len(), 5);
        assert!(matches!(p.stmts[0].kind, StmtKind::Light { .. }));
        assert!(matches!(p.stmts[4].kind, StmtKind::Surface(_)));
    }

    #[test]
    fn keywords_need_a_word_boundary() {
        // `letter`, `surfaces` and `fnord` are names, not keywords.
        let StmtKind::Let { name, value } = one("let letter = surfaces + fnord;").kind else {
            panic!()
        };
        assert_eq!(name.name, "letter");
        assert_eq!(sx(&value), "(sum surfaces + fnord)");
        fails(
            "letx = 1;",
            1,
            1,
            "expected a statement, found `letx`",
            "  | letx = 1;\n  | ^^^^",
        );
    }

    #[test]
    fn statement_keywords_are_reserved() {
        fails(
            "let surface = 1;",
            1,
            5,
            "expected a name, found keyword `surface`",
            "  | let surface = 1;\n  |     ^^^^^^^",
        );
        fails(
            "fn f(a, blob) = a;",
            1,
            9,
            "expected a name, found keyword `blob`",
            "  | fn f(a, blob) = a;\n  |         ^^^^",
        );
        // Part words are contextual: ordinary names everywhere else.
        let StmtKind::Fn { params, .. } = one("fn ball(q, radius) = length(q) - radius;").kind else {
            panic!()
        };
        assert_eq!(params[1].name, "radius");
        let StmtKind::Blobs { blobs, .. } = one("blobs b { blob radius radius radius strength strength; }").kind else {
            panic!()
        };
        assert_eq!(sx(&blobs[0].center), "radius");
        assert_eq!(sx(&blobs[0].radius), "radius");
        assert_eq!(blobs[0].strength.as_ref().map(sx).as_deref(), Some("strength"));
    }

    #[test]
    fn vertical_tab_and_form_feed_are_whitespace() {
        assert_eq!(sxs("a\x0b-\x0cb"), "(sum a - b)");
        fails(
            "surface x\x0c\n",
            1,
            10,
            "expected `;`, found end of file",
            "  | surface x\x0c\n  |          ^",
        );
    }

    #[test]
    fn comments_and_whitespace_are_free() {
        let src = "# header\nsurface#c\n  x # tail ( [ \n\t+\r\n1 ;# end";
        let s = one(src);
        let StmtKind::Surface(e) = s.kind else { panic!() };
        assert_eq!(sx(&e), "(sum x + 1)");
        assert_eq!(&src[s.span.start..s.span.end], "surface#c\n  x # tail ( [ \n\t+\r\n1 ;");
    }

    #[test]
    fn expression_spans_exclude_trailing_layout() {
        let src = "surface x + 1  # c ( \n ;\nlight p  # q\n 2 # r\n;";
        let p = ok(src);
        let StmtKind::Surface(e) = &p.stmts[0].kind else {
            panic!()
        };
        assert_eq!(&src[e.span.start..e.span.end], "x + 1");
        let StmtKind::Light { position, intensity } = &p.stmts[1].kind else {
            panic!()
        };
        assert_eq!(&src[position.span.start..position.span.end], "p");
        let i = intensity.as_ref().unwrap();
        assert_eq!(&src[i.span.start..i.span.end], "2");
        check_spans(src, &p);
    }

    // -------------------------------------------------------- expressions

    #[test]
    fn number_literals() {
        for (text, value) in [
            ("1", 1.0),
            ("1.5", 1.5),
            (".5", 0.5),
            ("2e-3", 2e-3),
            ("2E+3", 2e3),
            ("1.25e2", 125.0),
            ("007", 7.0),
        ] {
            let e = surf(text);
            assert_eq!(e.kind, ExprKind::Num(value), "{text}");
            assert_eq!(e.span, sp(8, 8 + text.len()));
        }
    }

    #[test]
    fn too_large_number_is_an_error() {
        fails(
            "surface 1e999;",
            1,
            9,
            "number `1e999` is too large",
            "  | surface 1e999;\n  |         ^^^^^",
        );
        assert_eq!(surf("1e-999").kind, ExprKind::Num(0.0));
    }

    #[test]
    fn names() {
        for n in ["x", "p", "pi", "tau", "_a1", "Radius_2", "eye", "kernels"] {
            let e = surf(n);
            assert_eq!((e.kind, e.span), (ExprKind::Name(n.into()), sp(8, 8 + n.len())));
        }
    }

    #[test]
    fn vector_literal() {
        let e = surf("[1, x, -2]");
        assert_eq!(sx(&e), "[1 x (neg1 2)]");
        assert_eq!(e.span, sp(8, 18));
        let ExprKind::Vector(v) = &e.kind else { panic!() };
        assert_eq!(v[2].span, sp(15, 17));
        assert_eq!(sxs("[[1,2,3],p,[0,0,0]]"), "[[1 2 3] p [0 0 0]]");
    }

    #[test]
    fn vector_needs_three_components() {
        fails(
            "surface [1, 2];",
            1,
            9,
            "a vector has 3 components, this one has 2",
            "  | surface [1, 2];\n  |         ^^^^^^",
        );
        fails(
            "surface [1, 2, 3, 4];",
            1,
            9,
            "a vector has 3 components, this one has 4",
            "  | surface [1, 2, 3, 4];\n  |         ^^^^^^^^^^^^",
        );
        fails(
            "surface [];",
            1,
            10,
            "expected an expression, found `]`",
            "  | surface [];\n  |          ^",
        );
    }

    #[test]
    fn calls() {
        let e = surf("max(a, b, 1)");
        assert_eq!(sx(&e), "(call max a b 1)");
        assert_eq!(e.span, sp(8, 20));
        let ExprKind::Call { name, args } = &e.kind else {
            panic!()
        };
        assert_eq!((name.name.as_str(), name.span), ("max", sp(8, 11)));
        assert_eq!(args[2].span, sp(18, 19));
        assert_eq!(sxs("noise()"), "(call noise )");
        assert_eq!(sxs("sin (x)"), "(call sin x)");
        assert_eq!(sxs("f(g(h(x)))"), "(call f (call g (call h x)))");
    }

    #[test]
    fn components() {
        let e = surf("p.x");
        assert_eq!(sx(&e), "(comp p x)");
        assert_eq!(e.span, sp(8, 11));
        let ExprKind::Component(_, names) = &e.kind else {
            panic!()
        };
        assert_eq!(names[0].span, sp(10, 11));
        // Chained components stay flat (a type error for the compiler).
        assert_eq!(sxs("v.x.y.z"), "(comp v x y z)");
        assert_eq!(sxs("f(p).z"), "(comp (call f p) z)");
        assert_eq!(sxs("[1,2,3].y"), "(comp [1 2 3] y)");
        assert_eq!(sxs("(p + q).x"), "(comp (sum p + q) x)");
        assert_eq!(sxs("p .y"), "(comp p y)");
    }

    #[test]
    fn only_x_y_z_are_components() {
        fails(
            "surface v.w;",
            1,
            10,
            "expected `.x`, `.y` or `.z`, found `.w`",
            "  | surface v.w;\n  |          ^^",
        );
        fails(
            "surface p.xy;",
            1,
            10,
            "expected `.x`, `.y` or `.z`, found `.xy`",
            "  | surface p.xy;\n  |          ^^^",
        );
        fails(
            "surface 1 .5;",
            1,
            11,
            "expected `;`, found `.5`",
            "  | surface 1 .5;\n  |           ^^",
        );
    }

    #[test]
    fn parentheses_are_kept_in_the_span_only() {
        let e = surf("(x)");
        assert_eq!((e.kind, e.span), (ExprKind::Name("x".into()), sp(8, 11)));
        let e = surf("((a + b)) * c");
        assert_eq!(sx(&e), "(prod (sum a + b) * c)");
        assert_eq!(e.span, sp(8, 21));
        let ExprKind::Product(first, _) = &e.kind else { panic!() };
        assert_eq!(first.span, sp(8, 17));
    }

    #[test]
    fn sum_and_product_chains_are_flat_and_left_to_right() {
        let e = surf("a - b - c + d");
        assert_eq!(sx(&e), "(sum a - b - c + d)");
        assert_eq!(e.span, sp(8, 21));
        assert_eq!(sxs("a / b * c / d"), "(prod a / b * c / d)");
        assert_eq!(sxs("1 + 2 * 3 - 4 / 5"), "(sum 1 + (prod 2 * 3) - (prod 4 / 5))");
        assert_eq!(sxs("(1 + 2) * 3"), "(prod (sum 1 + 2) * 3)");
    }

    #[test]
    fn unary_minus_binds_tighter_than_products_and_looser_than_powers() {
        assert_eq!(sxs("-x^2"), "(neg1 (pow x 2))");
        assert_eq!(sxs("-a * b"), "(prod (neg1 a) * b)");
        assert_eq!(sxs("a * -b"), "(prod a * (neg1 b))");
        assert_eq!(sxs("a - -b"), "(sum a - (neg1 b))");
        assert_eq!(sxs("--x"), "(neg2 x)");
        assert_eq!(sxs("- - -p.x"), "(neg3 (comp p x))");
        assert_eq!(sxs("-p.x ^ 2"), "(neg1 (pow (comp p x) 2))");
        let e = surf("- -x");
        assert_eq!(e.span, sp(8, 12));
    }

    #[test]
    fn power_is_right_associative_and_flat() {
        let e = surf("2^3^2");
        assert_eq!(sx(&e), "(pow 2 3 2)");
        assert_eq!(e.span, sp(8, 13));
        assert_eq!(sxs("x^2 * y^3"), "(prod (pow x 2) * (pow y 3))");
        assert_eq!(sxs("p.x^2"), "(pow (comp p x) 2)");
        assert_eq!(sxs("(x^2)^3"), "(pow (pow x 2) 3)");
        // An exponent may carry its own minus signs: 2^(-(3))^2.
        assert_eq!(sxs("2^-3^2"), "(pow 2 (neg1 3) 2)");
        assert_eq!(sxs("x^--2"), "(pow x (neg2 2))");
        let ExprKind::Pow(_, exps) = surf("x ^ -2").kind else {
            panic!()
        };
        assert_eq!(exps[0].span, sp(12, 14));
    }

    #[test]
    fn operators_are_found_across_comments() {
        assert_eq!(sxs("a # + * / ^ \n - b # -\n * c"), "(sum a - (prod b * c))");
        assert_eq!(sxs("a#\n^#^\n2"), "(pow a 2)");
    }

    #[test]
    fn mixed_precedence() {
        assert_eq!(
            sxs("4*(phi^2*x^2 - y^2) - (1 + 2*phi)*(x^2 + y^2 - 1)^2"),
            "(sum (prod 4 * (sum (prod (pow phi 2) * (pow x 2)) - (pow y 2))) - (prod (sum 1 + (prod 2 * phi)) * (pow (sum (pow x 2) + (pow y 2) - 1) 2)))"
        );
        assert_eq!(
            sxs("-1 + -2 * -3 ^ -4"),
            "(sum (neg1 1) + (prod (neg1 2) * (neg1 (pow 3 (neg1 4)))))"
        );
    }

    // ------------------------------------------------------------- errors

    #[test]
    fn missing_semicolon_at_end_of_file() {
        fails(
            "surface x",
            1,
            10,
            "expected `;`, found end of file",
            "  | surface x\n  |          ^",
        );
        // Trailing comments and blank lines: still just after the `x`.
        fails(
            "surface x # no semicolon\n\n  \n",
            1,
            10,
            "expected `;`, found end of file",
            "  | surface x # no semicolon\n  |          ^",
        );
    }

    #[test]
    fn missing_semicolon_before_the_next_line() {
        fails(
            "let a = 1;\nsurface sphere(p, 1)\nlight [1, 2, 3];\n",
            2,
            21,
            "expected `;`, found keyword `light`",
            "  | surface sphere(p, 1)\n  |                     ^",
        );
    }

    #[test]
    fn junk_after_an_expression_on_the_same_line() {
        fails(
            "surface x y;",
            1,
            11,
            "expected `;`, found `y`",
            "  | surface x y;\n  |           ^",
        );
        fails(
            "surface x $ 1;",
            1,
            11,
            "expected `;`, found `$`",
            "  | surface x $ 1;\n  |           ^",
        );
        fails(
            "surface 2 é;",
            1,
            11,
            "expected `;`, found `é`",
            "  | surface 2 é;\n  |           ^",
        );
    }

    #[test]
    fn missing_expression() {
        fails(
            "surface ;",
            1,
            9,
            "expected an expression, found `;`",
            "  | surface ;\n  |         ^",
        );
        fails(
            "let a = 1 +\n  * 2;",
            2,
            3,
            "expected an expression, found `*`",
            "  |   * 2;\n  |   ^",
        );
        fails(
            "surface 2^;",
            1,
            11,
            "expected an expression, found `;`",
            "  | surface 2^;\n  |           ^",
        );
    }

    #[test]
    fn unclosed_brackets() {
        fails(
            "surface sin(x;",
            1,
            14,
            "expected `,` or `)`, found `;`",
            "  | surface sin(x;\n  |              ^",
        );
        fails(
            "surface (x + 1;",
            1,
            15,
            "expected `)`, found `;`",
            "  | surface (x + 1;\n  |               ^",
        );
        fails(
            "bounds [1, 2, 3 .. [4, 5, 6];",
            1,
            17,
            "expected `,` or `]`, found `.`",
            "  | bounds [1, 2, 3 .. [4, 5, 6];\n  |                 ^",
        );
        fails(
            "surface f(x\n",
            1,
            12,
            "expected `,` or `)`, found end of file",
            "  | surface f(x\n  |            ^",
        );
    }

    #[test]
    fn unknown_statement() {
        fails(
            "surface x;\n  render now;",
            2,
            3,
            "expected a statement, found `render`",
            "  |   render now;\n  |   ^^^^^^",
        );
        fails(
            "surface x; )",
            1,
            12,
            "expected a statement, found `)`",
            "  | surface x; )\n  |            ^",
        );
        fails("42;", 1, 1, "expected a statement, found `42`", "  | 42;\n  | ^^");
    }

    #[test]
    fn statement_punctuation_errors() {
        fails("let a 1;", 1, 7, "expected `=`, found `1`", "  | let a 1;\n  |       ^");
        fails(
            "let 1 = 2;",
            1,
            5,
            "expected a name, found `1`",
            "  | let 1 = 2;\n  |     ^",
        );
        fails(
            "fn f(a b) = a;",
            1,
            8,
            "expected `,` or `)`, found `b`",
            "  | fn f(a b) = a;\n  |        ^",
        );
        fails(
            "fn f = 1;",
            1,
            6,
            "expected `(`, found `=`",
            "  | fn f = 1;\n  |      ^",
        );
        fails(
            "bounds [0,0,0] [1,1,1];",
            1,
            16,
            "expected `..`, found `[`",
            "  | bounds [0,0,0] [1,1,1];\n  |                ^",
        );
    }

    #[test]
    fn blobs_block_errors() {
        fails(
            "blobs b\n  blob [0,0,0] radius 1;\n}",
            2,
            3,
            "expected `{`, found keyword `blob`",
            "  |   blob [0,0,0] radius 1;\n  |   ^^^^",
        );
        fails(
            "blobs b {\n  blob [0,0,0] 1;\n}",
            2,
            16,
            "expected `radius`, found `1`",
            "  |   blob [0,0,0] 1;\n  |                ^",
        );
        fails(
            "blobs b {\n  blob [0,0,0] radius 1;\n",
            2,
            25,
            "expected `kernel`, `blob` or `}`, found end of file",
            "  |   blob [0,0,0] radius 1;\n  |                         ^",
        );
        fails(
            "blobs b {\n  sphere [0,0,0] radius 1;\n}",
            2,
            3,
            "expected `kernel`, `blob` or `}`, found `sphere`",
            "  |   sphere [0,0,0] radius 1;\n  |   ^^^^^^",
        );
        fails(
            "blobs b { kernel blinn;\n  kernel wyvill; }",
            2,
            3,
            "second `kernel` line in `blobs b`",
            "  |   kernel wyvill; }\n  |   ^^^^^^^^^^^^^^",
        );
    }

    // ------------------------------------------------------------ nesting

    /// `n` nested parentheses around `x`.
    fn nested(n: usize) -> String {
        format!("surface {}x{};", "(".repeat(n), ")".repeat(n))
    }

    #[test]
    fn nesting_up_to_the_limit_is_accepted() {
        let e = surf(&nested(ast::MAX_NESTING)[8..8 + 2 * ast::MAX_NESTING + 1]);
        assert_eq!(e.kind, ExprKind::Name("x".into()));
        // Calls, vectors and parentheses all count, mixed.
        let mut s = String::new();
        for i in 0..ast::MAX_NESTING {
            s.push_str(["f(", "[0, 0, ", "("][i % 3]);
        }
        s.push('x');
        for i in (0..ast::MAX_NESTING).rev() {
            s.push_str([")", "]", ")"][i % 3]);
        }
        assert!(parse(&format!("surface {s};")).is_ok());
    }

    #[test]
    fn nesting_beyond_the_limit_is_an_error_at_the_culprit() {
        let src = nested(ast::MAX_NESTING + 1);
        let e = err(&src);
        assert_eq!(e.diag.message, "nesting deeper than 256 brackets");
        assert_eq!(e.diag.span, sp(8 + 256, 8 + 257));
        assert_eq!((e.line, e.column), (1, 8 + 257));
        let src = format!("surface f({}1{});", "[".repeat(256), "]".repeat(256));
        assert_eq!(err(&src).diag.span.start, 8 + 2 + 255);
    }

    #[test]
    fn brackets_in_comments_do_not_count() {
        let src = format!("# {}\nsurface x;", "(".repeat(10_000));
        assert!(parse(&src).is_ok());
    }

    #[test]
    fn hundred_thousand_nested_parentheses_give_an_error() {
        for open in ["(", "[", "f("] {
            let src = format!("surface {}x{};", open.repeat(100_000), ")".repeat(100_000));
            let e = err(&src);
            assert_eq!(e.diag.message, "nesting deeper than 256 brackets");
            assert!(e.text.contains("^"), "{}", e.text);
            // Unclosed ones too.
            assert!(parse(&open.repeat(100_000)).is_err());
        }
    }

    // --------------------------------------------------------- big inputs

    /// About 4.5 s with the project's `[profile.test] opt-level = 2` on a
    /// busy 2-core machine, 1.6 GB peak... see the report for numbers; at
    /// opt-level 0 pest alone takes about 35 s.
    #[test]
    fn ten_megabytes_of_sums_parse_flat() {
        let terms = 5_000_000;
        let mut src = String::with_capacity(2 * terms + 16);
        src.push_str("surface ");
        for _ in 0..terms {
            src.push_str("1+");
        }
        src.push_str("1;");
        assert!(src.len() > 10_000_000);
        let start = std::time::Instant::now();
        let p = ok(&src);
        eprintln!("10 MB sum parsed in {:?}", start.elapsed());
        let StmtKind::Surface(e) = &p.stmts[0].kind else {
            panic!()
        };
        let ExprKind::Sum(_, rest) = &e.kind else { panic!() };
        assert_eq!(rest.len(), terms);
        assert_eq!(e.span, sp(8, src.len() - 1));
    }

    #[test]
    fn long_flat_chains_of_every_operator() {
        let n = 200_000;
        let cases = [
            (format!("x{}", "*x".repeat(n)), "prod"),
            (format!("{}x", "-".repeat(n)), "neg"),
            (format!("x{}", "^2".repeat(n)), "pow"),
            (format!("p{}", ".x".repeat(n)), "comp"),
            (format!("x{}", "-x".repeat(n)), "sum"),
        ];
        for (e, what) in cases {
            let e = surf(&e);
            let len = match &e.kind {
                ExprKind::Product(_, rest) => rest.len(),
                ExprKind::Neg { count, .. } => *count,
                ExprKind::Pow(_, exps) => exps.len(),
                ExprKind::Component(_, names) => names.len(),
                ExprKind::Sum(_, rest) => rest.len(),
                _ => 0,
            };
            assert_eq!(len, n, "{what}");
        }
        let mut many = String::new();
        for i in 0..50_000 {
            many.push_str(&format!("let a{i} = [{i}, -{i}, {i}.5];\n"));
        }
        assert_eq!(ok(&many).stmts.len(), 50_000);
    }

    #[test]
    fn long_broken_input_fails_cleanly() {
        let mut src = "surface ".to_string() + &"1+".repeat(1_000_000);
        src.push(';');
        let e = err(&src);
        assert_eq!(e.diag.message, "expected an expression, found `;`");
        assert_eq!(e.diag.span.start, src.len() - 1);
        assert!(e.text.contains("  | ...1+1+1+"), "{}", e.text);
        assert!(
            e.text
                .ends_with("1+1+;\n  |                                                                ^"),
            "{}",
            e.text
        );
    }

    // ----------------------------------------------------------- examples

    #[test]
    fn every_example_file_parses() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("examples");
        let mut count = 0;
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_some_and(|e| e == "imp") {
                let src = std::fs::read_to_string(&path).unwrap();
                if let Err(e) = parse(&src) {
                    panic!("{}", e.locate(&path.display().to_string(), &src));
                }
                count += 1;
            }
        }
        assert!(count >= 10, "only {count} examples in {}", dir.display());
    }

    // ---------------------------------------------------------- proptests

    /// An expression as tokens, from a small random grammar.
    fn expr_tokens() -> impl Strategy<Value = Vec<String>> {
        let leaf = prop_oneof![
            (0u32..1000).prop_map(|n| vec![n.to_string()]),
            prop::sample::select(vec![".5", "1.25", "2e-3", "3E+2"]).prop_map(|s| vec![s.to_string()]),
            prop::sample::select(vec!["x", "y", "z", "p", "pi", "tau", "radius", "eye", "q_1"])
                .prop_map(|s| vec![s.to_string()]),
        ];
        leaf.prop_recursive(5, 48, 4, |inner| {
            let ops = prop::sample::select(vec!["+", "-", "*", "/", "^"]);
            prop_oneof![
                (inner.clone(), ops, inner.clone()).prop_map(|(a, op, b)| {
                    let mut v = a;
                    v.push(op.to_string());
                    v.extend(b);
                    v
                }),
                inner.clone().prop_map(|a| {
                    let mut v = vec!["-".to_string()];
                    v.extend(a);
                    v
                }),
                (
                    inner.clone(),
                    prop::sample::select(vec![None, Some(".x"), Some(".y"), Some(".z")])
                )
                    .prop_map(|(a, c)| {
                        let mut v = vec!["(".to_string()];
                        v.extend(a);
                        v.push(")".into());
                        v.extend(c.map(String::from));
                        v
                    }),
                (
                    prop::sample::select(vec!["f", "max", "noise"]),
                    prop::collection::vec(inner.clone(), 0..4)
                )
                    .prop_map(|(f, args)| {
                        let mut v = vec![f.to_string(), "(".into()];
                        for (i, a) in args.into_iter().enumerate() {
                            if i > 0 {
                                v.push(",".into());
                            }
                            v.extend(a);
                        }
                        v.push(")".into());
                        v
                    }),
                (inner.clone(), inner.clone(), inner).prop_map(|(a, b, c)| {
                    let mut v = vec!["[".to_string()];
                    v.extend(a);
                    v.push(",".into());
                    v.extend(b);
                    v.push(",".into());
                    v.extend(c);
                    v.push("]".into());
                    v
                }),
            ]
        })
    }

    /// A program as tokens: one of each statement form around random expressions.
    fn program_tokens() -> impl Strategy<Value = Vec<String>> {
        (expr_tokens(), expr_tokens(), expr_tokens()).prop_map(|(a, b, c)| {
            let mut v: Vec<String> = Vec::new();
            let mut push = |s: &str| v.extend(s.split(' ').map(String::from));
            push("bounds [ -1 , -1 , -1 ] .. [ 1 , 1 , 1 ] ;");
            push("let k =");
            v.extend(a.clone());
            let mut push = |s: &str| v.extend(s.split(' ').map(String::from));
            push("; fn f ( q , r ) =");
            v.extend(b.clone());
            let mut push = |s: &str| v.extend(s.split(' ').map(String::from));
            push("; blobs b { kernel blinn ; blob [ 0 , 0 , 0 ] radius 1 strength 2 ; blob p radius");
            v.extend(c.clone());
            let mut push = |s: &str| v.extend(s.split(' ').map(String::from));
            push("; } surface");
            v.extend(a);
            let mut push = |s: &str| v.extend(s.split(' ').map(String::from));
            push("; camera fov 30 eye");
            v.extend(b);
            let mut push = |s: &str| v.extend(s.split(' ').map(String::from));
            push("; light [ 1 , 2 , 3 ] 0.5 ; light");
            v.extend(c);
            let mut push = |s: &str| v.extend(s.split(' ').map(String::from));
            push("; lipschitz 3 ; color [ 1 , 0 , 0 ] ; background [ 0 , 0 , 0 ] ; seed 7 ;");
            v
        })
    }

    /// Whitespace and comments that may stand between two tokens.
    fn separator() -> impl Strategy<Value = String> {
        prop::sample::select(vec![
            " ",
            "  ",
            "\n",
            "\t",
            "\r\n",
            " # comment ( [ ^ - \n",
            "#\n",
            "\n\n  # x\n  ",
            "# ##\n\t",
        ])
        .prop_map(String::from)
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(200))]

        #[test]
        fn layout_does_not_change_the_tree(
            tokens in program_tokens(),
            seps in prop::collection::vec(separator(), 400),
        ) {
            let plain = tokens.join(" ");
            let mut spaced = String::new();
            for (i, t) in tokens.iter().enumerate() {
                spaced.push_str(&seps[i % seps.len()]);
                spaced.push_str(t);
            }
            spaced.push_str(&seps[tokens.len() % seps.len()]);
            let mut a = parse(&plain).map_err(|e| e.locate("plain", &plain).to_string()).unwrap();
            let mut b = parse(&spaced).map_err(|e| e.locate("spaced", &spaced).to_string()).unwrap();
            check_spans(&plain, &a);
            check_spans(&spaced, &b);
            strip(&mut a);
            strip(&mut b);
            prop_assert_eq!(a, b);
        }

        #[test]
        fn random_token_soup_never_panics(
            parts in prop::collection::vec(
                prop::sample::select(vec![
                    "surface", "let", "fn", "blobs", "blob", "kernel", "radius", "strength",
                    "camera", "eye", "target", "fov", "light", "color", "background", "seed",
                    "bounds", "lipschitz", "x", "p", "f", "1", ".5", "2e-3", "1e", "(", ")",
                    "[", "]", "{", "}", ",", ";", "..", ".", ".x", "+", "-", "*", "/", "^", "=",
                    "#", "\n", " ", "é", "\u{0}", "$",
                ]),
                0..60,
            ),
        ) {
            let src: String = parts.concat();
            check_no_panic(&src);
        }

        #[test]
        fn arbitrary_text_never_panics(src in "\\PC{0,200}") {
            check_no_panic(&src);
        }

        #[test]
        fn mutated_programs_never_panic(
            tokens in program_tokens(),
            cuts in prop::collection::vec((any::<prop::sample::Index>(), 0u8..4, any::<char>()), 1..6),
        ) {
            let mut src = tokens.join(" ");
            for (at, how, c) in cuts {
                let mut i = at.index(src.len() + 1);
                while !src.is_char_boundary(i) {
                    i -= 1;
                }
                match how {
                    0 => { src.insert(i, c); }
                    1 => { if i < src.len() { src.remove(i); } }
                    2 => src.truncate(i),
                    _ => { src.insert_str(i, "(["); }
                }
            }
            check_no_panic(&src);
        }
    }

    /// Checks that every span of the tree covers exactly its construct:
    /// names and numbers spell themselves, nothing starts or ends with
    /// layout, children lie inside their parents.
    fn check_spans(src: &str, p: &Program) {
        fn text(src: &str, span: Span) -> &str {
            let t = &src[span.start..span.end];
            assert!(!t.is_empty(), "empty span {span:?}");
            assert_eq!(t, t.trim(), "layout at the edge of {span:?}");
            assert!(!t.ends_with('#'), "{t:?}");
            t
        }
        fn expr(src: &str, e: &Expr, parent: Span) {
            assert!(
                parent.start <= e.span.start && e.span.end <= parent.end,
                "{e:?} outside {parent:?}"
            );
            let t = text(src, e.span);
            let ident = |i: &Ident| assert_eq!(text(src, i.span), i.name);
            match &e.kind {
                // A parenthesised operand spans its parentheses.
                ExprKind::Num(_) | ExprKind::Name(_) if t.starts_with('(') => {
                    assert!(t.ends_with(')'), "{t}")
                }
                ExprKind::Num(v) => assert_eq!(t.parse::<f64>().ok(), Some(*v), "{t}"),
                ExprKind::Name(n) => assert_eq!(t, n),
                ExprKind::Vector(v) => v.iter().for_each(|c| expr(src, c, e.span)),
                ExprKind::Sum(first, rest) => {
                    expr(src, first, e.span);
                    rest.iter().for_each(|(_, t)| expr(src, t, e.span));
                }
                ExprKind::Product(first, rest) => {
                    expr(src, first, e.span);
                    rest.iter().for_each(|(_, t)| expr(src, t, e.span));
                }
                ExprKind::Neg { operand, .. } => expr(src, operand, e.span),
                ExprKind::Pow(base, exps) => {
                    expr(src, base, e.span);
                    exps.iter().for_each(|x| expr(src, x, e.span));
                }
                ExprKind::Component(base, names) => {
                    expr(src, base, e.span);
                    names.iter().for_each(ident);
                }
                ExprKind::Call { name, args } => {
                    ident(name);
                    args.iter().for_each(|a| expr(src, a, e.span));
                }
            }
        }
        for s in &p.stmts {
            let t = text(src, s.span);
            assert!(t.ends_with(';') || t.ends_with('}'), "{t}");
            let mut exprs: Vec<&Expr> = Vec::new();
            match &s.kind {
                StmtKind::Bounds { lo, hi } => exprs.extend([lo, hi]),
                StmtKind::Let { name, value } => {
                    assert_eq!(text(src, name.span), name.name);
                    exprs.push(value);
                }
                StmtKind::Fn { name, params, body } => {
                    assert_eq!(text(src, name.span), name.name);
                    params.iter().for_each(|p| assert_eq!(text(src, p.span), p.name));
                    exprs.push(body);
                }
                StmtKind::Blobs { blobs, .. } => {
                    for b in blobs {
                        assert!(text(src, b.span).starts_with("blob"));
                        exprs.extend([&b.center, &b.radius]);
                        exprs.extend(b.strength.as_ref());
                    }
                }
                StmtKind::Surface(e)
                | StmtKind::Lipschitz(e)
                | StmtKind::Color(e)
                | StmtKind::Background(e)
                | StmtKind::Seed(e) => exprs.push(e),
                StmtKind::Camera { eye, target, fov } => exprs.extend([eye, target, fov].into_iter().flatten()),
                StmtKind::Light { position, intensity } => {
                    exprs.push(position);
                    exprs.extend(intensity.as_ref());
                }
            }
            exprs.into_iter().for_each(|e| expr(src, e, s.span));
        }
    }

    /// Parses and renders any error, which must point inside the source.
    fn check_no_panic(src: &str) {
        if let Err(d) = parse(src) {
            assert!(d.span.start <= d.span.end && d.span.end <= src.len(), "{d:?}");
            assert!(!d.message.contains("internal"), "{src:?}: {d:?}");
            let _ = d.locate("t.imp", src).to_string();
        }
    }
}
