//! Lowering of the syntax tree to the scalar graph: name resolution, type
//! checking, inlining of user functions, and vec3 split into scalars.

use super::builtins::{self, expect_arity, radius_error};
use super::graph::{Graph, NodeId};
use super::value::Value;
use crate::blobs::{Blob, BlobSet, Kernel, BLOB_LIMIT};
use crate::json::Number;
use crate::lang::ast::{AddOp, BlobDef, Expr, ExprKind, Ident, MulOp};
use crate::lang::{Diagnostic, Span};
use crate::tape::{BinaryOp, UnaryOp};
use std::collections::HashMap;

/// Most nested lowering steps (expression depth summed over inlined calls).
pub const MAX_DEPTH: usize = 2000;
/// Most nodes in all: expression nodes lowered, inlined calls included,
/// plus the graph nodes they make. A guard against exponential inlining
/// (`fn f2(v) = f1(f1(v))` ...), checked before each call is expanded
/// (by the callee's expression count, known from its definition) and as
/// the graph grows (a vector function makes several graph nodes per
/// expression node).
pub const MAX_WORK: usize = 20_000_000;

/// What a global name stands for.
#[derive(Clone, Debug)]
pub enum Def<'a> {
    /// A `let` value.
    Value(Value),
    /// A user function.
    Fn {
        /// Parameter names.
        params: &'a [Ident],
        /// Body.
        body: &'a Expr,
    },
    /// A `blobs` set, by index.
    Blobs(u16),
}

/// A global definition with the position of its statement.
#[derive(Clone, Debug)]
pub struct Global<'a> {
    /// The definition.
    pub def: Def<'a>,
    /// Statement number; a use must come from a later statement.
    pub order: usize,
}

/// The names visible while lowering one expression.
pub struct Scope<'s> {
    /// Function parameters (empty at top level).
    pub params: &'s HashMap<&'s str, Value>,
    /// Parameters known by name only: those of a function whose body
    /// [`Lowerer::check_fn_names`] checks before any call gives them values.
    pub named: &'s [Ident],
    /// Only globals with `order < visible_before` are visible.
    pub visible_before: usize,
    /// The function being inlined, for the recursion message.
    pub in_fn: Option<&'s str>,
}

/// The lowering state shared by all statements of a file.
pub struct Lowerer<'a> {
    /// The graph being built, with its blob sets, boxes and noise.
    pub graph: Graph,
    /// Global names.
    pub globals: HashMap<&'a str, Global<'a>>,
    /// Every name the file defines anywhere, to tell "used before its
    /// definition" from "unknown".
    pub declared: std::collections::HashSet<&'a str>,
    /// The value of the time `t`.
    pub time: f64,
    /// Whether some expression used the time.
    pub uses_time: bool,
    depth: usize,
    work: usize,
    /// The expression nodes one call of each user function lowers, its
    /// callees' bodies included.
    fn_costs: HashMap<&'a str, usize>,
}

/// The name of the time, set from outside the file (`--time`); unlike the
/// built-in names, a file may define its own `t`, which then stands for it.
pub const TIME: &str = "t";

/// Built-in variable and constant names.
pub const BUILTIN_NAMES: &[&str] = &["x", "y", "z", "p", "pi", "tau"];

/// What a name is used as, and so which names "did you mean" may offer: a
/// call is offered functions (built-in, `fn`, blob sets), a plain name
/// values (parameters, `let`s, `x y z p pi tau`), since a name of the other
/// kind would only fail there in turn.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// A plain name.
    Value,
    /// The name of a call.
    Function,
}

impl<'a> Lowerer<'a> {
    /// A lowerer for a file whose noise seed is `seed`.
    pub fn new(seed: u64) -> Self {
        Lowerer {
            graph: Graph::seeded(seed),
            globals: HashMap::new(),
            declared: Default::default(),
            time: 0.0,
            uses_time: false,
            depth: 0,
            work: 0,
            fn_costs: HashMap::new(),
        }
    }

