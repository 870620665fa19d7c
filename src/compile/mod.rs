//! The compiler: syntax tree -> scalar SSA graph -> register-allocated tape,
//! plus the scene settings of the file.
//!
//! Lowering (`lower`) resolves names, checks types and inlines user
//! functions; the graph (`graph`) folds constants and shares common
//! subexpressions as nodes are created; the scheduler (`schedule`)
//! drops dead nodes and assigns registers.

mod builtins;
#[cfg(test)]
mod distance_tests;
mod graph;
mod lower;
mod schedule;
mod surface;
#[cfg(test)]
mod tests;
#[cfg(test)]
mod toolkit_tests;
mod value;
mod vm;

pub use surface::{
    Bounds, CameraOverride, CameraSpec, Inputs, LightSpec, Paint, Param, Part, RangeBound, ShadowSpec, Surface, Tint,
    DEFAULT_BOUNDS,
};
pub use vm::compile_vm;

use crate::json::Number;
use crate::lang::ast::{AddOp, Expr, ExprKind, Program, Stmt, StmtKind};
use crate::lang::{self, Diagnostic, Span};
use crate::tape::{Tape, TapeParam};
use lower::{Def, Lowerer, Scope};
use std::collections::HashMap;
use value::Value;

/// Whether `text`, read from the file `name`, is a `.vm` tape (which,
/// unlike a `.imp` file, cannot declare a Lipschitz bound): by its name's
/// ending, or from stdin (`-`) by its first line of code.
pub fn is_vm(name: &str, text: &str) -> bool {
    name.ends_with(".vm") || (name == "-" && vm::looks_like_vm(text))
}

/// What a user can do about an unbounded automatic Lipschitz bound of the
/// file `name` with source `text`: pass one, or in a `.imp` file declare one.
pub fn bound_advice(name: &str, text: &str) -> &'static str {
    if is_vm(name, text) {
        "pass --lipschitz"
    } else {
        "add a `lipschitz` statement or pass --lipschitz"
    }
}

/// The largest |grad f| of `surface` that `imp check` finds by default
/// ([`Surface::sampled_gradients`] of [`crate::lipschitz::SAMPLES`] points),
/// or `found` (the bound search's own) if larger: no sound bound is below
/// it, which is what a bound by hand is checked against where the automatic
/// one is unbounded.
pub fn sampled_gradient_floor(surface: &Surface, found: f64) -> f64 {
    surface.sampled_gradients(crate::lipschitz::SAMPLES, found).max
}

/// Whether f is NaN at each of `samples` random points of `bounds` (a
/// file whose surface is undefined everywhere, such as `sqrt(-1 - x^2)`,
/// renders an empty image with no error: this lets a command say why).
pub fn undefined_everywhere(tape: &Tape, bounds: &Bounds, samples: usize) -> bool {
    let mut rng = crate::lipschitz::Rng::new(1);
    let points: Vec<[f64; 3]> = (0..samples.max(1)).map(|_| rng.point(bounds.lo, bounds.hi)).collect();
    let [xs, ys, zs] = [0, 1, 2].map(|a| points.iter().map(|p| p[a]).collect::<Vec<f64>>());
    let mut f = vec![0.0; points.len()];
    crate::eval::BatchEval::new(tape).eval(&xs, &ys, &zs, &mut f);
    f.iter().all(|v| v.is_nan())
}

/// The warning for a surface that [`undefined_everywhere`] found.
pub const UNDEFINED_WARNING: &str =
    "warning: f is undefined (NaN) at every sampled point of the bounds box: nothing can render \
     (the square root of a negative value, or 0 / 0?)";

/// Where a bound by hand must start when the automatic bound of `surface`
/// is unbounded: a note naming [`sampled_gradient_floor`].
pub fn bound_floor_note(surface: &Surface, found: f64) -> String {
    let sampled = rounded_up(sampled_gradient_floor(surface, found));
    format!("|grad f| reaches {sampled} at sampled points: a sound bound is at least that")
}

