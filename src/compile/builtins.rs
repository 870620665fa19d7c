//! The built-in functions of LANGUAGE.md, lowered to graph nodes.
//!
//! Every built-in lowers to tape ops that carry their own sound Lipschitz
//! rules (see [`crate::lipschitz`]): norms become `hypot`, blends with a
//! constant width become one `smin`/`smax` op, kernels become one-blob sets,
//! and noise octaves become `noise` ops on scaled inputs.
//!
//! `abs`, `min`, `max`, `clamp`, `mix`, the steps and `repeat` also apply
//! componentwise to vectors and 2-vectors (as in GLSL), with scalars
//! broadcast.
//!
//! [`TABLE`] lists each built-in once, with the arguments it takes and its
//! lowering: name lookup, arity checks and "did you mean" all read it, so a
//! new built-in is one line there and its lowering.

use super::graph::{Graph, NodeId};
use super::value::Value;
use crate::blobs::{Blob, BlobSet, Kernel, BLOB_LIMIT};
use crate::json::Number;
use crate::lang::ast::Ident;
use crate::lang::{Diagnostic, Span};
use crate::tape::{BinaryOp, BlendOp, UnaryOp};
use Params::{AtLeast, Exactly, Optional};

/// Most noise octaves accepted.
pub const MAX_OCTAVES: f64 = 24.0;

/// The optional parameters of the octave sums, with their defaults.
const OCTAVE_PARAMS: &[(&str, f64)] = &[("octaves", 5.0), ("lacunarity", 2.0), ("gain", 0.5)];

/// The arguments a built-in takes.
#[derive(Clone, Copy, Debug)]
pub enum Params {
    /// Exactly these, by name.
    Exactly(&'static [&'static str]),
    /// These, then any first few of the optional ones (name and default).
    Optional(&'static [&'static str], &'static [(&'static str, f64)]),
    /// This many or more.
    AtLeast(usize),
}

/// Arguments already lowered, each with its span.
type Args<'v> = &'v [(Value, Span)];

/// Lowers a call whose number of arguments its [`Params`] accept.
type Lower = fn(&mut Graph, Args, Span) -> Result<Value, Diagnostic>;

/// A built-in function.
pub struct Builtin {
    /// Its name.
    pub name: &'static str,
    /// The arguments it takes.
    pub params: Params,
    lower: Lower,
}

/// Every built-in function, each name once.
#[rustfmt::skip]
pub const TABLE: &[Builtin] = &[
    Builtin::new("abs",        Exactly(&["a"]),                 abs),
    Builtin::new("sqrt",       Exactly(&["a"]),                 |g, a, s| unary(g, UnaryOp::Sqrt, a, s)),
    Builtin::new("exp",        Exactly(&["a"]),                 |g, a, s| unary(g, UnaryOp::Exp, a, s)),
    Builtin::new("sin",        Exactly(&["a"]),                 |g, a, s| unary(g, UnaryOp::Sin, a, s)),
    Builtin::new("cos",        Exactly(&["a"]),                 |g, a, s| unary(g, UnaryOp::Cos, a, s)),
    Builtin::new("min",        AtLeast(2),                      |g, a, s| fold(g, BinaryOp::Min, a, s)),
    Builtin::new("max",        AtLeast(2),                      |g, a, s| fold(g, BinaryOp::Max, a, s)),
    Builtin::new("clamp",      Exactly(&["a", "lo", "hi"]),     clamp),
    Builtin::new("mix",        Exactly(&["a", "b", "t"]),       mix),
    Builtin::new("hypot",      Exactly(&["a", "b"]),            hypot),
    Builtin::new("smin",       Exactly(&["a", "b", "k"]),       |g, a, s| smooth(g, BlendOp::SMin, a, s)),
    Builtin::new("smax",       Exactly(&["a", "b", "k"]),       |g, a, s| smooth(g, BlendOp::SMax, a, s)),
    Builtin::new("length",     Exactly(&["v"]),                 length_of),
    Builtin::new("dot",        Exactly(&["a", "b"]),            dot_of),
    Builtin::new("cross",      Exactly(&["a", "b"]),            cross),
    Builtin::new("rotate_x",   Exactly(&["v", "degrees"]),      |g, a, s| rotate_by(g, 0, a, s)),
    Builtin::new("rotate_y",   Exactly(&["v", "degrees"]),      |g, a, s| rotate_by(g, 1, a, s)),
    Builtin::new("rotate_z",   Exactly(&["v", "degrees"]),      |g, a, s| rotate_by(g, 2, a, s)),
    Builtin::new("tan",        Exactly(&["a"]),                 |g, a, s| unary(g, UnaryOp::Tan, a, s)),
    Builtin::new("asin",       Exactly(&["a"]),                 |g, a, s| unary(g, UnaryOp::Asin, a, s)),
    Builtin::new("acos",       Exactly(&["a"]),                 |g, a, s| unary(g, UnaryOp::Acos, a, s)),
    Builtin::new("atan",       Exactly(&["a"]),                 |g, a, s| unary(g, UnaryOp::Atan, a, s)),
    Builtin::new("atan2",      Exactly(&["y", "x"]),            atan2),
    Builtin::new("log",        Exactly(&["a"]),                 |g, a, s| unary(g, UnaryOp::Ln, a, s)),
    Builtin::new("pow",        Exactly(&["a", "b"]),            pow),
    Builtin::new("floor",      Exactly(&["a"]),                 |g, a, s| each(g, UnaryOp::Floor, a, s)),
    Builtin::new("ceil",       Exactly(&["a"]),                 |g, a, s| each(g, UnaryOp::Ceil, a, s)),
    Builtin::new("round",      Exactly(&["a"]),                 |g, a, s| each(g, UnaryOp::Round, a, s)),
    Builtin::new("fract",      Exactly(&["a"]),                 fract),
    Builtin::new("mod",        Exactly(&["a", "b"]),            modulo),
    Builtin::new("sign",       Exactly(&["a"]),                 sign),
    Builtin::new("step",       Exactly(&["edge", "a"]),         step),
    Builtin::new("smoothstep", Exactly(&["e0", "e1", "a"]),     smoothstep),
    Builtin::new("normalize",  Exactly(&["v"]),                 normalize),
    Builtin::new("rotate",     Exactly(&["v", "axis", "degrees"]), rotate_about),
    Builtin::new("repeat",     Optional(&["v", "period"], &[("count", f64::INFINITY)]), repeat),
    Builtin::new("polar",      Exactly(&["v", "n"]),            polar),
    Builtin::new("mirror",     Exactly(&["v", "n"]),            mirror),
    Builtin::new("twist",      Exactly(&["v", "k"]),            twist),
    Builtin::new("bend",       Exactly(&["v", "k"]),            bend),
    Builtin::new("sphere",     Exactly(&["v", "r"]),            sphere),
    Builtin::new("box",        Exactly(&["v", "half_extents"]), box_of),
    Builtin::new("torus",      Exactly(&["v", "R", "r"]),       torus),
    Builtin::new("cylinder",   Exactly(&["v", "r", "h"]),       cylinder),
    Builtin::new("capsule",    Exactly(&["v", "a", "b", "r"]),  capsule),
    Builtin::new("plane",      Exactly(&["v", "n", "d"]),       plane),
    Builtin::new("round_box",  Exactly(&["v", "half_extents", "r"]), round_box),
    Builtin::new("circle",     Exactly(&["q", "r"]),            circle),
    Builtin::new("rect",       Exactly(&["q", "half_extents"]), rect),
    Builtin::new("polygon",    AtLeast(4),                      polygon),
    Builtin::new("extrude",    Exactly(&["d", "z", "h"]),       extrude),
    Builtin::new("revolve",    Exactly(&["v", "offset"]),       revolve),
    Builtin::new("cone",       Exactly(&["v", "r1", "r2", "h"]), cone),
    Builtin::new("ellipsoid",  Exactly(&["v", "radii"]),        ellipsoid),
    Builtin::new("hex_prism",  Exactly(&["v", "r", "h"]),       hex_prism),
    Builtin::new("link",       Exactly(&["v", "le", "R", "r"]), link),
    Builtin::new("onion",      Exactly(&["d", "t"]),            |g, a, s| shell(g, true, a, s)),
    Builtin::new("rounded",    Exactly(&["d", "r"]),            |g, a, s| shell(g, false, a, s)),
    Builtin::new("wyvill",     Exactly(&["v", "R"]),            |g, a, s| kernel(g, Kernel::Wyvill, a, s)),
    Builtin::new("blinn",      Exactly(&["v", "R"]),            |g, a, s| kernel(g, Kernel::Blinn, a, s)),
    Builtin::new("metaball",   Exactly(&["v", "R"]),            |g, a, s| kernel(g, Kernel::Metaball, a, s)),
    Builtin::new("noise",      Exactly(&["v"]),                 noise),
    Builtin::new("fbm",        Optional(&["v"], OCTAVE_PARAMS), |g, a, s| octaves(g, Octaves::Fbm, a, s)),
    Builtin::new("turbulence", Optional(&["v"], OCTAVE_PARAMS), |g, a, s| octaves(g, Octaves::Turbulence, a, s)),
    Builtin::new("ridged",     Optional(&["v"], OCTAVE_PARAMS), |g, a, s| octaves(g, Octaves::Ridged, a, s)),
];