    /// Defines a global name, rejecting the built-in values and
    /// redefinitions. A built-in function's name may be taken: the file's
    /// definition then stands for it in that file, so that files keep their
    /// meaning when a built-in is added.
    pub fn define(&mut self, name: &'a Ident, def: Def<'a>, order: usize) -> Result<(), Diagnostic> {
        if BUILTIN_NAMES.contains(&name.name.as_str()) {
            return Err(Diagnostic::new(
                name.span,
                format!("`{}` is a built-in name and cannot be redefined", name.name),
            ));
        }
        if self.globals.contains_key(name.name.as_str()) {
            return Err(Diagnostic::new(
                name.span,
                format!("`{}` is already defined", name.name),
            ));
        }
        if let Def::Fn { params, body } = def {
            let cost = self.call_cost(params, body);
            self.fn_costs.insert(&name.name, cost);
        }
        self.globals.insert(&name.name, Global { def, order });
        Ok(())
    }

    /// The expression nodes a call of the function `params -> body` lowers:
    /// one per node of the body, plus each called user function's cost
    /// (its callees are defined before it, so their costs are known).
    fn call_cost(&self, params: &[Ident], body: &Expr) -> usize {
        let mut cost = 0usize;
        let mut todo = vec![body];
        while let Some(e) = todo.pop() {
            cost = cost.saturating_add(1);
            if let ExprKind::Call { name, .. } = &e.kind {
                if !params.iter().any(|p| p.name == name.name) {
                    if let Some(c) = self.fn_costs.get(name.name.as_str()) {
                        cost = cost.saturating_add(*c);
                    }
                }
            }
            e.push_operands(&mut todo);
        }
        cost
    }

    /// The error of a surface over [`MAX_WORK`] nodes, at `span`.
    fn too_large(span: Span) -> Diagnostic {
        Diagnostic::new(
            span,
            "the surface is too large: over 20 million nodes (counting each call of a function anew)",
        )
    }

    /// Lowers `e` in `scope`.
    pub fn expr(&mut self, e: &Expr, scope: &Scope) -> Result<Value, Diagnostic> {
        self.work += 1;
        if self.work + self.graph.nodes().len() > MAX_WORK {
            return Err(Self::too_large(e.span));
        }
        self.depth += 1;
        if self.depth > MAX_DEPTH {
            self.depth -= 1;
            return Err(Diagnostic::new(
                e.span,
                format!("expression nested too deeply after inlining functions (limit {MAX_DEPTH})"),
            ));
        }
        let r = self.expr_inner(e, scope);
        self.depth -= 1;
        r
    }

    fn expr_inner(&mut self, e: &Expr, scope: &Scope) -> Result<Value, Diagnostic> {
        let span = e.span;
        match &e.kind {
            ExprKind::Num(v) => Ok(Value::Scalar(self.graph.constant_node(*v, span))),
            ExprKind::Name(name) => self.name(name, span, scope),
            ExprKind::Vector(items) => {
                let mut out = [0; 3];
                for (o, item) in out.iter_mut().zip(items.iter()) {
                    *o = self.expr(item, scope)?.scalar(item.span, "a vector component")?;
                }
                Ok(Value::Vector(out))
            }
            ExprKind::Vector2(items) => {
                let mut out = [0; 2];
                for (o, item) in out.iter_mut().zip(items.iter()) {
                    *o = self.expr(item, scope)?.scalar(item.span, "a vector component")?;
                }
                Ok(Value::Vec2(out))
            }
            ExprKind::Sum(first, rest) => {
                let mut acc = self.expr(first, scope)?;
                for (op, term) in rest {
                    let t = self.expr(term, scope)?;
                    let bop = match op {
                        AddOp::Add => BinaryOp::Add,
                        AddOp::Sub => BinaryOp::Sub,
                    };
                    acc = self.add_sub(bop, acc, t, span, term.span)?;
                }
                Ok(acc)
            }
            ExprKind::Product(first, rest) => {
                let mut acc = self.expr(first, scope)?;
                let mut acc_span = first.span;
                for (op, factor) in rest {
                    let f = self.expr(factor, scope)?;
                    acc = self.mul_div(*op, acc, f, span, acc_span, factor.span)?;
                    acc_span = acc_span.to(factor.span);
                }
                Ok(acc)
            }
            ExprKind::Neg { count, operand } => {
                let v = self.expr(operand, scope)?;
                Ok(if count % 2 == 1 { self.neg(v, span) } else { v })
            }
            ExprKind::Pow(base, exps) => self.pow(base, exps, span, scope),
            ExprKind::Component(base, fields) => {
                let mut v = self.expr(base, scope)?;
                for f in fields {
                    v = component(v, f)?;
                }
                Ok(v)
            }
            ExprKind::Call { name, args } => self.call(name, args, span, scope),
        }
    }

