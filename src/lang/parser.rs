//! Source text to [`ast::Program`]: the pest grammar `grammar/imp.pest`, a
//! bracket-depth prescan, a tree builder and readable syntax errors.
//!
//! Nothing here recurses deeper than the bracket nesting of the input: the
//! grammar writes operator chains as repetitions (so pest produces them as
//! flat sequences of operands), the builder turns each chain into the flat
//! [`ExprKind`] nodes with loops, and [`parse`] rejects nesting deeper than
//! [`ast::MAX_NESTING`] before pest starts.
//!
//! Binary operators are silent in the grammar, to keep pest's memory at one
//! pair per operand: the builder reads each operator from the source text
//! between two operands, where only whitespace, comments and the operator
//! can be.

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

    /// An `expr` or `paren` pair: a flat chain of operands.
    fn expr(&self, pair: P<'s>) -> Result<Expr, Diagnostic> {
        let span = span_of(&pair);
        let rule = pair.as_rule();
        if rule != Rule::expr && rule != Rule::paren {
            return Err(internal(span));
        }
        let mut chain = Chain {
            builder: self,
            tokens: pair.into_inner().peekable(),
            last_end: span.start,
            span,
        };
        let mut e = chain.sum()?;
        if chain.tokens.peek().is_some() {
            return Err(internal(span));
        }
        if rule == Rule::paren {
            // The parentheses belong to the operand they enclose.
            e.span = span;
        }
        Ok(e)
    }

    /// A primary operand: number, name, call, vector or parenthesised chain.
    fn primary(&self, pair: P<'s>) -> Result<Expr, Diagnostic> {
        let span = span_of(&pair);
        let kind = match pair.as_rule() {
            Rule::number => ExprKind::Num(number(&pair)?),
            Rule::ident => ExprKind::Name(pair.as_str().to_string()),
            Rule::call => self.call(pair)?,
            Rule::vector => self.vector(pair)?,
            Rule::paren => return self.expr(pair),
            _ => return Err(internal(span)),
        };
        Ok(Expr { kind, span })
    }

    /// `name(args...)`
    fn call(&self, pair: P<'s>) -> Result<ExprKind, Diagnostic> {
        let span = span_of(&pair);
        let mut inner = pair.into_inner();
        let name = match inner.next() {
            Some(p) if p.as_rule() == Rule::ident => ident(p),
            _ => return Err(internal(span)),
        };
        let args = inner.map(|p| self.expr(p)).collect::<Result<_, _>>()?;
        Ok(ExprKind::Call { name, args })
    }

    /// `[a, b, c]`: exactly three components.
    fn vector(&self, pair: P<'s>) -> Result<ExprKind, Diagnostic> {
        let span = span_of(&pair);
        let items: Vec<Expr> = pair.into_inner().map(|p| self.expr(p)).collect::<Result<_, _>>()?;
        let n = items.len();
        let three: Box<[Expr; 3]> = items
            .into_boxed_slice()
            .try_into()
            .map_err(|_| Diagnostic::new(span, format!("a vector has 3 components, this one has {n}")))?;
        Ok(ExprKind::Vector(three))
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
fn number(pair: &P<'_>) -> Result<f64, Diagnostic> {
    let text = pair.as_str();
    match text.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        Ok(_) => Err(Diagnostic::new(span_of(pair), format!("number `{text}` is too large"))),
        Err(_) => Err(internal(span_of(pair))),
    }
}

/// Wraps `operand` in `count` minus signs, the first of which starts at `start`.
fn negate(count: usize, start: usize, operand: Expr) -> Expr {
    if count == 0 {
        return operand;
    }
    let span = Span::new(start, operand.span.end);
    Expr {
        kind: ExprKind::Neg {
            count,
            operand: Box::new(operand),
        },
        span,
    }
}

/// The operands of one chain (the children of an `expr` or `paren` pair), read
/// by precedence level with loops: sum, product, unary, power, postfix.
struct Chain<'s, 'b> {
    /// For primaries and the source text.
    builder: &'b Builder<'s>,
    /// Operands, minus signs and components, in order.
    tokens: Peekable<Pairs<'s, Rule>>,
    /// End of the last token taken.
    last_end: usize,
    /// The whole chain, for internal errors.
    span: Span,
}