/// The built-in function called `name`.
pub fn find(name: &str) -> Option<&'static Builtin> {
    TABLE.iter().find(|b| b.name == name)
}

impl Builtin {
    const fn new(name: &'static str, params: Params, lower: Lower) -> Builtin {
        Builtin { name, params, lower }
    }

    /// Lowers a call with already lowered arguments, after checking their
    /// number.
    pub fn call(&self, g: &mut Graph, args: Args, span: Span) -> Result<Value, Diagnostic> {
        self.params.check(self.name, args.len(), span)?;
        (self.lower)(g, args, span)
    }
}

impl Params {
    /// Whether a call may pass `n` arguments.
    pub fn accepts(self, n: usize) -> bool {
        match self {
            Exactly(names) => n == names.len(),
            Optional(required, optional) => (required.len()..=required.len() + optional.len()).contains(&n),
            AtLeast(least) => n >= least,
        }
    }

    /// The error of a call of `name` with `found` arguments, if they are
    /// not what the built-in takes.
    fn check(self, name: &str, found: usize, span: Span) -> Result<(), Diagnostic> {
        if self.accepts(found) {
            return Ok(());
        }
        let takes = match self {
            Exactly(names) => listed(names),
            Optional(required, optional) => {
                let names: Vec<String> = required
                    .iter()
                    .map(|n| n.to_string())
                    .chain(optional.iter().map(|(n, d)| format!("{n} = {}", Number(*d))))
                    .collect();
                format!("{} to {} ({})", required.len(), names.len(), names.join(", "))
            }
            AtLeast(least) => format!("{least} or more"),
        };
        Err(arity_error(name, &takes, found, span))
    }
}

/// Checks the number of arguments of a call of `name` against its
/// parameter names (a user function's, a blob set's).
pub fn expect_arity(name: &Ident, args: &[(Value, Span)], params: &[&str], span: Span) -> Result<(), Diagnostic> {
    if args.len() == params.len() {
        return Ok(());
    }
    Err(arity_error(&name.name, &listed(params), args.len(), span))
}

/// "2 (a, b)"
fn listed(params: &[&str]) -> String {
    format!("{} ({})", params.len(), params.join(", "))
}

fn arity_error(name: &str, takes: &str, found: usize, span: Span) -> Diagnostic {
    Diagnostic::new(
        span,
        format!("wrong number of arguments: `{name}` takes {takes}, found {found}"),
    )
}

/// `|a|`, componentwise.
fn abs(g: &mut Graph, args: Args, span: Span) -> Result<Value, Diagnostic> {
    map(g, span, &[args[0].0], |g, c| g.unary(UnaryOp::Abs, c[0], span))
}

/// `op(a)` of one scalar.
fn unary(g: &mut Graph, op: UnaryOp, args: Args, span: Span) -> Result<Value, Diagnostic> {
    let a = args[0].0.scalar(args[0].1, "the argument")?;
    Ok(Value::Scalar(g.unary(op, a, span)))
}

/// `op(a)`, componentwise.
fn each(g: &mut Graph, op: UnaryOp, args: Args, span: Span) -> Result<Value, Diagnostic> {
    map(g, span, &[args[0].0], |g, c| g.unary(op, c[0], span))
}

/// `atan2(y, x)`: the angle of the point `(x, y)`, in radians.
fn atan2(g: &mut Graph, args: Args, span: Span) -> Result<Value, Diagnostic> {
    let y = args[0].0.scalar(args[0].1, "the first argument")?;
    let x = args[1].0.scalar(args[1].1, "the second argument")?;
    Ok(Value::Scalar(g.binary(BinaryOp::Atan2, y, x, span)))
}

/// `pow(a, b) = exp(b ln a)`: defined for `a > 0` (at `a = 0`, its limit).
fn pow(g: &mut Graph, args: Args, span: Span) -> Result<Value, Diagnostic> {
    let a = args[0].0.scalar(args[0].1, "the base")?;
    let b = args[1].0.scalar(args[1].1, "the exponent")?;
    let ln = g.unary(UnaryOp::Ln, a, span);
    let e = g.binary(BinaryOp::Mul, b, ln, span);
    Ok(Value::Scalar(g.unary(UnaryOp::Exp, e, span)))
}

/// `fract(a) = a - floor(a)`, componentwise.
fn fract(g: &mut Graph, args: Args, span: Span) -> Result<Value, Diagnostic> {
    map(g, span, &[args[0].0], |g, c| {
        let f = g.unary(UnaryOp::Floor, c[0], span);
        g.binary(BinaryOp::Sub, c[0], f, span)
    })
}

/// `mod(a, b) = a - b floor(a / b)` (the sign of `b`), componentwise.
fn modulo(g: &mut Graph, args: Args, span: Span) -> Result<Value, Diagnostic> {
    map(g, span, &[args[0].0, args[1].0], |g, c| {
        let q = g.binary(BinaryOp::Div, c[0], c[1], span);
        let f = g.unary(UnaryOp::Floor, q, span);
        let m = g.binary(BinaryOp::Mul, c[1], f, span);
        g.binary(BinaryOp::Sub, c[0], m, span)
    })
}

/// `sign(a)`: -1, 0 or 1, componentwise.
fn sign(g: &mut Graph, args: Args, span: Span) -> Result<Value, Diagnostic> {
    map(g, span, &[args[0].0], |g, c| {
        let zero = g.constant_node(0.0, span);
        g.binary(BinaryOp::Compare, c[0], zero, span)
    })
}

/// `step(edge, a)`: 0 where `a < edge`, else 1, componentwise; as
/// `1 - max(sign(edge - a), 0)`, by comparison (no rounding of `edge - a`).
fn step(g: &mut Graph, args: Args, span: Span) -> Result<Value, Diagnostic> {
    map(g, span, &[args[0].0, args[1].0], |g, c| {
        let below = g.binary(BinaryOp::Compare, c[0], c[1], span);
        let zero = g.constant_node(0.0, span);
        let m = g.binary(BinaryOp::Max, below, zero, span);
        let one = g.constant_node(1.0, span);
        g.binary(BinaryOp::Sub, one, m, span)
    })
}

/// GLSL's `smoothstep(e0, e1, a)`: `t^2 (3 - 2t)` with
/// `t = clamp((a - e0) / (e1 - e0), 0, 1)`, componentwise.
fn smoothstep(g: &mut Graph, args: Args, span: Span) -> Result<Value, Diagnostic> {
    map(g, span, &[args[0].0, args[1].0, args[2].0], |g, c| {
        let num = g.binary(BinaryOp::Sub, c[2], c[0], span);
        let den = g.binary(BinaryOp::Sub, c[1], c[0], span);
        let q = g.binary(BinaryOp::Div, num, den, span);
        let (zero, one) = (g.constant_node(0.0, span), g.constant_node(1.0, span));
        let lo = g.binary(BinaryOp::Max, q, zero, span);
        let t = g.binary(BinaryOp::Min, lo, one, span);
        let t2 = g.unary(UnaryOp::Square, t, span);
        let two_t = g.binary(BinaryOp::Add, t, t, span);
        let three = g.constant_node(3.0, span);
        let rest = g.binary(BinaryOp::Sub, three, two_t, span);
        g.binary(BinaryOp::Mul, t2, rest, span)
    })
}

/// `v / |v|`.
fn normalize(g: &mut Graph, args: Args, span: Span) -> Result<Value, Diagnostic> {
    let v = args[0].0.vector(args[0].1, "the argument of normalize")?;
    Ok(Value::Vector(unit(g, v, span)))
}