    fn name(&mut self, name: &str, span: Span, scope: &Scope) -> Result<Value, Diagnostic> {
        if let Some(v) = scope.params.get(name) {
            return Ok(*v);
        }
        match name {
            "x" | "y" | "z" => {
                let axis = name.as_bytes()[0] - b'x';
                return Ok(Value::Scalar(self.graph.input(axis, span)));
            }
            "p" => {
                let v = [0, 1, 2].map(|a| self.graph.input(a, span));
                return Ok(Value::Vector(v));
            }
            "pi" => return Ok(Value::Scalar(self.graph.constant_node(std::f64::consts::PI, span))),
            "tau" => return Ok(Value::Scalar(self.graph.constant_node(std::f64::consts::TAU, span))),
            _ if self.is_time(name) => {
                self.uses_time = true;
                return Ok(Value::Scalar(self.graph.constant_node(self.time, span)));
            }
            _ => {}
        }
        let g = self.visible(name, span, scope, Kind::Value)?;
        match &g.def {
            Def::Value(v) => Ok(*v),
            Def::Fn { .. } => Err(Diagnostic::new(
                span,
                format!("`{name}` is a function: call it as `{name}(...)`"),
            )),
            Def::Blobs(_) => Err(Diagnostic::new(
                span,
                format!("`{name}` is a blob set: call it with a point, as `{name}(p)`"),
            )),
        }
    }

    /// Whether `name` is the time: `t`, where the file defines no `t` of its own.
    fn is_time(&self, name: &str) -> bool {
        name == TIME && !self.declared.contains(TIME)
    }