/// `v` to 4 decimals (from 1e6 on, 4 significant digits), rounded up: a
/// bound copied from the note is not below the sampled |grad f| it names
/// (which a render would warn of).
fn rounded_up(v: f64) -> String {
    let shown = |v: f64| match v < 1e6 {
        true => format!("{v:.4}"),
        false => format!("{v:.3e}"),
    };
    // The last digit shown, and v up to a whole number of it; one more
    // where the division or the text rounded below v.
    let unit = match v < 1e6 {
        true => 1e-4,
        false => 10f64.powf(v.log10().floor() - 3.0),
    };
    let up = (v / unit).ceil() * unit;
    match shown(up) {
        text if text.parse::<f64>().is_ok_and(|t| t >= v) => text,
        _ => shown(up + unit),
    }
}

/// The warning for a bound given by hand (`what`, e.g. `--lipschitz`)
/// that [`crate::lipschitz::below`] puts below a computed one (`against`:
/// the automatic bound, or the largest sampled |grad f|), as `imp render`
/// and `imp view` print it.
pub fn low_bound_warning(what: &str, given: f64, against: &str, computed: f64) -> String {
    format!(
        "warning: {what} {} is below {against} ({}): a bound below the true one may leave holes, or lose the surface",
        crate::json::Number(given),
        crate::json::Number(computed)
    )
}

/// Compiles a source text read from the file `name`: the `.vm` tape format
/// when [`is_vm`], else the `.imp` language.
pub fn compile_named(name: &str, text: &str) -> Result<Surface, Diagnostic> {
    compile_named_with(name, text, &Inputs::default())
}

/// [`compile_named`] with the time and `param` values of `inputs` (a `.vm`
/// tape has neither: it ignores them).
pub fn compile_named_with(name: &str, text: &str, inputs: &Inputs) -> Result<Surface, Diagnostic> {
    if is_vm(name, text) {
        compile_vm(text)
    } else {
        compile_source_with(text, inputs)
    }
}

/// Parses and compiles a `.imp` source text.
pub fn compile_source(source: &str) -> Result<Surface, Diagnostic> {
    compile_source_with(source, &Inputs::default())
}

/// [`compile_source`] with the time and `param` values of `inputs`.
pub fn compile_source_with(source: &str, inputs: &Inputs) -> Result<Surface, Diagnostic> {
    let program = lang::parse(source)?;
    compile_with(&program, inputs)
}

/// Compiles a parsed program (at time 0, every `param` at its default).
pub fn compile(program: &Program) -> Result<Surface, Diagnostic> {
    compile_with(program, &Inputs::default())
}

/// Compiles a parsed program with the time and `param` values of `inputs`.
/// Where it has ranged params it is compiled twice: the second time, for
/// the bound over their ranges ([`RangeBound`]).
pub fn compile_with(program: &Program, inputs: &Inputs) -> Result<Surface, Diagnostic> {
    let mut surface = compile_program(program, inputs, false)?;
    if surface.params.iter().any(|p| p.range.is_some()) {
        surface.range_bound = match compile_program(program, inputs, true) {
            Ok(ranged) => RangeBound::Tape(ranged.tape),
            Err(why) => RangeBound::Blocked(why),
        };
    }
    Ok(surface)
}