fn unit(g: &mut Graph, v: [NodeId; 3], span: Span) -> [NodeId; 3] {
    let len = length(g, v, span);
    v.map(|c| g.binary(BinaryOp::Div, c, len, span))
}

/// `rotate(v, axis, degrees)`: right-handed about the direction `axis`
/// (Rodrigues' formula, `v cos t + (k x v) sin t + k (k . v)(1 - cos t)`).
fn rotate_about(g: &mut Graph, args: Args, span: Span) -> Result<Value, Diagnostic> {
    let v = args[0].0.vector(args[0].1, "the vector to rotate")?;
    let axis = args[1].0.vector(args[1].1, "the axis")?;
    let t = args[2].0.scalar(args[2].1, "the angle")?;
    let k = unit(g, axis, span);
    let rad = g.constant_node(std::f64::consts::PI / 180.0, span);
    let a = g.binary(BinaryOp::Mul, t, rad, span);
    let (c, s) = (g.unary(UnaryOp::Cos, a, span), g.unary(UnaryOp::Sin, a, span));
    let one = g.constant_node(1.0, span);
    let c1 = g.binary(BinaryOp::Sub, one, c, span);
    let kv = dot(g, k, v, span);
    let kvc = g.binary(BinaryOp::Mul, kv, c1, span);
    let kxv = cross3(g, k, v, span);
    Ok(Value::Vector([0, 1, 2].map(|i| {
        let vc = g.binary(BinaryOp::Mul, v[i], c, span);
        let ks = g.binary(BinaryOp::Mul, kxv[i], s, span);
        let kk = g.binary(BinaryOp::Mul, k[i], kvc, span);
        let sum = g.binary(BinaryOp::Add, vc, ks, span);
        g.binary(BinaryOp::Add, sum, kk, span)
    })))
}

/// Most copies a limited `repeat` takes along one axis.
pub const MAX_COPIES: f64 = 65535.0;
/// Most copies `polar` takes (the tape op holds the number in a byte).
pub const MAX_POLAR: f64 = 255.0;

/// The constants of a call's argument `i`, one per component, or an error
/// naming `what`.
fn constants(g: &Graph, args: Args, i: usize, what: &str) -> Result<Vec<f64>, Diagnostic> {
    let (v, span) = args[i];
    v.components()
        .iter()
        .map(|&n| {
            g.constant(n)
                .ok_or_else(|| Diagnostic::new(span, format!("{what} must be a constant (it depends on x, y or z)")))
        })
        .collect()
}

/// [`constants`] of a scalar (broadcast) or a vector.
fn constants3(g: &Graph, args: Args, i: usize, what: &str) -> Result<[f64; 3], Diagnostic> {
    let (v, span) = args[i];
    match v {
        Value::Scalar(_) => Ok([v.constant_scalar(g, span, what)?; 3]),
        _ => v.constant_vector(g, span, what),
    }
}

/// `repeat(v, period [, count])`: mirrored repetition along each axis
/// whose period is not 0 (hg_sdf's `pModMirror1`), each component
/// `fold(v_i, period_i)`; with a count, that many copies centred on the
/// origin, the end copies extended beyond (see [`limited_fold`]).
fn repeat(g: &mut Graph, args: Args, span: Span) -> Result<Value, Diagnostic> {
    let size = args[0].0.components().len();
    if let Some((v, sp)) = args[1..].iter().find(|a| ![1, size].contains(&a.0.components().len())) {
        return Err(Diagnostic::new(
            *sp,
            format!(
                "type mismatch: repeat of {} takes periods and counts of its size or scalars, found {}",
                args[0].0.type_name(),
                v.type_name()
            ),
        ));
    }
    let period = constants(g, args, 1, "the period")?;
    if let Some(&m) = period.iter().find(|m| !(m.is_finite() && **m >= 0.0)) {
        return Err(Diagnostic::new(
            args[1].1,
            format!("a period must be positive (or 0: no repetition), found {}", Number(m)),
        ));
    }
    let count = match args.get(2) {
        None => vec![f64::INFINITY],
        Some(_) => constants(g, args, 2, "the count")?,
    };
    if let Some(&n) = count
        .iter()
        .find(|n| !(n.is_infinite() && **n > 0.0 || (1.0..=MAX_COPIES).contains(*n) && n.fract() == 0.0))
    {
        return Err(Diagnostic::new(
            args[2].1,
            format!(
                "a count must be a whole number from 1 to {MAX_COPIES}, found {}",
                Number(n)
            ),
        ));
    }
    let mut axis = 0;
    map(g, span, &[args[0].0], |g, c| {
        let at = |c: &[f64]| c[axis.min(c.len() - 1)];
        let (m, n) = (at(&period), at(&count));
        axis += 1;
        if m == 0.0 || n == 1.0 {
            return c[0];
        }
        if n.is_infinite() {
            let mn = g.constant_node(m, span);
            return g.binary(BinaryOp::Fold, c[0], mn, span);
        }
        limited_fold(g, c[0], m, n, span)
    })
}

/// `n` mirrored copies of period `m` centred on the origin: the fold about
/// the first copy's centre `o` (0 for odd `n`, `m/2` for even), and past
/// each end copy's centre `e = (n - 1) m / 2` the line the fold follows
/// there, `s (a - e)` with `s = +-1`. The fold follows that line over half a
/// period on each side of `e`, so `min` or `max` with it selects the line
/// beyond `e + m/2` and the fold before `e - m/2`: continuous and
/// 1-Lipschitz (the min and max rules keep slope 1).
fn limited_fold(g: &mut Graph, a: NodeId, m: f64, n: f64, span: Span) -> NodeId {
    let e = 0.5 * (n - 1.0) * m;
    let o = if n % 2.0 == 0.0 { 0.5 * m } else { 0.0 };
    let shift = g.constant_node(o, span);
    let at = g.binary(BinaryOp::Sub, a, shift, span);
    let mn = g.constant_node(m, span);
    let mut u = g.binary(BinaryOp::Fold, at, mn, span);
    // Upper end, then lower end: fold slope (-1)^j on piece j about `o`.
    for (end, piece) in [(e, (e - o) / m), (-e, (-e - o) / m)] {
        let rising = piece.rem_euclid(2.0) == 0.0;
        let c = g.constant_node(end, span);
        let line = g.binary(BinaryOp::Sub, a, c, span);
        let line = if rising {
            line
        } else {
            g.unary(UnaryOp::Neg, line, span)
        };
        // Beyond the upper end the line leaves the fold upwards if it
        // rises (max keeps it), downwards if it falls (min); at the lower
        // end the other way round.
        let upward = rising == (end > 0.0);
        u = g.binary(if upward { BinaryOp::Max } else { BinaryOp::Min }, u, line, span);
    }
    u
}

/// `polar(v, n)`: `n` copies around the y axis, by the dihedral fold of
/// `(v.x, v.z)` into the wedge `0 <= atan2(z, x) <= pi/n` ([`crate::tape::polar_fold`]).
fn polar(g: &mut Graph, args: Args, span: Span) -> Result<Value, Diagnostic> {
    let v = args[0].0.vector(args[0].1, "the point of polar")?;
    let n = args[1].0.constant_scalar(g, args[1].1, "the number of copies")?;
    if !((1.0..=MAX_POLAR).contains(&n) && n.fract() == 0.0) {
        return Err(Diagnostic::new(
            args[1].1,
            format!(
                "the number of copies must be a whole number from 1 to {MAX_POLAR}, found {}",
                Number(n)
            ),
        ));
    }
    let n = n as u8;
    let x = g.binary(BinaryOp::PolarX(n), v[0], v[2], span);
    let z = g.binary(BinaryOp::PolarZ(n), v[0], v[2], span);
    Ok(Value::Vector([x, v[1], z]))
}