    /// The global `name`, used as `kind`, if the scope may see it, else the
    /// right error.
    fn visible(&self, name: &str, span: Span, scope: &Scope, kind: Kind) -> Result<Global<'a>, Diagnostic> {
        match self.globals.get(name) {
            Some(g) if g.order < scope.visible_before => Ok(g.clone()),
            Some(_) if scope.in_fn == Some(name) => Err(Diagnostic::new(
                span,
                format!("recursion is not allowed: `{name}` calls itself"),
            )),
            Some(_) => Err(Diagnostic::new(span, format!("`{name}` is used before its definition"))),
            None if self.declared.contains(name) => {
                Err(Diagnostic::new(span, format!("`{name}` is used before its definition")))
            }
            None => {
                let mut msg = format!("unknown name `{name}`");
                if let Some(s) = self.suggest(name, scope, kind) {
                    msg.push_str(&format!(" (did you mean `{s}`?)"));
                }
                Err(Diagnostic::new(span, msg))
            }
        }
    }

    /// Checks that every name in the body of `fn name(params)`, statement
    /// `order` of the file, is a parameter, a built-in, or a global defined
    /// before it. A function is lowered only where it is called, so without
    /// this a misspelt name in one never called would go unnoticed.
    pub fn check_fn_names(&self, name: &str, params: &[Ident], body: &Expr, order: usize) -> Result<(), Diagnostic> {
        let none = HashMap::new();
        let scope = Scope {
            params: &none,
            named: params,
            visible_before: order,
            in_fn: Some(name),
        };
        let is_param = |n: &str| params.iter().any(|p| p.name == n);
        let mut todo = vec![body];
        while let Some(e) = todo.pop() {
            match &e.kind {
                ExprKind::Name(n) if !is_param(n) && !BUILTIN_NAMES.contains(&n.as_str()) && !self.is_time(n) => {
                    self.visible(n, e.span, &scope, Kind::Value)?;
                }
                ExprKind::Call { name: callee, .. } => {
                    if callee.name == name {
                        return Err(Diagnostic::new(
                            callee.span,
                            format!("recursion is not allowed: `{name}` calls itself"),
                        ));
                    }
                    if !is_param(&callee.name) && builtins::find(&callee.name).is_none() {
                        self.visible(&callee.name, callee.span, &scope, Kind::Function)?;
                    }
                }
                _ => {}
            }
            e.push_operands(&mut todo);
        }
        Ok(())
    }

    /// The closest known name of `kind`, for "did you mean".
    fn suggest(&self, name: &str, scope: &Scope, kind: Kind) -> Option<String> {
        let globals = self.globals.iter().filter(|(_, g)| {
            let function = matches!(g.def, Def::Fn { .. } | Def::Blobs(_));
            function == (kind == Kind::Function)
        });
        let candidates: Vec<&str> = match kind {
            Kind::Value => scope
                .params
                .keys()
                .copied()
                .chain(scope.named.iter().map(|p| p.name.as_str()))
                .chain(BUILTIN_NAMES.iter().copied())
                .chain([TIME].into_iter().filter(|n| self.is_time(n)))
                .chain(globals.map(|(n, _)| *n))
                .collect(),
            Kind::Function => builtins::TABLE
                .iter()
                .map(|b| b.name)
                .chain(globals.map(|(n, _)| *n))
                .collect(),
        };
        candidates
            .into_iter()
            .filter_map(|c| Some((close_enough(name, c)?, c)))
            .min()
            .map(|(_, c)| c.to_string())
    }

    fn call(&mut self, name: &Ident, args: &[Expr], span: Span, scope: &Scope) -> Result<Value, Diagnostic> {
        if scope.params.contains_key(name.name.as_str()) {
            return Err(Diagnostic::new(
                name.span,
                format!("`{}` is a parameter, not a function", name.name),
            ));
        }
        let mut vals = Vec::with_capacity(args.len());
        for a in args {
            vals.push((self.expr(a, scope)?, a.span));
        }
        if let Some(builtin) = builtins::find(&name.name).filter(|_| !self.globals.contains_key(name.name.as_str())) {
            return builtin.call(&mut self.graph, &vals, span);
        }
        let g = self.visible(&name.name, name.span, scope, Kind::Function)?;
        match g.def {
            Def::Value(_) => Err(Diagnostic::new(
                name.span,
                format!("`{}` is a value, not a function", name.name),
            )),
            Def::Blobs(index) => {
                expect_arity(name, &vals, &["point"], span)?;
                let v = vals[0].0.vector(vals[0].1, "the point of a blob set")?;
                Ok(Value::Scalar(self.graph.blobs(v, index, span)))
            }
            Def::Fn { params, body } => {
                let names: Vec<&str> = params.iter().map(|p| p.name.as_str()).collect();
                expect_arity(name, &vals, &names, span)?;
                // Counted before it is expanded: a call too large is refused
                // at once, not after lowering most of it.
                let cost = self.fn_costs.get(name.name.as_str()).copied().unwrap_or(0);
                if self.work.saturating_add(self.graph.nodes().len()).saturating_add(cost) > MAX_WORK {
                    return Err(Self::too_large(span));
                }
                let bound: HashMap<&str, Value> = names.iter().copied().zip(vals.iter().map(|(v, _)| *v)).collect();
                let inner = Scope {
                    params: &bound,
                    named: &[],
                    visible_before: g.order,
                    in_fn: Some(&name.name),
                };
                self.expr(body, &inner)
            }
        }
    }

    /// `a + b` or `a - b` for two scalars or two vectors.
    fn add_sub(&mut self, op: BinaryOp, a: Value, b: Value, span: Span, b_span: Span) -> Result<Value, Diagnostic> {
        match (a, b) {
            (Value::Scalar(a), Value::Scalar(b)) => Ok(Value::Scalar(self.graph.binary(op, a, b, span))),
            (Value::Vector(a), Value::Vector(b)) => Ok(Value::Vector(
                [0, 1, 2].map(|i| self.graph.binary(op, a[i], b[i], span)),
            )),
            (Value::Vec2(a), Value::Vec2(b)) => {
                Ok(Value::Vec2([0, 1].map(|i| self.graph.binary(op, a[i], b[i], span))))
            }
            (a, b) => Err(Diagnostic::new(
                b_span,
                format!(
                    "type mismatch: cannot {} {} and {}",
                    if op == BinaryOp::Add { "add" } else { "subtract" },
                    a.type_name(),
                    b.type_name()
                ),
            )),
        }
    }

    fn mul_div(
        &mut self,
        op: MulOp,
        a: Value,
        b: Value,
        span: Span,
        a_span: Span,
        b_span: Span,
    ) -> Result<Value, Diagnostic> {
        let bop = match op {
            MulOp::Mul => BinaryOp::Mul,
            MulOp::Div => BinaryOp::Div,
        };
        match (a, b, op) {
            (Value::Scalar(a), Value::Scalar(b), _) => Ok(Value::Scalar(self.graph.binary(bop, a, b, span))),
            (Value::Vector(v), Value::Scalar(s), _) => Ok(Value::Vector(v.map(|c| self.graph.binary(bop, c, s, span)))),
            (Value::Vec2(v), Value::Scalar(s), _) => Ok(Value::Vec2(v.map(|c| self.graph.binary(bop, c, s, span)))),
            (Value::Scalar(s), Value::Vector(v), MulOp::Mul) => {
                Ok(Value::Vector(v.map(|c| self.graph.binary(bop, s, c, span))))
            }
            (Value::Scalar(s), Value::Vec2(v), MulOp::Mul) => {
                Ok(Value::Vec2(v.map(|c| self.graph.binary(bop, s, c, span))))
            }
            (Value::Scalar(_), b, MulOp::Div) => Err(Diagnostic::new(
                b_span,
                format!("type mismatch: cannot divide a scalar by {}", b.type_name()),
            )),
            (_, _, _) => Err(Diagnostic::new(
                a_span.to(b_span),
                format!(
                    "type mismatch: cannot {} two vectors (use dot or cross)",
                    if op == MulOp::Mul { "multiply" } else { "divide" }
                ),
            )),
        }
    }

    /// `-v` for a scalar or a vector.
    pub fn neg(&mut self, v: Value, span: Span) -> Value {
        match v {
            Value::Scalar(a) => Value::Scalar(self.graph.unary(UnaryOp::Neg, a, span)),
            Value::Vector(c) => Value::Vector(c.map(|a| self.graph.unary(UnaryOp::Neg, a, span))),
            Value::Vec2(c) => Value::Vec2(c.map(|a| self.graph.unary(UnaryOp::Neg, a, span))),
        }
    }

    fn pow(&mut self, base: &Expr, exps: &[Expr], span: Span, scope: &Scope) -> Result<Value, Diagnostic> {
        let b = self.expr(base, scope)?;
        let b = b.scalar(base.span, "the base of `^`")?;
        // Right-associative: fold the exponents from the right; all must be constants.
        let mut e: Option<f64> = None;
        for ex in exps.iter().rev() {
            let v = self.expr(ex, scope)?.scalar(ex.span, "an exponent")?;
            let c = self
                .graph
                .constant(v)
                .ok_or_else(|| Diagnostic::new(ex.span, "`^` needs a constant non-negative integer exponent"))?;
            let val = match e {
                None => c,
                Some(n) => c.powf(n),
            };
            e = Some(val);
        }
        let Some(n) = e else { return Ok(Value::Scalar(b)) };
        // The whole exponent, `2^0.5` of `x^2^0.5`.
        let exp_span = exps[0].span.to(exps[exps.len() - 1].span);
        if !(n >= 0.0 && n.fract() == 0.0 && n <= 1e6) {
            return Err(Diagnostic::new(
                exp_span,
                format!("`^` needs a non-negative integer exponent (at most 1000000), found {n}"),
            ));
        }
        Ok(Value::Scalar(self.powi(b, n as u64, span)))
    }

    /// `b^n` by repeated squaring.
    pub fn powi(&mut self, b: NodeId, n: u64, span: Span) -> NodeId {
        if n == 0 {
            return self.graph.constant_node(1.0, span);
        }
        let mut result: Option<NodeId> = None;
        let mut sq = b;
        let mut n = n;
        loop {
            if n & 1 == 1 {
                result = Some(match result {
                    None => sq,
                    Some(r) => self.graph.binary(BinaryOp::Mul, r, sq, span),
                });
            }
            n >>= 1;
            if n == 0 {
                break;
            }
            sq = self.graph.unary(UnaryOp::Square, sq, span);
        }
        result.unwrap_or(b)
    }

    /// Builds a blob set from its definitions; every number must be constant.
    pub fn blob_set(&mut self, kernel: Option<&Ident>, defs: &[BlobDef], scope: &Scope) -> Result<u16, Diagnostic> {
        let kernel = match kernel {
            None => Kernel::Wyvill,
            Some(k) => Kernel::from_name(&k.name).ok_or_else(|| {
                Diagnostic::new(
                    k.span,
                    format!("unknown kernel `{}` (use wyvill, blinn or metaball)", k.name),
                )
            })?,
        };
        let mut blobs = Vec::with_capacity(defs.len());
        for d in defs {
            let c = self.expr(&d.center, scope)?;
            let center = c.constant_vector(&self.graph, d.center.span, "a blob centre")?;
            let r = self.expr(&d.radius, scope)?;
            let radius = r.constant_scalar(&self.graph, d.radius.span, "a blob radius")?;
            if !Blob::radius_ok(radius) {
                return Err(Diagnostic::new(d.radius.span, radius_error("a blob radius", radius)));
            }
            let strength = match &d.strength {
                None => 1.0,
                Some(s) => {
                    let v = self.expr(s, scope)?;
                    let k = v.constant_scalar(&self.graph, s.span, "a blob strength")?;
                    if !Blob::tame(k) {
                        return Err(Diagnostic::new(s.span, magnitude_error("a blob strength", k)));
                    }
                    k
                }
            };
            if let Some(&c) = center.iter().find(|&&c| !Blob::tame(c)) {
                return Err(Diagnostic::new(
                    d.center.span,
                    magnitude_error("a blob centre's coordinates", c),
                ));
            }
            blobs.push(Blob {
                center,
                radius,
                strength,
            });
        }
        self.graph.add_blob_set(
            BlobSet::new(kernel, blobs),
            defs.first().map_or(Span::default(), |d| d.span),
        )
    }
}