/// Compiles a parsed program; with `ranged_as_ops`, each param with a
/// range is an op that boxes read as its range ([`crate::tape::Op::Param`]),
/// else every param is a constant.
fn compile_program(program: &Program, inputs: &Inputs, ranged_as_ops: bool) -> Result<Surface, Diagnostic> {
    let seed = find_seed(program)?;
    let mut l = Lowerer::new(seed);
    l.time = inputs.time;
    for stmt in &program.stmts {
        if let StmtKind::Let { name, .. }
        | StmtKind::Fn { name, .. }
        | StmtKind::Blobs { name, .. }
        | StmtKind::Param { name, .. }
        | StmtKind::Part { name, .. } = &stmt.kind
        {
            l.declared.insert(&name.name);
        }
    }
    let mut parts: Vec<PartDraft> = Vec::new();
    let mut params = Vec::new();
    let mut settings = Settings::default();
    let mut surface: Option<(Value, Span)> = None;
    let no_params = HashMap::new();
    for (order, stmt) in program.stmts.iter().enumerate() {
        let scope = Scope {
            params: &no_params,
            named: &[],
            visible_before: order,
            in_fn: None,
        };
        match &stmt.kind {
            StmtKind::Let { name, value } => {
                let v = l.expr(value, &scope)?;
                l.define(name, Def::Value(v), order)?;
            }
            StmtKind::Fn { name, params, body } => {
                let mut seen: HashMap<&str, Span> = HashMap::new();
                for p in params {
                    if seen.insert(&p.name, p.span).is_some() {
                        return Err(Diagnostic::new(
                            p.span,
                            format!("parameter `{}` is given twice", p.name),
                        ));
                    }
                }
                l.check_fn_names(&name.name, params, body, order)?;
                l.define(name, Def::Fn { params, body }, order)?;
            }
            StmtKind::Blobs { name, kernel, blobs } => {
                let index = l.blob_set(kernel.as_ref(), blobs, &scope)?;
                l.define(name, Def::Blobs(index), order)?;
            }
            StmtKind::Param { name, default, range } => {
                let given = inputs
                    .params
                    .iter()
                    .rev()
                    .find(|(n, _)| *n == name.name)
                    .map(|&(_, v)| v);
                let p = param(&mut l, stmt.span, name, default, range.as_ref(), given, &scope)?;
                let node = match p.range {
                    Some((low, high)) if ranged_as_ops => {
                        let ranged = TapeParam {
                            value: p.value,
                            low,
                            high,
                        };
                        l.graph
                            .param(ranged, name.span)
                            .ok_or_else(|| Diagnostic::new(stmt.span, "too many ranged params (at most 65 535)"))?
                    }
                    _ => l.graph.constant_node(p.value, name.span),
                };
                l.define(name, Def::Value(Value::Scalar(node)), order)?;
                params.push(p);
            }
            StmtKind::Part {
                name,
                value,
                front,
                back,
                specular,
            } => {
                let node = l.expr(value, &scope)?.scalar(value.span, "a part")?;
                l.define(name, Def::Value(Value::Scalar(node)), order)?;
                let front = front.as_ref().map(|e| Shade::of(&mut l, e, &scope)).transpose()?;
                let back = back.as_ref().map(|e| Shade::of(&mut l, e, &scope)).transpose()?;
                let specular = specular
                    .as_ref()
                    .map(|e| unit_interval(&mut l, e, &scope, "the part's highlight"))
                    .transpose()?;
                parts.push(PartDraft {
                    name: name.name.clone(),
                    node,
                    span: value.span,
                    color: front.map(|f| (f, back)),
                    specular,
                });
            }
            StmtKind::Surface(e) => {
                if surface.is_some() {
                    return Err(Diagnostic::new(
                        stmt.span,
                        "a second `surface` statement (a file has exactly one)",
                    ));
                }
                let v = l.expr(e, &scope)?;
                let n = v.scalar(e.span, "the surface")?;
                surface = Some((Value::Scalar(n), e.span));
            }
            _ => settings.apply(&mut l, stmt, &scope)?,
        }
    }
    let out = match (surface, parts.split_first()) {
        (Some((Value::Scalar(out), _)), _) => out,
        (None, Some((first, rest))) => rest.iter().fold(first.node, |union, p| {
            l.graph.binary(crate::tape::BinaryOp::Min, union, p.node, p.span)
        }),
        _ => {
            let end = program.stmts.last().map_or(0, |s| s.span.end);
            return Err(Diagnostic::new(
                Span::new(end, end),
                "missing `surface` statement (a file has exactly one, or `part`s whose union is the surface)",
            ));
        }
    };
    let color = settings.color.map(|c| paint(c, &l.graph)).transpose()?;
    let parts = parts
        .into_iter()
        .map(|p| p.finish(&l.graph))
        .collect::<Result<Vec<Part>, Diagnostic>>()?;
    let tape = schedule::schedule(l.graph, out)?;
    let bounds = settings.bounds.unwrap_or(Bounds {
        lo: DEFAULT_BOUNDS.0,
        hi: DEFAULT_BOUNDS.1,
    });
    Ok(Surface {
        tape,
        bounds,
        lipschitz: settings.lipschitz.map(|(v, _)| v),
        lipschitz_span: settings.lipschitz.map(|(_, s)| s),
        camera: settings.camera,
        lights: settings.lights,
        color,
        background: settings.background,
        parts,
        shadows: settings.shadows,
        occlusion: settings.occlusion,
        seed,
        params,
        uses_time: l.uses_time,
        range_bound: RangeBound::NoRange,
    })
}

