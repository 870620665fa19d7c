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

use pest::iterators::{Pair, Pairs};
use pest::Parser as _;

mod expr;
mod syntax;
#[cfg(test)]
mod tests;

use super::ast::{self, BlobDef, Expr, ExprKind, Ident, Program, Stmt, StmtKind};
use super::{Diagnostic, Span};
use expr::{Chain, Frame};
use syntax::syntax_error;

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
            | Rule::kw_param
            | Rule::kw_in
            | Rule::kw_back
            | Rule::kw_shadows
            | Rule::kw_occlusion
            | Rule::kw_hard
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
            Rule::part_stmt => self.part(pair)?,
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
            Rule::color_stmt => StmtKind::Color {
                front: self.next_expr(&mut parts)?,
                back: self.opt_expr(&mut parts)?,
            },
            Rule::background_stmt => StmtKind::Background(self.next_expr(&mut parts)?),
            Rule::seed_stmt => StmtKind::Seed(self.next_expr(&mut parts)?),
            Rule::shadows_stmt => {
                let soft = parts.next_if(Rule::kw_soft).is_some();
                StmtKind::Shadows {
                    soft,
                    spread: self.opt_expr(&mut parts)?,
                }
            }
            Rule::occlusion_stmt => StmtKind::Occlusion(self.opt_expr(&mut parts)?),
            Rule::param_stmt => StmtKind::Param {
                name: ident(parts.expect(Rule::ident)?),
                default: self.next_expr(&mut parts)?,
                range: match self.opt_expr(&mut parts)? {
                    Some(low) => Some((low, self.next_expr(&mut parts)?)),
                    None => None,
                },
            },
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

    /// `camera eye E [target T] [fov F] [up U] [ortho H];`, parts in any order, each at most
    /// once, `eye` required.
    fn camera(&self, pair: P<'s>) -> Result<StmtKind, Diagnostic> {
        let stmt_span = span_of(&pair);
        let mut camera_kw = Span::new(stmt_span.start, stmt_span.start);
        let (mut eye, mut target, mut fov, mut up, mut ortho) = (None, None, None, None, None);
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
                Rule::kw_up => &mut up,
                Rule::kw_ortho => &mut ortho,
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
        Ok(StmtKind::Camera {
            eye,
            target,
            fov,
            up,
            ortho,
        })
    }

    /// `part NAME = EXPR [color FRONT [back BACK]] [specular K];`, the
    /// looks in any order, each at most once.
    fn part(&self, pair: P<'s>) -> Result<StmtKind, Diagnostic> {
        let stmt_span = span_of(&pair);
        let mut inner = pair.into_inner().filter(|p| p.as_rule() != Rule::kw_part);
        let name = ident(inner.next().ok_or_else(|| internal(stmt_span))?);
        let value = self.expr(inner.next().ok_or_else(|| internal(stmt_span))?)?;
        let (mut front, mut back, mut specular) = (None, None, None);
        while let Some(p) = inner.next() {
            let slot = match p.as_rule() {
                Rule::kw_color => &mut front,
                Rule::kw_back => &mut back,
                Rule::kw_specular => &mut specular,
                _ => return Err(internal(span_of(&p))),
            };
            let e = self.expr(inner.next().ok_or_else(|| internal(stmt_span))?)?;
            if slot.is_some() {
                return Err(Diagnostic::new(
                    span_of(&p),
                    format!("`{}` given twice in `part`", p.as_str()),
                ));
            }
            *slot = Some(e);
        }
        Ok(StmtKind::Part {
            name,
            value,
            front,
            back,
            specular,
        })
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