/// The swizzle `.f` of `v`: one component (a scalar), two (a 2-vector) or
/// three (a vector), in any order, repeats allowed, of those `v` has
/// (`x y z` of a vector, `x y` of a 2-vector).
fn component(v: Value, f: &Ident) -> Result<Value, Diagnostic> {
    let comps = v.components();
    if let Value::Scalar(_) = v {
        return Err(Diagnostic::new(
            f.span,
            format!("type mismatch: `.{}` needs a vector, found a scalar", f.name),
        ));
    }
    let axis = |c: char| match c {
        'x' => Some(0),
        'y' => Some(1),
        'z' => Some(2),
        _ => None,
    };
    let picked: Option<Vec<usize>> = f.name.chars().map(axis).collect();
    let Some(picked) = picked.filter(|p| p.iter().all(|&i| i < comps.len())) else {
        let has = if comps.len() == 2 { ".x and .y" } else { ".x, .y and .z" };
        return Err(Diagnostic::new(
            f.span,
            format!("unknown component `.{}` of {} (it has {has})", f.name, v.type_name()),
        ));
    };
    Ok(match picked[..] {
        [i] => Value::Scalar(comps[i]),
        [i, j] => Value::Vec2([comps[i], comps[j]]),
        [i, j, k] => Value::Vector([comps[i], comps[j], comps[k]]),
        _ => {
            return Err(Diagnostic::new(
                f.span,
                format!("unknown component `.{}` (use one, two or three of x, y, z)", f.name),
            ))
        }
    })
}