/// What a `param`'s range is called in its errors.
const RANGE: &str = "a parameter's range";

/// The `param` statement `name = default [in [low, high]]` (the whole
/// statement at `span`) with the value `given` from outside, if any: the
/// value it compiles to. The default and the given value must be finite
/// and, with a range, in it.
fn param(
    l: &mut Lowerer,
    span: Span,
    name: &lang::ast::Ident,
    default: &Expr,
    range: Option<&(Expr, Expr)>,
    given: Option<f64>,
    scope: &Scope,
) -> Result<Param, Diagnostic> {
    let mut number = |e: &Expr, what: &str| -> Result<f64, Diagnostic> {
        // A range that moved with the time would give every frame its own
        // "one bound over the range".
        let timed_before = std::mem::replace(&mut l.uses_time, false);
        let v = l.expr(e, scope)?.constant_scalar(&l.graph, e.span, what)?;
        let timed_here = l.uses_time;
        l.uses_time |= timed_before;
        if timed_here && what == RANGE {
            return Err(Diagnostic::new(
                e.span,
                "a parameter's range cannot depend on the time `t`: give numbers",
            ));
        }
        match v.is_finite() {
            true => Ok(v),
            false => Err(Diagnostic::new(
                e.span,
                format!("{what} must be finite, found {}", Number(v)),
            )),
        }
    };
    let value = number(default, "a parameter's default")?;
    let range = match range {
        Some((lo, hi)) => {
            let r = (number(lo, RANGE)?, number(hi, RANGE)?);
            if r.0 > r.1 {
                return Err(Diagnostic::new(
                    Span::new(lo.span.start, hi.span.end),
                    format!(
                        "the range's low end {} is above its high end {}",
                        Number(r.0),
                        Number(r.1)
                    ),
                ));
            }
            if !(r.0..=r.1).contains(&value) {
                return Err(Diagnostic::new(
                    default.span,
                    format!(
                        "the default {} of `{}` lies outside its range [{}, {}]",
                        Number(value),
                        name.name,
                        Number(r.0),
                        Number(r.1)
                    ),
                ));
            }
            Some(r)
        }
        None => None,
    };
    if let Some(g) = given {
        let outside = range.filter(|r| !(r.0..=r.1).contains(&g));
        if !g.is_finite() || outside.is_some() {
            let why = match outside {
                Some(r) => format!(
                    "outside the range [{}, {}] of `{}`",
                    Number(r.0),
                    Number(r.1),
                    name.name
                ),
                None => "not a finite number".to_string(),
            };
            return Err(Diagnostic::new(
                span,
                format!("--param {}={} is {why}", name.name, Number(g)),
            ));
        }
    }
    Ok(Param {
        name: name.name.clone(),
        value: given.unwrap_or(value),
        default: value,
        range,
    })
}

/// The `seed` statement is read first: noise anywhere in the file uses it.
fn find_seed(program: &Program) -> Result<u64, Diagnostic> {
    let mut seed = None;
    for stmt in &program.stmts {
        if let StmtKind::Seed(e) = &stmt.kind {
            if seed.is_some() {
                return Err(Diagnostic::new(stmt.span, "a second `seed` statement"));
            }
            let l = Lowerer::new(0);
            let mut l = l;
            let no_params = HashMap::new();
            let scope = Scope {
                params: &no_params,
                named: &[],
                visible_before: 0,
                in_fn: None,
            };
            let v = l.expr(e, &scope)?;
            let s = v.constant_scalar(&l.graph, e.span, "the seed")?;
            if !(s >= 0.0 && s.fract() == 0.0 && s < 9.007_199_254_740_992e15) {
                let what = match s >= 9.007_199_254_740_992e15 {
                    true => "the seed must be below 2^53 (9007199254740992)",
                    false => "the seed must be a non-negative integer",
                };
                return Err(Diagnostic::new(e.span, format!("{what}, found {}", Number(s))));
            }
            seed = Some(s as u64);
        }
    }
    Ok(seed.unwrap_or(0))
}