impl<'s> Chain<'s, '_> {
    /// The binary operator before the next token, if there is a next token.
    fn peek_op(&mut self) -> Result<Option<u8>, Diagnostic> {
        let Some(next) = self.tokens.peek() else {
            return Ok(None);
        };
        let start = next.as_span().start();
        let gap = self.builder.src.get(self.last_end..start).unwrap_or("");
        match first_code_byte(gap) {
            Some(op @ (b'+' | b'-' | b'*' | b'/' | b'^')) => Ok(Some(op)),
            _ => Err(internal(self.span)),
        }
    }

    /// `product (("+" | "-") product)*`
    fn sum(&mut self) -> Result<Expr, Diagnostic> {
        let first = self.product()?;
        let mut rest = Vec::new();
        while let Some(op @ (b'+' | b'-')) = self.peek_op()? {
            let op = if op == b'+' { AddOp::Add } else { AddOp::Sub };
            rest.push((op, self.product()?));
        }
        Ok(match rest.last() {
            None => first,
            Some((_, last)) => Expr {
                span: first.span.to(last.span),
                kind: ExprKind::Sum(Box::new(first), rest),
            },
        })
    }

    /// `unary (("*" | "/") unary)*`
    fn product(&mut self) -> Result<Expr, Diagnostic> {
        let first = self.unary()?;
        let mut rest = Vec::new();
        while let Some(op @ (b'*' | b'/')) = self.peek_op()? {
            let op = if op == b'*' { MulOp::Mul } else { MulOp::Div };
            rest.push((op, self.unary()?));
        }
        Ok(match rest.last() {
            None => first,
            Some((_, last)) => Expr {
                span: first.span.to(last.span),
                kind: ExprKind::Product(Box::new(first), rest),
            },
        })
    }

    /// `"-"* power`
    fn unary(&mut self) -> Result<Expr, Diagnostic> {
        let (count, start) = self.minus_signs();
        let operand = self.power()?;
        Ok(negate(count, start, operand))
    }

    /// `postfix ("^" "-"* postfix)*`
    fn power(&mut self) -> Result<Expr, Diagnostic> {
        let base = self.postfix()?;
        let mut exps = Vec::new();
        while let Some(b'^') = self.peek_op()? {
            let (count, start) = self.minus_signs();
            let e = self.postfix()?;
            exps.push(negate(count, start, e));
        }
        Ok(match exps.last() {
            None => base,
            Some(last) => Expr {
                span: base.span.to(last.span),
                kind: ExprKind::Pow(Box::new(base), exps),
            },
        })
    }

    /// `primary component*`
    fn postfix(&mut self) -> Result<Expr, Diagnostic> {
        let atom = self.tokens.next().ok_or_else(|| internal(self.span))?;
        self.last_end = atom.as_span().end();
        let base = self.builder.primary(atom)?;
        let mut names = Vec::new();
        while let Some(c) = self.tokens.next_if(|p| p.as_rule() == Rule::component) {
            let s = c.as_span();
            self.last_end = s.end();
            names.push(Ident {
                name: c.as_str().trim_start_matches('.').to_string(),
                span: Span::new(s.start() + 1, s.end()),
            });
        }
        Ok(match names.last() {
            None => base,
            Some(last) => Expr {
                span: base.span.to(last.span),
                kind: ExprKind::Component(Box::new(base), names),
            },
        })
    }

    /// Counts the `-` signs that come next; returns the count and where the
    /// first one starts.
    fn minus_signs(&mut self) -> (usize, usize) {
        let mut count = 0;
        let mut start = 0;
        while let Some(n) = self.tokens.next_if(|p| p.as_rule() == Rule::neg) {
            if count == 0 {
                start = n.as_span().start();
            }
            count += 1;
            self.last_end = n.as_span().end();
        }
        (count, start)
    }
}

/// The first byte of `text` that is not whitespace or part of a comment.
fn first_code_byte(text: &str) -> Option<u8> {
    let bytes = text.as_bytes();
    let mut i = 0;
    while i < bytes.len() {
        match bytes[i] {
            b' ' | b'\t' | b'\r' | b'\n' => i += 1,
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
    let looks_like_component =
        found.starts_with("`.") && found[2..].starts_with(|c: char| c.is_ascii_alphabetic() || c == '_');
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
            Diagnostic::new(Span::new(pos, pos), format!("cannot parse this file: {message}"))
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
        let code = code.trim_end_matches([' ', '\t', '\r']);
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
    fn comments_and_whitespace_are_free() {
        let src = "# header\nsurface#c\n  x # tail ( [ \n\t+\r\n1 ;# end";
        let s = one(src);
        let StmtKind::Surface(e) = s.kind else { panic!() };
        assert_eq!(sx(&e), "(sum x + 1)");
        assert_eq!(&src[s.span.start..s.span.end], "surface#c\n  x # tail ( [ \n\t+\r\n1 ;");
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

    /// Parses and renders any error, which must point inside the source.
    fn check_no_panic(src: &str) {
        if let Err(d) = parse(src) {
            assert!(d.span.start <= d.span.end && d.span.end <= src.len(), "{d:?}");
            assert!(!d.message.contains("internal"), "{src:?}: {d:?}");
            let _ = d.locate("t.imp", src).to_string();
        }
    }
}
#[cfg(test)]
mod timing_probe {
    use super::*;
    #[test]
    fn probe() {
        let terms = 5_000_000;
        let src = format!("surface {}1;", "1+".repeat(terms));
        let t = std::time::Instant::now();
        check_nesting(&src).unwrap();
        eprintln!("prescan {:?}", t.elapsed());
        let t = std::time::Instant::now();
        let mut pairs = ImpParser::parse(Rule::program, &src).unwrap();
        eprintln!("pest {:?}", t.elapsed());
        let t = std::time::Instant::now();
        let p = Builder { src: &src }.program(pairs.next().unwrap()).unwrap();
        eprintln!("build {:?}", t.elapsed());
        let t = std::time::Instant::now();
        drop(p);
        drop(pairs);
        eprintln!("drop {:?}", t.elapsed());
        eprintln!(
            "sizes Expr {} ExprKind {} Stmt {}",
            std::mem::size_of::<Expr>(),
            std::mem::size_of::<ExprKind>(),
            std::mem::size_of::<Stmt>()
        );
    }
}