/// `mirror(v, n)`: the half space behind the plane through the origin with
/// normal `n` reflected onto the side `n` points to, `v - 2 min(dot(v, k), 0) k`
/// with `k = normalize(n)` (hg_sdf's `pReflect`); along an axis, `abs` of
/// that component (or `-abs` for a negative axis).
fn mirror(g: &mut Graph, args: Args, span: Span) -> Result<Value, Diagnostic> {
    let v = args[0].0.vector(args[0].1, "the point of mirror")?;
    let n = args[1].0.constant_vector(g, args[1].1, "the normal of mirror")?;
    let norm = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
    if !(norm > 0.0 && norm.is_finite()) {
        return Err(Diagnostic::new(
            args[1].1,
            "the normal of mirror must be a non-zero vector",
        ));
    }
    let k = n.map(|c| c / norm);
    let axes: Vec<usize> = (0..3).filter(|&i| k[i] != 0.0).collect();
    if let [i] = axes[..] {
        let mut out = v;
        out[i] = g.unary(UnaryOp::Abs, v[i], span);
        if k[i] < 0.0 {
            out[i] = g.unary(UnaryOp::Neg, out[i], span);
        }
        return Ok(Value::Vector(out));
    }
    let kn = k.map(|c| g.constant_node(c, span));
    let d = dot(g, v, kn, span);
    let zero = g.constant_node(0.0, span);
    let behind = g.binary(BinaryOp::Min, d, zero, span);
    let two = g.constant_node(-2.0, span);
    let push = g.binary(BinaryOp::Mul, behind, two, span);
    Ok(Value::Vector([0, 1, 2].map(|i| {
        let t = g.binary(BinaryOp::Mul, push, kn[i], span);
        g.binary(BinaryOp::Add, v[i], t, span)
    })))
}

/// `twist(v, k)`: `v` turned about the y axis by `k v.y` radians,
/// `rotate_y(v, deg(k v.y))` (Inigo Quilez's `opTwist`).
fn twist(g: &mut Graph, args: Args, span: Span) -> Result<Value, Diagnostic> {
    let v = args[0].0.vector(args[0].1, "the point of twist")?;
    let k = args[1].0.scalar(args[1].1, "the twist rate")?;
    let t = g.binary(BinaryOp::Mul, k, v[1], span);
    Ok(Value::Vector(turn(g, v, t, 1, span)))
}

/// `bend(v, k)`: `v` turned about the z axis by `-k v.x` radians,
/// `rotate_z(v, -deg(k v.x))` (Inigo Quilez's `opCheapBend`).
fn bend(g: &mut Graph, args: Args, span: Span) -> Result<Value, Diagnostic> {
    let v = args[0].0.vector(args[0].1, "the point of bend")?;
    let k = args[1].0.scalar(args[1].1, "the bend rate")?;
    let t = g.binary(BinaryOp::Mul, k, v[0], span);
    let t = g.unary(UnaryOp::Neg, t, span);
    Ok(Value::Vector(turn(g, v, t, 2, span)))
}

/// `a x b`.
fn cross3(g: &mut Graph, a: [NodeId; 3], b: [NodeId; 3], span: Span) -> [NodeId; 3] {
    let mut term = |i: usize, j: usize| {
        let p = g.binary(BinaryOp::Mul, a[i], b[j], span);
        let q = g.binary(BinaryOp::Mul, a[j], b[i], span);
        g.binary(BinaryOp::Sub, p, q, span)
    };
    [term(1, 2), term(2, 0), term(0, 1)]
}

/// `a - b`, componentwise.
fn sub3(g: &mut Graph, a: [NodeId; 3], b: [NodeId; 3], span: Span) -> [NodeId; 3] {
    [0, 1, 2].map(|i| g.binary(BinaryOp::Sub, a[i], b[i], span))
}

/// A box half extent that no point reaches (finite, so that interval
/// arithmetic on it stays finite).
const UNBOUNDED: f64 = 1e300;

/// A capped cylinder about the y axis, exact:
/// `min(max(d.x, d.y), 0) + length(max(d, 0))` with
/// `d = [hypot(v.x, v.z) - r, |v.y| - h]`.
fn cylinder(g: &mut Graph, args: Args, span: Span) -> Result<Value, Diagnostic> {
    let v = args[0].0.vector(args[0].1, "the point of cylinder")?;
    let r = args[1].0.scalar(args[1].1, "the radius")?;
    let h = args[2].0.scalar(args[2].1, "the half height")?;
    let ring = g.binary(BinaryOp::Hypot, v[0], v[2], span);
    // Constant sizes: the box op's exact rule over (ring, y, 0), the box
    // unbounded along its third axis (the sum spelled out below bounds at
    // 2 where its two terms meet).
    if let (Some(rv), Some(hv)) = (g.constant(r), g.constant(h)) {
        if let Some(index) = g.add_box([rv, hv, UNBOUNDED]) {
            let zero = g.constant_node(0.0, span);
            return Ok(Value::Scalar(g.box_sdf([ring, v[1], zero], index, span)));
        }
    }
    let dx = g.binary(BinaryOp::Sub, ring, r, span);
    let ay = g.unary(UnaryOp::Abs, v[1], span);
    let dy = g.binary(BinaryOp::Sub, ay, h, span);
    Ok(Value::Scalar(capped(g, dx, dy, span)))
}

/// The exact distance to a region bounded by two levels at right angles,
/// from the signed distances `a` and `b` to each:
/// `min(max(a, b), 0) + length(max([a, b], 0))` (a capped cylinder's, an
/// extrusion's).
fn capped(g: &mut Graph, a: NodeId, b: NodeId, span: Span) -> NodeId {
    let zero = g.constant_node(0.0, span);
    let m = g.binary(BinaryOp::Max, a, b, span);
    let inside = g.binary(BinaryOp::Min, m, zero, span);
    let oa = g.binary(BinaryOp::Max, a, zero, span);
    let ob = g.binary(BinaryOp::Max, b, zero, span);
    let outside = g.binary(BinaryOp::Hypot, oa, ob, span);
    g.binary(BinaryOp::Add, inside, outside, span)
}

/// The capsule around the segment from `a` to `b`, exact:
/// `length(v - a - (b - a) h) - r` with
/// `h = clamp(dot(v - a, b - a) / dot(b - a, b - a), 0, 1)`.
fn capsule(g: &mut Graph, args: Args, span: Span) -> Result<Value, Diagnostic> {
    let v = args[0].0.vector(args[0].1, "the point of capsule")?;
    let a = args[1].0.vector(args[1].1, "the first end")?;
    let b = args[2].0.vector(args[2].1, "the second end")?;
    let r = args[3].0.scalar(args[3].1, "the radius")?;
    let pa = sub3(g, v, a, span);
    let ba = sub3(g, b, a, span);
    let num = dot(g, pa, ba, span);
    let den = dot(g, ba, ba, span);
    let q = g.binary(BinaryOp::Div, num, den, span);
    let (zero, one) = (g.constant_node(0.0, span), g.constant_node(1.0, span));
    let lo = g.binary(BinaryOp::Max, q, zero, span);
    let h = g.binary(BinaryOp::Min, lo, one, span);
    let along = ba.map(|c| g.binary(BinaryOp::Mul, c, h, span));
    let off = sub3(g, pa, along, span);
    let len = length(g, off, span);
    Ok(Value::Scalar(g.binary(BinaryOp::Sub, len, r, span)))
}

/// A capped cone around the y axis, radius `r1` at `y = -h` and `r2` at
/// `y = h`: `max(side, |v.y| - h)` with `side` the signed distance to the
/// line of its side in the plane `(hypot(v.x, v.z), v.y)`,
/// `((rho - r1) 2h - (y + h)(r2 - r1)) / hypot(2h, r2 - r1)`. Exact inside
/// and where the nearest point is on a face; below the distance (never
/// above) near the rims.
fn cone(g: &mut Graph, args: Args, span: Span) -> Result<Value, Diagnostic> {
    let v = args[0].0.vector(args[0].1, "the point of cone")?;
    let r1 = args[1].0.constant_scalar(g, args[1].1, "the bottom radius")?;
    let r2 = args[2].0.constant_scalar(g, args[2].1, "the top radius")?;
    let h = args[3].0.constant_scalar(g, args[3].1, "the half height")?;
    // Finite sizes whose side's length (below) is finite too.
    if !(h > 0.0 && r1 >= 0.0 && r2 >= 0.0 && (2.0 * h).hypot(r2 - r1).is_finite()) {
        return Err(Diagnostic::new(
            span,
            "a cone needs radii of at least 0 and a positive half height, all finite",
        ));
    }
    let len = (2.0 * h).hypot(r2 - r1);
    let rho = g.binary(BinaryOp::Hypot, v[0], v[2], span);
    let c = |g: &mut Graph, x: f64| g.constant_node(x, span);
    let (r1n, hn) = (c(g, r1), c(g, h));
    let dr = g.binary(BinaryOp::Sub, rho, r1n, span);
    let kr = c(g, 2.0 * h / len);
    let across = g.binary(BinaryOp::Mul, dr, kr, span);
    let up = g.binary(BinaryOp::Add, v[1], hn, span);
    let ky = c(g, (r2 - r1) / len);
    let along = g.binary(BinaryOp::Mul, up, ky, span);
    let side = g.binary(BinaryOp::Sub, across, along, span);
    let ay = g.unary(UnaryOp::Abs, v[1], span);
    let slab = g.binary(BinaryOp::Sub, ay, hn, span);
    Ok(Value::Scalar(g.binary(BinaryOp::Max, side, slab, span)))
}

