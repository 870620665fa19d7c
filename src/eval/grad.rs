//! Forward-mode automatic differentiation: values with their gradients.

use super::value::{run, run_lanes, run_with_params, TapeValue};
use crate::blobs::BlobSet;
use crate::noise::Noise;
use crate::tape::{box_distance, box_gradient, polar_sector, BinaryOp, BlendOp, Tape, TapeParam, UnaryOp};

/// A value and its gradient with respect to (x, y, z).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Grad {
    /// The value.
    pub v: f64,
    /// Its partial derivatives.
    pub d: [f64; 3],
}

impl Grad {
    /// A constant (zero gradient).
    pub fn constant(v: f64) -> Grad {
        Grad { v, d: [0.0; 3] }
    }

    /// The input along `axis`.
    pub fn input(v: f64, axis: usize) -> Grad {
        let mut d = [0.0; 3];
        d[axis] = 1.0;
        Grad { v, d }
    }

    /// Euclidean norm of the gradient.
    pub fn norm(&self) -> f64 {
        // hypot: squares of components below 1e-154 or above 1e154 would
        // underflow or overflow.
        self.d[0].hypot(self.d[1]).hypot(self.d[2])
    }

    fn chain(self, v: f64, slope: f64) -> Grad {
        Grad {
            v,
            d: self.d.map(|d| d * slope),
        }
    }

    fn combine(v: f64, a: Grad, sa: f64, b: Grad, sb: f64) -> Grad {
        Grad {
            v,
            d: [0, 1, 2].map(|i| a.d[i] * sa + b.d[i] * sb),
        }
    }

    /// `op(self)`. Where the derivative is undefined (abs at 0, sqrt at 0)
    /// a one-sided value is taken.
    pub fn unary(self, op: UnaryOp) -> Grad {
        let v = op.apply(self.v);
        self.chain(v, unary_slope(op, self.v, v))
    }

    /// `op(self, b)`. At ties of min/max the first operand's gradient is taken.
    pub fn binary(self, op: BinaryOp, b: Grad) -> Grad {
        let (sa, sb) = binary_slopes(op, self.v, b.v);
        Grad::combine(op.apply(self.v, b.v), self, sa, b, sb)
    }

    /// `op(self, b, k)`.
    pub fn blend(self, op: BlendOp, b: Grad, k: f64) -> Grad {
        let s = op.weight(self.v, b.v, k);
        Grad::combine(op.apply(self.v, b.v, k), self, s, b, 1.0 - s)
    }

    /// `g(self, b, c)` for a function `g` of a vector with value `v` and
    /// gradient `dg` at `(self.v, b.v, c.v)`: the chain rule.
    pub fn vector(v: f64, dg: [f64; 3], args: [Grad; 3]) -> Grad {
        Grad {
            v,
            d: [0, 1, 2].map(|i| dg[0] * args[0].d[i] + dg[1] * args[1].d[i] + dg[2] * args[2].d[i]),
        }
    }
}

/// The slope of `op` at `a`, where `v = op(a)`: one-sided where the
/// derivative is undefined (abs and sqrt at 0). Shared by [`Grad`] and the
/// batch gradient evaluator, so they agree bit for bit.
#[inline(always)]
pub(crate) fn unary_slope(op: UnaryOp, a: f64, v: f64) -> f64 {
    match op {
        UnaryOp::Neg => -1.0,
        UnaryOp::Abs => {
            if a < 0.0 {
                -1.0
            } else {
                1.0
            }
        }
        UnaryOp::Sqrt => 0.5 / v,
        UnaryOp::Square => 2.0 * a,
        UnaryOp::Exp => v,
        UnaryOp::Ln => 1.0 / a,
        UnaryOp::Sin => a.cos(),
        UnaryOp::Cos => -a.sin(),
        UnaryOp::Tan => 1.0 + v * v,
        UnaryOp::Asin => 1.0 / (1.0 - a * a).sqrt(),
        UnaryOp::Acos => -1.0 / (1.0 - a * a).sqrt(),
        UnaryOp::Atan => 1.0 / (1.0 + a * a),
        // Steps: flat between their jumps (which the jets and bounds see).
        UnaryOp::Floor | UnaryOp::Ceil | UnaryOp::Round | UnaryOp::Not => 0.0,
    }
}

/// The slopes of `fold(x, y) = h - |t - m|` (`m = |y|`, `h = m/2`,
/// `t = x + h - 2 m q`, `q = floor((x + h) / 2m)`): `-sgn(t - m)` in `x`,
/// and in `m`, `1/2 + sgn(t - m) (1/2 + 2q)` (at a peak, the rising side's).
#[inline(always)]
fn fold_slopes(x: f64, y: f64) -> (f64, f64) {
    let m = y.abs();
    let h = 0.5 * m;
    let t = (x + h).rem_euclid(2.0 * m);
    let q = ((x + h) / (2.0 * m)).floor();
    let side = if t < m { -1.0 } else { 1.0 };
    (-side, y.signum() * (0.5 + side * (0.5 + 2.0 * q)))
}