/// Edit distance counting a swap of neighbours as one edit, like an
/// insertion, a deletion or a substitution (optimal string alignment; for
/// suggestions, names are short).
pub(super) fn edit_distance(a: &str, b: &str) -> usize {
    let (a, b): (Vec<char>, Vec<char>) = (a.chars().collect(), b.chars().collect());
    // Rows i - 2, i - 1 and i of the table.
    let mut before: Vec<usize> = Vec::new();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    for i in 0..a.len() {
        let mut cur = vec![i + 1; b.len() + 1];
        for j in 0..b.len() {
            let mut d = (prev[j] + usize::from(a[i] != b[j]))
                .min(prev[j + 1] + 1)
                .min(cur[j] + 1);
            if i > 0 && j > 0 && a[i] == b[j - 1] && a[i - 1] == b[j] {
                d = d.min(before[j - 1] + 1);
            }
            cur[j + 1] = d;
        }
        before = std::mem::replace(&mut prev, cur);
    }
    prev[b.len()]
}

/// Whether `candidate` is close enough to the unknown `name` to suggest:
/// at most one edit per three characters of `name` (at least one), so a
/// short name is not matched to an unrelated one (`foo` to `box`).
pub(super) fn close_enough(name: &str, candidate: &str) -> Option<usize> {
    let d = edit_distance(name, candidate);
    (d <= (name.chars().count() / 3).max(1) && d < candidate.chars().count().max(name.chars().count())).then_some(d)
}

/// The message for a blob's strength or centre coordinate `v` outside what a
/// blob set takes.
fn magnitude_error(what: &str, v: f64) -> String {
    format!(
        "{what} must be finite and at most {} in magnitude, found {}",
        Number(BLOB_LIMIT),
        Number(v)
    )
}