/// `(length(v / radii) - 1) min(radii)`: an ellipsoid, exact on its
/// surface and 1-Lipschitz, so never above the distance (Inigo Quilez's
/// sharper `k0 (k0 - 1) / k1` jumps at the centre, where no bound holds).
fn ellipsoid(g: &mut Graph, args: Args, span: Span) -> Result<Value, Diagnostic> {
    let v = args[0].0.vector(args[0].1, "the point of ellipsoid")?;
    let r = constants3(g, args, 1, "the radii of ellipsoid")?;
    // Positive, finite, and with finite reciprocals (the point is divided by them).
    if !r.iter().all(|c| *c > 0.0 && c.is_finite() && (1.0 / c).is_finite()) {
        return Err(Diagnostic::new(
            args[1].1,
            "the radii of an ellipsoid must be positive and finite",
        ));
    }
    let q = [0, 1, 2].map(|i| {
        let inv = g.constant_node(1.0 / r[i], span);
        g.binary(BinaryOp::Mul, v[i], inv, span)
    });
    let len = length(g, q, span);
    let one = g.constant_node(1.0, span);
    let d = g.binary(BinaryOp::Sub, len, one, span);
    let least = g.constant_node(r[0].min(r[1]).min(r[2]), span);
    Ok(Value::Scalar(g.binary(BinaryOp::Mul, d, least, span)))
}

/// A hexagonal prism along z (Inigo Quilez's `sdHexPrism` shape): the
/// hexagon of apothem `r` in the xy plane, `max(|y|, (sqrt(3) |x| + |y|) / 2) - r`
/// (exact inside and off its corners, below the distance near them), made
/// a prism of half length `h` by the exact box rule over that and `z`.
fn hex_prism(g: &mut Graph, args: Args, span: Span) -> Result<Value, Diagnostic> {
    let v = args[0].0.vector(args[0].1, "the point of hex_prism")?;
    let r = args[1].0.constant_scalar(g, args[1].1, "the apothem")?;
    let h = args[2].0.constant_scalar(g, args[2].1, "the half length")?;
    if !(r > 0.0 && h > 0.0 && r.is_finite() && h.is_finite()) {
        return Err(Diagnostic::new(
            span,
            "a hex_prism needs a positive apothem and half length",
        ));
    }
    let ax = g.unary(UnaryOp::Abs, v[0], span);
    let ay = g.unary(UnaryOp::Abs, v[1], span);
    let kx = g.constant_node(0.75f64.sqrt(), span);
    let half = g.constant_node(0.5, span);
    let sx = g.binary(BinaryOp::Mul, ax, kx, span);
    let sy = g.binary(BinaryOp::Mul, ay, half, span);
    let slant = g.binary(BinaryOp::Add, sx, sy, span);
    let hex = g.binary(BinaryOp::Max, ay, slant, span);
    let zero = g.constant_node(0.0, span);
    let index = g
        .add_box([r, h, UNBOUNDED])
        .ok_or_else(|| Diagnostic::new(span, "too many boxes (at most 65 535)"))?;
    Ok(Value::Scalar(g.box_sdf([hex, v[2], zero], index, span)))
}

/// A chain link (Inigo Quilez's `sdLink`), exact: with
/// `q = [v.x, max(|v.y| - le, 0), v.z]`, `hypot(hypot(q.x, q.y) - R, q.z) - r`,
/// a torus of radii `R`, `r` in the xy plane stretched by `2 le` along y.
fn link(g: &mut Graph, args: Args, span: Span) -> Result<Value, Diagnostic> {
    let v = args[0].0.vector(args[0].1, "the point of link")?;
    let le = args[1].0.scalar(args[1].1, "the half length")?;
    let big = args[2].0.scalar(args[2].1, "the major radius")?;
    let small = args[3].0.scalar(args[3].1, "the minor radius")?;
    let ay = g.unary(UnaryOp::Abs, v[1], span);
    let dy = g.binary(BinaryOp::Sub, ay, le, span);
    let zero = g.constant_node(0.0, span);
    let qy = g.binary(BinaryOp::Max, dy, zero, span);
    let ring = g.binary(BinaryOp::Hypot, v[0], qy, span);
    let d = g.binary(BinaryOp::Sub, ring, big, span);
    let t = g.binary(BinaryOp::Hypot, d, v[2], span);
    Ok(Value::Scalar(g.binary(BinaryOp::Sub, t, small, span)))
}

/// `dot(v, normalize(n)) + d`: the signed distance to a plane.
fn plane(g: &mut Graph, args: Args, span: Span) -> Result<Value, Diagnostic> {
    let v = args[0].0.vector(args[0].1, "the point of plane")?;
    let n = args[1].0.vector(args[1].1, "the normal")?;
    let d = args[2].0.scalar(args[2].1, "the offset")?;
    let k = unit(g, n, span);
    let dist = dot(g, v, k, span);
    Ok(Value::Scalar(g.binary(BinaryOp::Add, dist, d, span)))
}

/// `box(v, h - r) - r`: a box of outer half extents `h` with edges rounded
/// by `r`.
fn round_box(g: &mut Graph, args: Args, span: Span) -> Result<Value, Diagnostic> {
    let r = args[2].0.scalar(args[2].1, "the rounding radius")?;
    let inner = map(g, span, &[args[1].0], |g, c| g.binary(BinaryOp::Sub, c[0], r, span))?;
    let boxed = box_of(g, &[args[0], (inner, args[1].1)], span)?;
    let d = boxed.scalar(span, "a box")?;
    Ok(Value::Scalar(g.binary(BinaryOp::Sub, d, r, span)))
}

/// `onion(d, t) = |d| - t` (a shell of half thickness `t`), or
/// `rounded(d, r) = d - r`.
fn shell(g: &mut Graph, onion: bool, args: Args, span: Span) -> Result<Value, Diagnostic> {
    let d = args[0].0.scalar(args[0].1, "the distance")?;
    let t = args[1]
        .0
        .scalar(args[1].1, if onion { "the thickness" } else { "the radius" })?;
    let d = if onion { g.unary(UnaryOp::Abs, d, span) } else { d };
    Ok(Value::Scalar(g.binary(BinaryOp::Sub, d, t, span)))
}

/// `min` or `max` of all the arguments, componentwise.
fn fold(g: &mut Graph, op: BinaryOp, args: Args, span: Span) -> Result<Value, Diagnostic> {
    let vals: Vec<Value> = args.iter().map(|a| a.0).collect();
    map(g, span, &vals, |g, c| {
        let mut acc = c[0];
        for &x in &c[1..] {
            acc = g.binary(op, acc, x, span);
        }
        acc
    })
}

fn clamp(g: &mut Graph, args: Args, span: Span) -> Result<Value, Diagnostic> {
    map(g, span, &[args[0].0, args[1].0, args[2].0], |g, c| {
        let m = g.binary(BinaryOp::Max, c[0], c[1], span);
        g.binary(BinaryOp::Min, m, c[2], span)
    })
}

fn mix(g: &mut Graph, args: Args, span: Span) -> Result<Value, Diagnostic> {
    map(g, span, &[args[0].0, args[1].0, args[2].0], |g, c| {
        let d = g.binary(BinaryOp::Sub, c[1], c[0], span);
        let dt = g.binary(BinaryOp::Mul, d, c[2], span);
        g.binary(BinaryOp::Add, c[0], dt, span)
    })
}

fn hypot(g: &mut Graph, args: Args, span: Span) -> Result<Value, Diagnostic> {
    let a = args[0].0.scalar(args[0].1, "the first argument")?;
    let b = args[1].0.scalar(args[1].1, "the second argument")?;
    Ok(Value::Scalar(g.binary(BinaryOp::Hypot, a, b, span)))
}