/// A `part` while the file compiles: its field and colours as nodes of
/// the graph until the graph is final.
struct PartDraft {
    name: String,
    node: graph::NodeId,
    span: Span,
    color: Option<(Shade, Option<Shade>)>,
    specular: Option<f64>,
}

impl PartDraft {
    /// The part once the graph is final.
    fn finish(self, graph: &graph::Graph) -> Result<Part, Diagnostic> {
        Ok(Part {
            name: self.name,
            tape: schedule::schedule(graph.clone(), self.node)?,
            color: self.color.map(|c| paint(c, graph)).transpose()?,
            specular: self.specular,
        })
    }
}

/// The colours of a front and a back once the graph is final.
fn paint((front, back): (Shade, Option<Shade>), graph: &graph::Graph) -> Result<Paint, Diagnostic> {
    Ok(Paint {
        front: front.tint(graph)?,
        back: back.map(|b| b.tint(graph)).transpose()?,
    })
}

/// The constant `e` (`what`), which must lie in [0, 1].
fn unit_interval(l: &mut Lowerer, e: &Expr, scope: &Scope, what: &str) -> Result<f64, Diagnostic> {
    let x = l.expr(e, scope)?.constant_scalar(&l.graph, e.span, what)?;
    if (0.0..=1.0).contains(&x) {
        return Ok(x);
    }
    Err(Diagnostic::new(
        e.span,
        format!("{what} must be between 0 and 1, found {}", Number(x)),
    ))
}

/// Scene settings collected from their statements.
#[derive(Default)]
struct Settings {
    bounds: Option<Bounds>,
    lipschitz: Option<(f64, Span)>,
    camera: Option<CameraSpec>,
    lights: Vec<LightSpec>,
    /// The front's colour and the back's, as nodes of the graph until the
    /// graph is final.
    color: Option<(Shade, Option<Shade>)>,
    background: Option<[f64; 3]>,
    shadows: Option<ShadowSpec>,
    occlusion: Option<Option<f64>>,
    seen: HashMap<&'static str, Span>,
}

/// A side's colour while the file compiles: a constant, or the nodes of a
/// vec3 expression of `p`.
#[derive(Clone, Copy)]
enum Shade {
    Constant([f64; 3]),
    Nodes([graph::NodeId; 3]),
}

impl Shade {
    /// The colour of `e`: a finite constant, or its nodes.
    fn of(l: &mut Lowerer, e: &lang::ast::Expr, scope: &Scope) -> Result<Shade, Diagnostic> {
        let nodes = l.expr(e, scope)?.vector(e.span, "the colour")?;
        let constant: Option<Vec<f64>> = nodes.iter().map(|&n| l.graph.constant(n)).collect();
        match constant {
            Some(c) if c.iter().all(|x| x.is_finite()) => Ok(Shade::Constant([c[0], c[1], c[2]])),
            Some(_) => Err(Diagnostic::new(e.span, "the colour must be finite")),
            None => Ok(Shade::Nodes(nodes)),
        }
    }

    /// The side's colour once the graph is final: its three channels
    /// scheduled as tapes of their own.
    fn tint(self, graph: &graph::Graph) -> Result<Tint, Diagnostic> {
        match self {
            Shade::Constant(c) => Ok(Tint::Constant(c)),
            Shade::Nodes(nodes) => {
                let mut tapes = Vec::with_capacity(3);
                for n in nodes {
                    tapes.push(schedule::schedule(graph.clone(), n)?);
                }
                let [r, g, b]: [Tape; 3] = tapes.try_into().expect("three channels");
                Ok(Tint::Field(std::sync::Arc::new([r, g, b])))
            }
        }
    }
}