/// The slopes of `op(x, y)` in `x` and in `y` (at ties of min/max, the
/// first operand's). Shared as [`unary_slope`] is.
#[inline(always)]
pub(crate) fn binary_slopes(op: BinaryOp, x: f64, y: f64) -> (f64, f64) {
    match op {
        BinaryOp::Add => (1.0, 1.0),
        BinaryOp::Sub => (1.0, -1.0),
        BinaryOp::Mul => (y, x),
        BinaryOp::Div => (1.0 / y, -x / (y * y)),
        BinaryOp::Min => {
            if x <= y {
                (1.0, 0.0)
            } else {
                (0.0, 1.0)
            }
        }
        BinaryOp::Max => {
            if x >= y {
                (1.0, 0.0)
            } else {
                (0.0, 1.0)
            }
        }
        // A step: flat on either side (its jump has no slope; the jets and
        // the bounds say so).
        BinaryOp::Compare => (0.0, 0.0),
        // a - |b| floor(a / |b|) off the jumps (rem_euclid's convention).
        BinaryOp::Mod => (1.0, -(x / y.abs()).floor() * y.signum()),
        BinaryOp::And => {
            if x == 0.0 {
                (1.0, 0.0)
            } else {
                (0.0, 1.0)
            }
        }
        BinaryOp::Or => {
            if x != 0.0 {
                (1.0, 0.0)
            } else {
                (0.0, 1.0)
            }
        }
        // d atan2(y, x) = (x dy - y dx) / (x^2 + y^2); none at the origin.
        BinaryOp::Atan2 => {
            let r2 = x * x + y * y;
            if r2 > 0.0 {
                (y / r2, -x / r2)
            } else {
                (0.0, 0.0)
            }
        }
        BinaryOp::Fold => fold_slopes(x, y),
        // The folded point is the point turned by -phi (and mirrored on the
        // side s = -1): its rows of that orthogonal map.
        BinaryOp::PolarX(n) => {
            let (phi, _) = polar_sector(x, y, n);
            (phi.cos(), phi.sin())
        }
        BinaryOp::PolarZ(n) => {
            let (phi, s) = polar_sector(x, y, n);
            (-s * phi.sin(), s * phi.cos())
        }
        BinaryOp::Hypot => {
            // f64::hypot does not underflow where x * x does.
            let h = x.hypot(y);
            if h > 0.0 {
                (x / h, y / h)
            } else {
                (0.0, 0.0)
            }
        }
    }
}

impl TapeValue for Grad {
    type Input = f64;
    fn constant(v: f64) -> Grad {
        Grad::constant(v)
    }
    fn input(v: f64, axis: usize) -> Grad {
        Grad::input(v, axis)
    }
    fn param(p: &TapeParam) -> Grad {
        Grad::constant(p.value)
    }
    fn unary(self, op: UnaryOp) -> Grad {
        Grad::unary(self, op)
    }
    fn binary(self, op: BinaryOp, b: Grad) -> Grad {
        Grad::binary(self, op, b)
    }
    fn blend(self, op: BlendOp, b: Grad, k: f64) -> Grad {
        Grad::blend(self, op, b, k)
    }
    fn noise(noise: &Noise, args: [Grad; 3]) -> Grad {
        let (v, dg) = noise.value_grad(args.map(|g| g.v));
        Grad::vector(v, dg, args)
    }
    fn blobs(set: &BlobSet, args: [Grad; 3]) -> Grad {
        let (v, dg) = set.value_grad(args.map(|g| g.v));
        Grad::vector(v, dg, args)
    }
    fn box_sdf(h: [f64; 3], args: [Grad; 3]) -> Grad {
        let p = args.map(|g| g.v);
        Grad::vector(box_distance(p, h), box_gradient(p, h), args)
    }
}

/// Evaluates f and its gradient, at one point or over slices.
pub struct GradEval<'a> {
    tape: &'a Tape,
    regs: Vec<Grad>,
    /// Registers of [`eval_slice`](Self::eval_slice), all lanes.
    lanes: Vec<Grad>,
    /// Its points.
    inputs: Vec<[f64; 3]>,
}

impl<'a> GradEval<'a> {
    /// An evaluator for `tape`.
    pub fn new(tape: &'a Tape) -> Self {
        GradEval {
            tape,
            regs: Vec::new(),
            lanes: Vec::new(),
            inputs: Vec::new(),
        }
    }

    /// f and its gradient at `p`.
    pub fn eval(&mut self, p: [f64; 3]) -> Grad {
        eval_grad_with_registers(self.tape, &mut self.regs, p)
    }

    /// f and its gradient at `p` with the tape's params at the values of
    /// `params` (one for each).
    pub fn eval_with_params(&mut self, p: [f64; 3], params: &[TapeParam]) -> Grad {
        run_with_params(self.tape, &mut self.regs, p, params, |_, _| {})
    }

    /// `out[i]` = f and gradient at `(xs[i], ys[i], zs[i])`, the same bit for
    /// bit as [`eval`](Self::eval), op by op over all the points
    /// ([`run_lanes`]). Renders take their gradients from the faster batch
    /// evaluator instead (`eval_grads_with_registers`, bit for bit the same).
    pub fn eval_slice(&mut self, xs: &[f64], ys: &[f64], zs: &[f64], out: &mut [Grad]) {
        assert!(xs.len() == ys.len() && ys.len() == zs.len() && zs.len() == out.len());
        self.inputs.clear();
        self.inputs.extend((0..xs.len()).map(|i| [xs[i], ys[i], zs[i]]));
        run_lanes(self.tape, &mut self.lanes, &self.inputs, out);
    }
}

/// [`GradEval::eval`] with a caller-owned register file (grown as needed).
pub fn eval_grad_with_registers(tape: &Tape, regs: &mut Vec<Grad>, p: [f64; 3]) -> Grad {
    run(tape, regs, p, |_, _| {})
}