/// `smin` or `smax`.
fn smooth(g: &mut Graph, op: BlendOp, args: Args, span: Span) -> Result<Value, Diagnostic> {
    let a = args[0].0.scalar(args[0].1, "the first argument")?;
    let b = args[1].0.scalar(args[1].1, "the second argument")?;
    let k = args[2].0.scalar(args[2].1, "the blend width")?;
    Ok(Value::Scalar(blend(g, op, a, b, k, args[2].1, span)?))
}

/// `length` of a vector or a 2-vector.
fn length_of(g: &mut Graph, args: Args, span: Span) -> Result<Value, Diagnostic> {
    if let Value::Vec2([a, b]) = args[0].0 {
        return Ok(Value::Scalar(g.binary(BinaryOp::Hypot, a, b, span)));
    }
    let c = args[0].0.vector(args[0].1, "the argument of length")?;
    Ok(Value::Scalar(length(g, c, span)))
}

/// `dot` of two vectors or two 2-vectors.
fn dot_of(g: &mut Graph, args: Args, span: Span) -> Result<Value, Diagnostic> {
    if let Value::Vec2(a) = args[0].0 {
        let b = args[1].0.vec2(args[1].1, "the second argument of dot")?;
        return Ok(Value::Scalar(dot2(g, a, b, span)));
    }
    let a = args[0].0.vector(args[0].1, "the first argument of dot")?;
    let b = args[1].0.vector(args[1].1, "the second argument of dot")?;
    Ok(Value::Scalar(dot(g, a, b, span)))
}

fn dot2(g: &mut Graph, a: [NodeId; 2], b: [NodeId; 2], span: Span) -> NodeId {
    let x = g.binary(BinaryOp::Mul, a[0], b[0], span);
    let y = g.binary(BinaryOp::Mul, a[1], b[1], span);
    g.binary(BinaryOp::Add, x, y, span)
}

/// `circle(q, r) = length(q) - r`, exact.
fn circle(g: &mut Graph, args: Args, span: Span) -> Result<Value, Diagnostic> {
    let [a, b] = args[0].0.vec2(args[0].1, "the point of circle")?;
    let r = args[1].0.scalar(args[1].1, "the radius")?;
    let len = g.binary(BinaryOp::Hypot, a, b, span);
    Ok(Value::Scalar(g.binary(BinaryOp::Sub, len, r, span)))
}

/// `rect(q, h)`: the exact distance to the rectangle of half extents `h`
/// (a 2-vector or a scalar), `box` in two dimensions: by the box op, whose
/// rule is exact, over `(q.x, q.y, 0)` for constant extents.
fn rect(g: &mut Graph, args: Args, span: Span) -> Result<Value, Diagnostic> {
    let [a, b] = args[0].0.vec2(args[0].1, "the point of rect")?;
    let h = match args[1].0 {
        Value::Scalar(h) => [h, h],
        other => other.vec2(args[1].1, "the half extents of rect")?,
    };
    let zero = g.constant_node(0.0, span);
    let far = g.constant_node(UNBOUNDED, span);
    let args3 = [
        (Value::Vector([a, b, zero]), args[0].1),
        (Value::Vector([h[0], h[1], far]), args[1].1),
    ];
    box_of(g, &args3, span)
}

/// `polygon(q, a, b, c, ...)`: a convex polygon of constant corners
/// (2-vectors, counter-clockwise), the largest of its edges' signed line
/// distances `dot(q - a, n)` (`n` the edge's outward unit normal). Exact
/// inside and where the nearest point is on an edge, below the distance
/// (never above) off the corners; 1-Lipschitz.
fn polygon(g: &mut Graph, args: Args, span: Span) -> Result<Value, Diagnostic> {
    let q = args[0].0.vec2(args[0].1, "the point of polygon")?;
    let mut corners = Vec::with_capacity(args.len() - 1);
    for (v, sp) in &args[1..] {
        let c = v.vec2(*sp, "a corner of polygon")?;
        let at = |n: NodeId| {
            g.constant(n)
                .ok_or_else(|| Diagnostic::new(*sp, "a corner of polygon must be a constant"))
        };
        corners.push([at(c[0])?, at(c[1])?]);
    }
    let n = corners.len();
    let edge = |i: usize| {
        let (a, b) = (corners[i], corners[(i + 1) % n]);
        [b[0] - a[0], b[1] - a[1]]
    };
    // Convex and counter-clockwise: every turn from an edge to the next is left.
    for i in 0..n {
        let (e, f) = (edge(i), edge((i + 1) % n));
        let turn = e[0] * f[1] - e[1] * f[0];
        if turn <= 0.0 || turn.is_nan() {
            return Err(Diagnostic::new(
                args[1 + (i + 1) % n].1,
                "a polygon's corners must go counter-clockwise around a convex outline (this corner turns right or not at all)",
            ));
        }
    }
    let mut d: Option<NodeId> = None;
    for (i, corner) in corners.iter().enumerate() {
        let e = edge(i);
        let len = e[0].hypot(e[1]);
        let normal = [e[1] / len, -e[0] / len];
        let offset = normal[0] * corner[0] + normal[1] * corner[1];
        let nx = g.constant_node(normal[0], span);
        let ny = g.constant_node(normal[1], span);
        let along = {
            let x = g.binary(BinaryOp::Mul, q[0], nx, span);
            let y = g.binary(BinaryOp::Mul, q[1], ny, span);
            g.binary(BinaryOp::Add, x, y, span)
        };
        let off = g.constant_node(offset, span);
        let line = g.binary(BinaryOp::Sub, along, off, span);
        d = Some(match d {
            None => line,
            Some(acc) => g.binary(BinaryOp::Max, acc, line, span),
        });
    }
    Ok(Value::Scalar(d.expect("three corners or more")))
}

/// `extrude(d, z, h)`: the 2D distance `d` made a solid of half length `h`
/// along `z`, `min(max(d, w), 0) + length(max([d, w], 0))` with
/// `w = |z| - h`: exact where `d` is.
fn extrude(g: &mut Graph, args: Args, span: Span) -> Result<Value, Diagnostic> {
    let d = args[0].0.scalar(args[0].1, "the profile's distance")?;
    let z = args[1].0.scalar(args[1].1, "the coordinate along the extrusion")?;
    let h = args[2].0.scalar(args[2].1, "the half length")?;
    let az = g.unary(UnaryOp::Abs, z, span);
    let w = g.binary(BinaryOp::Sub, az, h, span);
    Ok(Value::Scalar(capped(g, d, w, span)))
}

/// `revolve(v, offset) = [length(v.xz) - offset, v.y]`: the point of the
/// profile plane that a solid of revolution about the y axis sees (a 2D
/// shape of it, revolved; `circle(revolve(p, R), r)` is a torus).
fn revolve(g: &mut Graph, args: Args, span: Span) -> Result<Value, Diagnostic> {
    let v = args[0].0.vector(args[0].1, "the point of revolve")?;
    let offset = args[1].0.scalar(args[1].1, "the offset")?;
    let ring = g.binary(BinaryOp::Hypot, v[0], v[2], span);
    let r = g.binary(BinaryOp::Sub, ring, offset, span);
    Ok(Value::Vec2([r, v[1]]))
}

fn cross(g: &mut Graph, args: Args, span: Span) -> Result<Value, Diagnostic> {
    let a = args[0].0.vector(args[0].1, "the first argument of cross")?;
    let b = args[1].0.vector(args[1].1, "the second argument of cross")?;
    Ok(Value::Vector(cross3(g, a, b, span)))
}

/// `rotate_x`, `rotate_y` or `rotate_z`: about the axis 0, 1 or 2.
fn rotate_by(g: &mut Graph, axis: usize, args: Args, span: Span) -> Result<Value, Diagnostic> {
    let c = args[0].0.vector(args[0].1, "the vector to rotate")?;
    let t = args[1].0.scalar(args[1].1, "the angle")?;
    Ok(Value::Vector(rotate(g, c, t, axis, span)))
}

fn sphere(g: &mut Graph, args: Args, span: Span) -> Result<Value, Diagnostic> {
    let c = args[0].0.vector(args[0].1, "the point of sphere")?;
    let r = args[1].0.scalar(args[1].1, "the radius")?;
    let len = length(g, c, span);
    Ok(Value::Scalar(g.binary(BinaryOp::Sub, len, r, span)))
}