impl Settings {
    fn once(&mut self, what: &'static str, span: Span) -> Result<(), Diagnostic> {
        if self.seen.insert(what, span).is_some() {
            return Err(Diagnostic::new(span, format!("a second `{what}` statement")));
        }
        Ok(())
    }

    fn apply(&mut self, l: &mut Lowerer, stmt: &Stmt, scope: &Scope) -> Result<(), Diagnostic> {
        let vector = |l: &mut Lowerer, e: &lang::ast::Expr, what: &str| -> Result<[f64; 3], Diagnostic> {
            let v = l.expr(e, scope)?;
            let c = v.constant_vector(&l.graph, e.span, what)?;
            if c.iter().any(|x| !x.is_finite()) {
                return Err(Diagnostic::new(e.span, format!("{what} must be finite")));
            }
            Ok(c)
        };
        match &stmt.kind {
            StmtKind::Bounds { lo, hi } => {
                self.once("bounds", stmt.span)?;
                let a = vector(l, lo, "the lower corner")?;
                let b = vector(l, hi, "the upper corner")?;
                self.bounds = Some(Bounds::new(a, b).map_err(|e| Diagnostic::new(stmt.span, e))?);
            }
            StmtKind::Lipschitz(e) => {
                self.once("lipschitz", stmt.span)?;
                let v = l.expr(e, scope)?;
                let k = v.constant_scalar(&l.graph, e.span, "the Lipschitz bound")?;
                if !(k > 0.0 && k.is_finite()) {
                    return Err(Diagnostic::new(
                        e.span,
                        format!("the Lipschitz bound must be finite and positive, found {}", Number(k)),
                    ));
                }
                self.lipschitz = Some((k, e.span));
            }
            StmtKind::Camera {
                eye,
                target,
                fov,
                up,
                ortho,
            } => {
                self.once("camera", stmt.span)?;
                let Some(eye) = eye else {
                    return Err(Diagnostic::new(stmt.span, "a camera needs an `eye` position"));
                };
                let eye = vector(l, eye, "the camera eye")?;
                let target = target.as_ref().map(|t| vector(l, t, "the camera target")).transpose()?;
                if target == Some(eye) {
                    return Err(Diagnostic::new(
                        stmt.span,
                        "the camera's eye and target are the same point: it would look nowhere",
                    ));
                }
                if let (Some(f), Some(_)) = (fov, ortho) {
                    return Err(Diagnostic::new(
                        f.span,
                        "an orthographic camera (`ortho`) has no field of view: give one or the other",
                    ));
                }
                let fov = match fov {
                    None => None,
                    Some(f) => {
                        let v = l.expr(f, scope)?;
                        let d = v.constant_scalar(&l.graph, f.span, "the field of view")?;
                        if !(d > 0.0 && d < 180.0) {
                            return Err(Diagnostic::new(
                                f.span,
                                format!(
                                    "the field of view must be between 0 and 180 degrees, found {}",
                                    Number(d)
                                ),
                            ));
                        }
                        Some(d)
                    }
                };
                let up = match up {
                    None => None,
                    Some(u) => {
                        let v = vector(l, u, "the camera's up direction")?;
                        if v == [0.0; 3] {
                            return Err(Diagnostic::new(
                                u.span,
                                "the camera's up direction is zero: it points nowhere",
                            ));
                        }
                        Some(v)
                    }
                };
                let ortho = match ortho {
                    None => None,
                    Some(h) => {
                        let v = l.expr(h, scope)?;
                        let h_value = v.constant_scalar(&l.graph, h.span, "the orthographic half height")?;
                        if !(h_value > 0.0 && h_value.is_finite()) {
                            return Err(Diagnostic::new(
                                h.span,
                                format!(
                                    "the orthographic half height must be finite and positive, found {}",
                                    Number(h_value)
                                ),
                            ));
                        }
                        Some(h_value)
                    }
                };
                self.camera = Some(CameraSpec {
                    eye,
                    target,
                    fov,
                    up,
                    ortho,
                });
            }
            StmtKind::Light { position, intensity } => {
                let position = match vector(l, position, "the light position") {
                    Ok(p) => p,
                    Err(e) if intensity.is_none() => return Err(negative_intensity(l, position, scope).unwrap_or(e)),
                    Err(e) => return Err(e),
                };
                let intensity = match intensity {
                    None => 1.0,
                    Some(e) => {
                        let v = l.expr(e, scope)?;
                        let k = v.constant_scalar(&l.graph, e.span, "the light intensity")?;
                        if !(k >= 0.0 && k.is_finite()) {
                            return Err(Diagnostic::new(
                                e.span,
                                format!("the light intensity must be non-negative, found {}", Number(k)),
                            ));
                        }
                        k
                    }
                };
                self.lights.push(LightSpec { position, intensity });
            }
            StmtKind::Color { front, back } => {
                self.once("color", stmt.span)?;
                let front = Shade::of(l, front, scope)?;
                let back = back.as_ref().map(|b| Shade::of(l, b, scope)).transpose()?;
                self.color = Some((front, back));
            }
            StmtKind::Background(e) => {
                self.once("background", stmt.span)?;
                self.background = Some(vector(l, e, "the background colour")?);
            }
            StmtKind::Shadows { soft, spread } => {
                self.once("shadows", stmt.span)?;
                let spread = spread
                    .as_ref()
                    .map(|e| positive_below(l, e, scope, "the lights' spread", 45.0))
                    .transpose()?;
                self.shadows = Some(if *soft {
                    ShadowSpec::Soft(spread)
                } else {
                    ShadowSpec::Hard
                });
            }
            StmtKind::Occlusion(reach) => {
                self.once("occlusion", stmt.span)?;
                let reach = reach
                    .as_ref()
                    .map(|e| positive_below(l, e, scope, "the occlusion's reach", f64::INFINITY))
                    .transpose()?;
                self.occlusion = Some(reach);
            }
            StmtKind::Seed(_) => {}
            StmtKind::Let { .. }
            | StmtKind::Fn { .. }
            | StmtKind::Blobs { .. }
            | StmtKind::Surface(_)
            | StmtKind::Part { .. }
            | StmtKind::Param { .. } => {
                unreachable!("handled by compile")
            }
        }
        Ok(())
    }
}