fn box_of(g: &mut Graph, args: Args, span: Span) -> Result<Value, Diagnostic> {
    let c = args[0].0.vector(args[0].1, "the point of box")?;
    let h = match args[1].0 {
        Value::Vector(h) => h,
        Value::Scalar(h) => [h; 3],
        Value::Vec2(_) => {
            return Err(Diagnostic::new(
                args[1].1,
                "type mismatch: the half extents of box must be a scalar or a vector, found a 2-vector",
            ))
        }
    };
    // Constant extents: one op with its exact 1-Lipschitz rule (the
    // spelled-out formula bounds at 2 where its two terms meet).
    if let [Some(a), Some(b), Some(c3)] = h.map(|n| g.constant(n)) {
        if let Some(index) = g.add_box([a, b, c3]) {
            return Ok(Value::Scalar(g.box_sdf(c, index, span)));
        }
    }
    Ok(Value::Scalar(box_sdf(g, c, h, span)))
}

fn torus(g: &mut Graph, args: Args, span: Span) -> Result<Value, Diagnostic> {
    let c = args[0].0.vector(args[0].1, "the point of torus")?;
    let big = args[1].0.scalar(args[1].1, "the major radius")?;
    let small = args[2].0.scalar(args[2].1, "the minor radius")?;
    let ring = g.binary(BinaryOp::Hypot, c[0], c[2], span);
    let d = g.binary(BinaryOp::Sub, ring, big, span);
    let h = g.binary(BinaryOp::Hypot, d, c[1], span);
    Ok(Value::Scalar(g.binary(BinaryOp::Sub, h, small, span)))
}

/// `wyvill`, `blinn` or `metaball`: one blob at the origin.
fn kernel(g: &mut Graph, kernel: Kernel, args: Args, span: Span) -> Result<Value, Diagnostic> {
    let c = args[0].0.vector(args[0].1, "the point of a kernel")?;
    let r = args[1].0.constant_scalar(g, args[1].1, "a kernel radius")?;
    if !Blob::radius_ok(r) {
        return Err(Diagnostic::new(args[1].1, radius_error("a kernel radius", r)));
    }
    // Untruncated: `blinn(v, R)` is never cut off (LANGUAGE.md).
    let set = BlobSet::untruncated(
        kernel,
        vec![Blob {
            center: [0.0; 3],
            radius: r,
            strength: 1.0,
        }],
    );
    let index = g.add_blob_set(set, span)?;
    // The kernel is radial about the origin: of a turned point, it is the
    // kernel of the point's length, which the jets bound by 1 (the turn
    // preserves length; its components' slopes do not show it).
    let c = if turned_pair(g, c).is_some() {
        let zero = g.constant_node(0.0, span);
        [length(g, c, span), zero, zero]
    } else {
        c
    };
    Ok(Value::Scalar(g.blobs(c, index, span)))
}

fn noise(g: &mut Graph, args: Args, span: Span) -> Result<Value, Diagnostic> {
    let c = args[0].0.vector(args[0].1, "the point of noise")?;
    let index = g.noise_index();
    Ok(Value::Scalar(g.noise(c, index, span)))
}

/// Applies `f` componentwise when any argument is a vector or a 2-vector
/// (scalars are broadcast), or once to the scalars; vectors of both sizes
/// together are a type error at `span`.
fn map(
    g: &mut Graph,
    span: Span,
    vals: &[Value],
    mut f: impl FnMut(&mut Graph, &[NodeId]) -> NodeId,
) -> Result<Value, Diagnostic> {
    let size = vals.iter().map(|v| v.components().len()).max().unwrap_or(1);
    if vals.iter().any(|v| ![1, size].contains(&v.components().len())) {
        return Err(Diagnostic::new(
            span,
            "type mismatch: a vector and a 2-vector together (componentwise arguments must match)",
        ));
    }
    let mut at = |i: usize| {
        let c: Vec<NodeId> = vals
            .iter()
            .map(|v| v.components()[i.min(v.components().len() - 1)])
            .collect();
        f(g, &c)
    };
    Ok(match size {
        1 => Value::Scalar(at(0)),
        2 => Value::Vec2([at(0), at(1)]),
        _ => Value::Vector([at(0), at(1), at(2)]),
    })
}

/// `|v|` as nested norms, the inner one over a turned pair of components
/// if there is one (so that [`Graph::unturned`] sees it).
pub fn length(g: &mut Graph, c: [NodeId; 3], span: Span) -> NodeId {
    let (i, j, k) = match turned_pair(g, c) {
        Some((i, j)) => (i, j, 3 - i - j),
        None => (0, 1, 2),
    };
    let inner = g.binary(BinaryOp::Hypot, c[i], c[j], span);
    g.binary(BinaryOp::Hypot, inner, c[k], span)
}

/// Two components of `c` that are a pair turned by an angle (see
/// [`Graph::unturned`]).
fn turned_pair(g: &Graph, c: [NodeId; 3]) -> Option<(usize, usize)> {
    [(1, 2), (0, 2), (0, 1)]
        .into_iter()
        .find(|&(i, j)| g.unturned(c[i], c[j]).is_some())
}

fn dot(g: &mut Graph, a: [NodeId; 3], b: [NodeId; 3], span: Span) -> NodeId {
    let mut acc = g.binary(BinaryOp::Mul, a[0], b[0], span);
    for i in 1..3 {
        let t = g.binary(BinaryOp::Mul, a[i], b[i], span);
        acc = g.binary(BinaryOp::Add, acc, t, span);
    }
    acc
}

/// Right-handed rotation by `t` degrees about `axis`.
fn rotate(g: &mut Graph, v: [NodeId; 3], t: NodeId, axis: usize, span: Span) -> [NodeId; 3] {
    let rad = g.constant_node(std::f64::consts::PI / 180.0, span);
    let a = g.binary(BinaryOp::Mul, t, rad, span);
    turn(g, v, a, axis, span)
}

/// Right-handed rotation by `a` radians about `axis`, in the form
/// [`Graph::unturned`] recognises.
fn turn(g: &mut Graph, v: [NodeId; 3], a: NodeId, axis: usize, span: Span) -> [NodeId; 3] {
    let c = g.unary(UnaryOp::Cos, a, span);
    let s = g.unary(UnaryOp::Sin, a, span);
    // (i, j) is the rotated plane, in the order that makes the turn right-handed.
    let (i, j) = match axis {
        0 => (1, 2),
        1 => (2, 0),
        _ => (0, 1),
    };
    let mut out = v;
    let ic = g.binary(BinaryOp::Mul, v[i], c, span);
    let js = g.binary(BinaryOp::Mul, v[j], s, span);
    out[i] = g.binary(BinaryOp::Sub, ic, js, span);
    let is = g.binary(BinaryOp::Mul, v[i], s, span);
    let jc = g.binary(BinaryOp::Mul, v[j], c, span);
    out[j] = g.binary(BinaryOp::Add, is, jc, span);
    out
}

/// The exact box distance of LANGUAGE.md.
fn box_sdf(g: &mut Graph, v: [NodeId; 3], h: [NodeId; 3], span: Span) -> NodeId {
    let zero = g.constant_node(0.0, span);
    let q = [0, 1, 2].map(|i| {
        let a = g.unary(UnaryOp::Abs, v[i], span);
        g.binary(BinaryOp::Sub, a, h[i], span)
    });
    let outside = q.map(|qi| g.binary(BinaryOp::Max, qi, zero, span));
    let out_len = length(g, outside, span);
    let m01 = g.binary(BinaryOp::Max, q[0], q[1], span);
    let m = g.binary(BinaryOp::Max, m01, q[2], span);
    let inside = g.binary(BinaryOp::Min, m, zero, span);
    g.binary(BinaryOp::Add, out_len, inside, span)
}

/// A smooth blend: one op for a constant width, else spelled out.
fn blend(
    g: &mut Graph,
    op: BlendOp,
    a: NodeId,
    b: NodeId,
    k: NodeId,
    k_span: Span,
    span: Span,
) -> Result<NodeId, Diagnostic> {
    if let Some(kv) = g.constant(k) {
        if kv == 0.0 || (kv > 0.0 && !(0.25 / kv).is_finite()) {
            // The blend's limit as its width vanishes (the formula is 0 / 0).
            // So is a subnormal width whose `1 / (4k)` overflows (below
            // 1.4e-309): the blend moves min or max by at most `k / 4`.
            let hard = match op {
                BlendOp::SMin => BinaryOp::Min,
                BlendOp::SMax => BinaryOp::Max,
            };
            return Ok(g.binary(hard, a, b, span));
        }
        if !(kv > 0.0 && kv.is_finite()) {
            return Err(Diagnostic::new(
                k_span,
                format!(
                    "a blend width must be positive (or 0: a plain min or max), found {}",
                    Number(kv)
                ),
            ));
        }
        return Ok(g.blend(op, a, b, kv, span));
    }
    // General k: min(a, b) - max(k - |a - b|, 0)^2 / (4k), and smax by symmetry.
    let (a, b) = match op {
        BlendOp::SMin => (a, b),
        BlendOp::SMax => (g.unary(UnaryOp::Neg, a, span), g.unary(UnaryOp::Neg, b, span)),
    };
    let d = g.binary(BinaryOp::Sub, a, b, span);
    let ad = g.unary(UnaryOp::Abs, d, span);
    let kd = g.binary(BinaryOp::Sub, k, ad, span);
    let zero = g.constant_node(0.0, span);
    let h = g.binary(BinaryOp::Max, kd, zero, span);
    let h2 = g.unary(UnaryOp::Square, h, span);
    let four = g.constant_node(4.0, span);
    let k4 = g.binary(BinaryOp::Mul, k, four, span);
    let corr = g.binary(BinaryOp::Div, h2, k4, span);
    let m = g.binary(BinaryOp::Min, a, b, span);
    let r = g.binary(BinaryOp::Sub, m, corr, span);
    Ok(match op {
        BlendOp::SMin => r,
        BlendOp::SMax => g.unary(UnaryOp::Neg, r, span),
    })
}

/// How [`octaves`] shapes each octave `n`: `n`, `|n|` or `(1 - |n|)^2`.
#[derive(Clone, Copy)]
enum Octaves {
    Fbm,
    Turbulence,
    Ridged,
}

/// `fbm`, `turbulence`, `ridged`: sums of noise octaves,
/// `sum_i gain^i t(noise(lacunarity^i v + o_i))` with `t` the identity,
/// `|n|`, or `(1 - |n|)^2`, and fixed offsets `o_i` (`o_0 = 0`) that keep the
/// octaves' lattices from lining up at the origin.
fn octaves(g: &mut Graph, shape: Octaves, args: Args, span: Span) -> Result<Value, Diagnostic> {
    let c = args[0].0.vector(args[0].1, "the point of a noise")?;
    let param = |g: &Graph, i: usize, what: &str| -> Result<f64, Diagnostic> {
        match args.get(i) {
            None => Ok(OCTAVE_PARAMS[i - 1].1),
            Some((v, sp)) => v.constant_scalar(g, *sp, what),
        }
    };
    let n = param(g, 1, "the number of octaves")?;
    let lac = param(g, 2, "the lacunarity")?;
    let gain = param(g, 3, "the gain")?;
    if !((1.0..=MAX_OCTAVES).contains(&n) && n.fract() == 0.0) {
        return Err(Diagnostic::new(
            args[1].1,
            format!("octaves must be an integer from 1 to {MAX_OCTAVES}, found {n}"),
        ));
    }
    for (v, i, what) in [(lac, 2, "lacunarity"), (gain, 3, "gain")] {
        if !v.is_finite() {
            return Err(Diagnostic::new(args[i].1, format!("the {what} must be finite")));
        }
    }
    let index = g.noise_index();
    let mut total: Option<NodeId> = None;
    for i in 0..n as usize {
        let freq = lac.powi(i as i32);
        let amp = gain.powi(i as i32);
        let offset = [5.371, 7.177, 3.839].map(|o| o * i as f64);
        let q = [0, 1, 2].map(|a| {
            let f = g.constant_node(freq, span);
            let s = g.binary(BinaryOp::Mul, c[a], f, span);
            let o = g.constant_node(offset[a], span);
            g.binary(BinaryOp::Add, s, o, span)
        });
        let nz = g.noise(q, index, span);
        let t = match shape {
            Octaves::Fbm => nz,
            Octaves::Turbulence => g.unary(UnaryOp::Abs, nz, span),
            Octaves::Ridged => {
                let a = g.unary(UnaryOp::Abs, nz, span);
                let one = g.constant_node(1.0, span);
                let r = g.binary(BinaryOp::Sub, one, a, span);
                g.unary(UnaryOp::Square, r, span)
            }
        };
        let ampn = g.constant_node(amp, span);
        let term = g.binary(BinaryOp::Mul, t, ampn, span);
        total = Some(match total {
            None => term,
            Some(acc) => g.binary(BinaryOp::Add, acc, term, span),
        });
    }
    Ok(Value::Scalar(total.expect("at least one octave")))
}

/// The message for a blob or kernel radius `r` outside what a blob set takes.
pub fn radius_error(what: &str, r: f64) -> String {
    if r > 0.0 && r.is_finite() {
        format!(
            "{what} must be between {} and {}, found {}",
            Number(1.0 / BLOB_LIMIT),
            Number(BLOB_LIMIT),
            Number(r)
        )
    } else {
        format!("{what} must be positive, found {}", Number(r))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The argument counts a test calls `params` with: each it accepts, and
    /// one fewer and one more than those where they are not accepted.
    fn counts(params: Params) -> Vec<usize> {
        let (least, most) = match params {
            Exactly(names) => (names.len(), names.len()),
            Optional(required, optional) => (required.len(), required.len() + optional.len()),
            AtLeast(least) => (least, least + 2),
        };
        (least.saturating_sub(1)..=most + 1).collect()
    }

    #[test]
    fn every_built_in_lowers_when_called_with_its_arity() {
        let mut names: Vec<&str> = TABLE.iter().map(|b| b.name).collect();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), TABLE.len(), "a name listed twice");
        let span = Span::default();
        for b in TABLE {
            for n in counts(b.params) {
                // Each argument a scalar (x), a vector (p), a 2-vector
                // (p.xz), a constant (1), a constant vector ([1, 2, 3]) or a
                // constant 2-vector (corner i of a convex polygon on a circle):
                // some choice must lower, none may panic.
                let mut lowered = 0;
                for choice in 0..6usize.pow(n as u32) {
                    let mut g = Graph::new();
                    let args: Vec<(Value, Span)> = (0..n)
                        .map(|i| {
                            let v = match choice / 6usize.pow(i as u32) % 6 {
                                0 => Value::Scalar(g.input(0, span)),
                                1 => Value::Vector([0, 1, 2].map(|a| g.input(a, span))),
                                2 => Value::Vec2([0, 2].map(|a| g.input(a, span))),
                                3 => Value::Scalar(g.constant_node(1.0, span)),
                                4 => Value::Vector([1.0, 2.0, 3.0].map(|c| g.constant_node(c, span))),
                                _ => {
                                    let t = i as f64 * std::f64::consts::TAU / 7.0;
                                    Value::Vec2([t.cos(), t.sin()].map(|c| g.constant_node(c, span)))
                                }
                            };
                            (v, span)
                        })
                        .collect();
                    match b.call(&mut g, &args, span) {
                        Ok(_) => lowered += 1,
                        Err(e) => assert_eq!(
                            e.message.starts_with("wrong number of arguments"),
                            !b.params.accepts(n),
                            "{}, {n} arguments: {}",
                            b.name,
                            e.message
                        ),
                    }
                }
                assert_eq!(lowered > 0, b.params.accepts(n), "{} with {n} arguments", b.name);
            }
        }
    }

    #[test]
    fn arity_errors_say_what_a_built_in_takes() {
        let message = |name: &str, n: usize| {
            let mut g = Graph::new();
            let args = vec![(Value::Scalar(g.input(0, Span::default())), Span::default()); n];
            let b = find(name).expect("a built-in");
            b.call(&mut g, &args, Span::default()).unwrap_err().message
        };
        assert_eq!(
            message("sphere", 1),
            "wrong number of arguments: `sphere` takes 2 (v, r), found 1"
        );
        assert_eq!(
            message("min", 1),
            "wrong number of arguments: `min` takes 2 or more, found 1"
        );
        assert_eq!(
            message("fbm", 5),
            "wrong number of arguments: `fbm` takes 1 to 4 (v, octaves = 5, lacunarity = 2, gain = 0.5), found 5"
        );
        assert!(find("tau").is_none() && find("frob").is_none());
    }
}