/// The constant `e` (`what`), which must be above 0 and below `limit`.
fn positive_below(l: &mut Lowerer, e: &Expr, scope: &Scope, what: &str, limit: f64) -> Result<f64, Diagnostic> {
    let v = l.expr(e, scope)?;
    let x = v.constant_scalar(&l.graph, e.span, what)?;
    if x > 0.0 && x < limit {
        return Ok(x);
    }
    let range = match limit.is_finite() {
        true => format!("between 0 and {}", Number(limit)),
        false => "finite and positive".to_string(),
    };
    Err(Diagnostic::new(
        e.span,
        format!("{what} must be {range}, found {}", Number(x)),
    ))
}

/// The error of `light [0, 5, 0] -1;`, whose position fails to lower: the
/// intensity is written right after the position, so a `-` there subtracts
/// it from the position, and the error would be a vector minus a scalar.
/// Where the position is just that, the error says what is meant instead:
/// an intensity, which cannot be negative anyway.
fn negative_intensity(l: &mut Lowerer, position: &Expr, scope: &Scope) -> Option<Diagnostic> {
    let ExprKind::Sum(first, rest) = &position.kind else {
        return None;
    };
    let Some(((AddOp::Sub, term), init)) = rest.split_last() else {
        return None;
    };
    let head = Expr {
        kind: ExprKind::Sum(first.clone(), init.to_vec()),
        span: position.span,
    };
    let vector_minus_scalar =
        matches!(l.expr(&head, scope), Ok(Value::Vector(_))) && matches!(l.expr(term, scope), Ok(Value::Scalar(_)));
    vector_minus_scalar.then(|| {
        Diagnostic::new(
            term.span,
            "the light intensity must be non-negative (a `-` after the light's position subtracts from the position)",
        )
    })
}
