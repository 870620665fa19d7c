//! Interval jets: over a box, an enclosure of f, an enclosure of each
//! partial derivative, and a bound `k` on |grad f|, propagated op by op.
//!
//! Two rules bound the gradient of every op and the better one is kept at
//! each node:
//! - *interval gradients*: forward-mode differentiation in interval
//!   arithmetic gives `g`, an enclosure of each partial; `|grad f| <= |g|max`
//!   (the norm of the componentwise magnitudes);
//! - *composition*: Lipschitz constants combine by rules such as
//!   `k(a + b) <= k(a) + k(b)`, `k(a b) <= |b|max k(a) + |a|max k(b)`,
//!   `k(min(a, b)) <= max(k(a), k(b))`, `k(hypot(a, b)) <= sqrt(k(a)^2 + k(b)^2)`,
//!   `k(smin(a, b)) <= max(k(a), k(b))` (its gradient is a convex combination),
//!   `k(g(u(p))) <= L_g sigma(J_u)` for noise and blob sets of a vector `u`.
//!
//! Composition is exact on distance-like trees (min, max, norms), interval
//! gradients on polynomials over small boxes; neither dominates. A bound is
//! infinite where an op's slope is (sqrt or division reaching 0): the first
//! such op of the tape is reported as the culprit.

use super::norm::{norm_max, norm_up, spectral_norm_bound, up, SQUARES_SAFE};
use crate::blobs::BlobSet;
use crate::eval::{run_lanes, run_with_params, IntervalEval, PointEval, TapeValue};
use crate::interval::Interval;
use crate::noise::Noise;
use crate::noise::NOISE_LIPSCHITZ;
use crate::tape::{BinaryOp, BlendOp, Tape, TapeParam, UnaryOp};

/// Value enclosure, gradient enclosure and gradient-norm bound over a box.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Jet {
    /// Enclosure of the value.
    pub v: Interval,
    /// Enclosure of each partial derivative.
    pub g: [Interval; 3],
    /// Upper bound of |grad| over the box (may be `inf`).
    pub k: f64,
}

const ZERO: Interval = Interval { lo: 0.0, hi: 0.0 };

/// The jet of the constant 0 (placeholder for buffers).
impl Default for Jet {
    fn default() -> Jet {
        Jet::constant(0.0)
    }
}

impl Jet {
    /// A jet that knows nothing: every enclosure entire, no bound.
    pub fn unknown() -> Jet {
        Jet {
            v: Interval::entire(),
            g: [Interval::entire(); 3],
            k: f64::INFINITY,
        }
    }

    fn constant(v: f64) -> Jet {
        Jet {
            v: Interval::point(v),
            g: [ZERO; 3],
            k: 0.0,
        }
    }

    fn input(v: Interval, axis: usize) -> Jet {
        let mut g = [ZERO; 3];
        g[axis] = Interval::point(1.0);
        Jet { v, g, k: 1.0 }
    }

    /// The jet, or none but its value where that may be infinite: f
    /// overflowed (the squares inside `hypot` of operands above 1e154 are
    /// `inf`, and so is the result) or reaches a pole somewhere in the box,
    /// and no finite bound of the slope holds across that (the rules of
    /// the ops bound the real function, which does not overflow).
    fn finite_or_unbounded(self) -> Jet {
        if self.v.lo == f64::NEG_INFINITY || self.v.hi == f64::INFINITY {
            Jet::infinite(self.v)
        } else {
            self
        }
    }

    /// Keeps the better of the two gradient bounds.
    fn tighten(mut self) -> Jet {
        self.k = self.k.min(norm_max(&self.g));
        if self.k.is_nan() {
            self.k = f64::INFINITY;
        }
        self
    }

    fn scaled(self, v: Interval, slope: Interval, k: f64) -> Jet {
        Jet {
            v,
            g: [self.g[0].mul(slope), self.g[1].mul(slope), self.g[2].mul(slope)],
            k,
        }
        .tighten()
    }

    fn unary(self, op: UnaryOp) -> Jet {
        let a = self.v;
        let v = op.apply_interval(a);
        if self.k == 0.0 {
            return Jet {
                v,
                g: [ZERO; 3],
                k: 0.0,
            };
        }
        match op {
            UnaryOp::Neg => Jet {
                v,
                g: self.g.map(Interval::neg),
                k: self.k,
            },
            UnaryOp::Abs => {
                let g = if a.lo >= 0.0 {
                    self.g
                } else if a.hi <= 0.0 {
                    self.g.map(Interval::neg)
                } else {
                    self.g.map(|g| Interval::new(-g.mag(), g.mag()))
                };
                Jet { v, g, k: self.k }
            }
            UnaryOp::Square => self.scaled(v, a.scale(2.0), up(2.0 * a.mag() * self.k)),
            UnaryOp::Sqrt => {
                if a.lo.is_nan() || a.lo <= 0.0 {
                    return Jet::infinite(v);
                }
                let slope = Interval::point(0.5).div(v);
                self.scaled(v, slope, up(self.k / (2.0 * v.lo)))
            }
            UnaryOp::Exp => self.scaled(v, v, up(v.hi * self.k)),
            UnaryOp::Ln => {
                if a.lo.is_nan() || a.lo <= 0.0 {
                    return Jet::infinite(v);
                }
                let slope = Interval::point(1.0).div(a);
                self.scaled(v, slope, up(self.k / a.lo))
            }
            UnaryOp::Sin => {
                let c = a.cos();
                self.scaled(v, c, up(c.mag() * self.k))
            }
            UnaryOp::Tan => {
                if !v.is_finite() {
                    return Jet::infinite(v);
                }
                let slope = v.square().add(Interval::point(1.0));
                self.scaled(v, slope, up(slope.hi * self.k))
            }
            UnaryOp::Asin | UnaryOp::Acos => {
                // 1 / sqrt(1 - a^2), unbounded toward |a| = 1.
                let rest = Interval::point(1.0).sub(a.square());
                if a.is_nan() || rest.lo <= 0.0 {
                    return Jet::infinite(v);
                }
                let slope = Interval::point(1.0).div(rest.sqrt());
                let slope = if op == UnaryOp::Acos { slope.neg() } else { slope };
                self.scaled(v, slope, up(self.k / rest.lo.sqrt()))
            }
            UnaryOp::Atan => {
                let slope = Interval::point(1.0).div(a.square().add(Interval::point(1.0)));
                self.scaled(v, slope, up(self.k * slope.hi.min(1.0)))
            }
            UnaryOp::Floor | UnaryOp::Ceil | UnaryOp::Round | UnaryOp::Not => Jet::step(v),
            UnaryOp::Cos => {
                let s = a.sin().neg();
                self.scaled(v, s, up(s.mag() * self.k))
            }
        }
    }

    /// The jet of a step function whose values over the box are `v`: a
    /// constant where it takes one value, else no bound (it may jump inside).
    fn step(v: Interval) -> Jet {
        if v.lo == v.hi {
            Jet::constant(v.lo)
        } else {
            Jet::infinite(v)
        }
    }

    fn infinite(v: Interval) -> Jet {
        Jet {
            v,
            g: [Interval::entire(); 3],
            k: f64::INFINITY,
        }
    }

    fn binary(self, op: BinaryOp, b: Jet) -> Jet {
        let a = self;
        let v = op.apply_interval(a.v, b.v);
        if a.k == 0.0 && b.k == 0.0 {
            return Jet {
                v,
                g: [ZERO; 3],
                k: 0.0,
            };
        }
        let zip = |f: fn(Interval, Interval, &Jet, &Jet) -> Interval| -> [Interval; 3] {
            [
                f(a.g[0], b.g[0], &a, &b),
                f(a.g[1], b.g[1], &a, &b),
                f(a.g[2], b.g[2], &a, &b),
            ]
        };
        match op {
            BinaryOp::Add => Jet {
                v,
                g: zip(|x, y, _, _| x.add(y)),
                k: sum_bound(&a, &b),
            },
            BinaryOp::Sub => Jet {
                v,
                g: zip(|x, y, _, _| x.sub(y)),
                k: sum_bound(&a, &b),
            },
            BinaryOp::Mul => Jet {
                v,
                g: zip(|ga, gb, a, b| ga.mul(b.v).add(gb.mul(a.v))),
                k: up(b.v.mag() * a.k + a.v.mag() * b.k),
            },
            BinaryOp::Div => {
                if b.v.contains(0.0) {
                    return Jet::infinite(v);
                }
                let b2 = b.v.square();
                let m = b.v.mig();
                let quotient = |ga: Interval, gb: Interval| ga.mul(b.v).sub(gb.mul(a.v)).div(b2);
                Jet {
                    v,
                    g: [
                        quotient(a.g[0], b.g[0]),
                        quotient(a.g[1], b.g[1]),
                        quotient(a.g[2], b.g[2]),
                    ],
                    k: up(a.k / m + a.v.mag() * b.k / (m * m)),
                }
            }
            BinaryOp::Min | BinaryOp::Max => {
                let a_wins = if op == BinaryOp::Min {
                    a.v.hi < b.v.lo
                } else {
                    a.v.lo > b.v.hi
                };
                let b_wins = if op == BinaryOp::Min {
                    b.v.hi < a.v.lo
                } else {
                    b.v.lo > a.v.hi
                };
                if a_wins {
                    return Jet { v, ..a };
                }
                if b_wins {
                    return Jet { v, ..b };
                }
                Jet {
                    v,
                    g: zip(|x, y, _, _| x.hull(y)),
                    k: a.k.max(b.k),
                }
            }
            // Constant where `a - b` keeps one sign (or is 0 all over).
            BinaryOp::Compare => Jet::step(v),
            // Within one period of a constant divisor, `a` less a constant:
            // its slopes; anywhere else, no bound (a jump may lie inside).
            BinaryOp::Mod => {
                if b.k == 0.0 && a.v.rem_euclid_continuous(b.v) {
                    Jet { v, g: a.g, k: a.k }
                } else {
                    Jet::infinite(v)
                }
            }
            // Where `a` surely is or is not 0, the one operand chosen.
            BinaryOp::And | BinaryOp::Or => {
                let zero = a.v.lo == 0.0 && a.v.hi == 0.0;
                let nonzero = !a.v.contains(0.0) && !a.v.is_nan();
                match (op, zero, nonzero) {
                    (BinaryOp::And, true, _) | (BinaryOp::Or, _, true) => Jet { v, ..a },
                    (_, true, _) | (_, _, true) => Jet { v, ..b },
                    _ => Jet::infinite(v),
                }
            }
            // Where the box of (a, b) misses the origin and the cut, the
            // slopes are b / r^2 in a and -a / r^2 in b, and
            // |grad| <= |(grad a, grad b)| / r <= (k_a + k_b) / r_min.
            BinaryOp::Atan2 => {
                if !Interval::atan2_continuous(a.v, b.v) {
                    return Jet::infinite(v);
                }
                let r2 = a.v.square().add(b.v.square());
                let (sa, sb) = (b.v.div(r2), a.v.neg().div(r2));
                let g = [0, 1, 2].map(|i| a.g[i].mul(sa).add(b.g[i].mul(sb)));
                Jet {
                    v,
                    g,
                    k: up((a.k + b.k) / r2.lo.sqrt()),
                }
                .tighten()
            }
            // Slope 1 in `a` for a constant period (`-1` on odd pieces,
            // either sign where the box holds a face); no bound for a period
            // that varies.
            BinaryOp::Fold => {
                if b.k != 0.0 || b.v.lo != b.v.hi {
                    return Jet::infinite(v);
                }
                let slope = match a.v.fold_piece(b.v.lo.abs()) {
                    Some(j) if j.rem_euclid(2.0) == 0.0 => Interval::point(1.0),
                    Some(_) => Interval::point(-1.0),
                    None => Interval::new(-1.0, 1.0),
                };
                Jet {
                    v,
                    g: a.g.map(|g| g.mul(slope)),
                    k: a.k,
                }
            }
            BinaryOp::PolarX(n) | BinaryOp::PolarZ(n) => polar(op, n, a, b, v),
            BinaryOp::Hypot => {
                // |d hypot / dx_i| <= sqrt(da_i^2 + db_i^2) (Cauchy-Schwarz).
                let mut g = zip(|x, y, _, _| {
                    let m = norm_up([x.mag(), y.mag()]);
                    Interval::new(-m, m)
                });
                if v.lo > 0.0 {
                    let chain = |x: Interval, y: Interval| x.mul(a.v).add(y.mul(b.v)).div(v);
                    let exact = [chain(a.g[0], b.g[0]), chain(a.g[1], b.g[1]), chain(a.g[2], b.g[2])];
                    for i in 0..3 {
                        g[i] = Interval::new(g[i].lo.max(exact[i].lo), g[i].hi.min(exact[i].hi));
                    }
                }
                // The gradient is J^T u with |u| <= 1 for the 2-row Jacobian J of (a, b).
                let sigma = jacobian_norm(&[a, b]);
                // |a grad a + b grad b|^2 <= (a^2 + b^2) (max(ka, kb)^2 + |grad a . grad b|)
                // since 2|ab| <= a^2 + b^2: nested norms of orthogonal
                // arguments (length(p) = hypot(hypot(x, y), z)) stay 1-Lipschitz.
                // In units of kmax where its square may underflow or overflow.
                let kmax = a.k.max(b.k);
                let ortho = if SQUARES_SAFE.contains(&kmax) {
                    let dot = (0..3).fold(Interval::point(0.0), |acc, i| acc.add(a.g[i].mul(b.g[i])));
                    up((kmax * kmax + dot.mag()).sqrt())
                } else if kmax > 0.0 && kmax.is_finite() {
                    let unit = 1.0 / kmax;
                    let dot = (0..3).fold(Interval::point(0.0), |acc, i| {
                        acc.add(a.g[i].scale(unit).mul(b.g[i].scale(unit)))
                    });
                    up(kmax * up((1.0 + dot.mag()).sqrt()))
                } else {
                    kmax
                };
                Jet {
                    v,
                    g,
                    k: norm_up([a.k, b.k]).min(sigma).min(ortho),
                }
            }
        }
        .tighten()
    }

    fn blend(self, op: BlendOp, b: Jet, k: f64) -> Jet {
        let a = self;
        let v = op.apply_interval(a.v, b.v, k);
        // grad = s grad a + (1 - s) grad b with s = clamp(0.5 + d / 2k, 0, 1).
        let d = match op {
            BlendOp::SMin => b.v.sub(a.v),
            BlendOp::SMax => a.v.sub(b.v),
        };
        let s = Interval::point(0.5).add(d.div(Interval::point(2.0 * k)));
        let s = Interval::new(s.lo.clamp(0.0, 1.0), s.hi.clamp(0.0, 1.0));
        let t = Interval::point(1.0).sub(s);
        let t = Interval::new(t.lo.max(0.0), t.hi.min(1.0));
        Jet {
            v,
            g: [
                a.g[0].mul(s).add(b.g[0].mul(t)),
                a.g[1].mul(s).add(b.g[1].mul(t)),
                a.g[2].mul(s).add(b.g[2].mul(t)),
            ],
            k: a.k.max(b.k),
        }
        .tighten()
    }

    /// `h(u)` for a function `h` of the vector `u = (args)` with value
    /// enclosure `v`, gradient enclosure `gh` and gradient-norm bound `lh`
    /// over the box the args span.
    fn vector(v: Interval, gh: [Interval; 3], lh: f64, args: [Jet; 3]) -> Jet {
        let g = [0, 1, 2].map(|j| {
            gh[0]
                .mul(args[0].g[j])
                .add(gh[1].mul(args[1].g[j]))
                .add(gh[2].mul(args[2].g[j]))
        });
        let sigma = jacobian_norm(&args);
        Jet {
            v,
            g,
            k: up(lh * sigma),
        }
        .tighten()
    }
}

/// A bound of |grad (a +- b)|: the least of `k_a + k_b` and, by
/// `|ga +- gb|^2 = |ga|^2 + |gb|^2 +- 2 ga . gb`,
/// `sqrt(k_a^2 + k_b^2 + 2 |ga . gb|max)`: `k_a` and `k_b` in quadrature
/// where the gradients are orthogonal, as a radius and a height are
/// (`hypot(x, z) - y`, a cone's side).
fn sum_bound(a: &Jet, b: &Jet) -> f64 {
    let plain = up(a.k + b.k);
    if !(SQUARES_SAFE.contains(&a.k) && SQUARES_SAFE.contains(&b.k)) {
        return plain;
    }
    let dot = (0..3).fold(Interval::point(0.0), |acc, i| acc.add(a.g[i].mul(b.g[i])));
    let ortho = up(up(a.k * a.k + b.k * b.k + 2.0 * dot.mag()).sqrt());
    plain.min(ortho)
}

/// A coordinate of the dihedral fold of `(a, b)` for `n` copies. The fold
/// is a continuous piecewise isometry, so each coordinate is 1-Lipschitz in
/// `(a, b)`: `k <= sigma(J)` of the 2-row Jacobian of `(a, b)`. Its slopes
/// in `(a, b)` are a row of the turn by `-phi` (mirrored where `s = -1`):
/// exact within one sector, else the hull over the sectors' angles where
/// the box misses the origin, else `[-1, 1]`.
fn polar(op: BinaryOp, n: u8, a: Jet, b: Jet, v: Interval) -> Jet {
    let unit = Interval::new(-1.0, 1.0);
    let ((cos, sin), sides) = match Interval::polar_sector(a.v, b.v, n) {
        Some((phi, s)) => (Interval::polar_turn(phi), Interval::point(s)),
        None => {
            let phi = match Interval::polar_angle(a.v, b.v) {
                // Every sector index the box's angles round to (round is
                // monotone; the margin covers the rounding of `t / w`).
                Some(t) => {
                    let w = std::f64::consts::TAU / f64::from(n);
                    let k = Interval::new((t.lo / w - 1e-9).round(), (t.hi / w + 1e-9).round());
                    k.mul(Interval::point(w))
                }
                None => Interval::new(-std::f64::consts::PI, std::f64::consts::PI),
            };
            ((phi.cos(), phi.sin()), unit)
        }
    };
    Jet {
        v,
        g: fold_gradient(op, (cos, sin), sides, &a, &b),
        k: up(jacobian_norm(&[a, b])),
    }
    .tighten()
}

/// The gradient of the fold's output `op` (`polar_x` or `polar_z`) where
/// it turns `(a, b)` by `-phi` (`(cos, sin)` of `phi`), mirrored where
/// `sides` is `-1`: a row of that turn applied to the operands' gradients.
pub(super) fn fold_gradient(
    op: BinaryOp,
    (cos, sin): (Interval, Interval),
    sides: Interval,
    a: &Jet,
    b: &Jet,
) -> [Interval; 3] {
    let (sa, sb) = match op {
        BinaryOp::PolarX(_) => (cos, sin),
        _ => (sin.neg().mul(sides), cos.mul(sides)),
    };
    [0, 1, 2].map(|i| a.g[i].mul(sa).add(b.g[i].mul(sb)))
}

/// Upper bound of the spectral norm of the Jacobian of `u = (args)` (up to
/// three rows) over the box: the least of the Frobenius bound `sqrt(sum k_i^2)`,
/// `sigma(J_mid) + |J_rad|_F` (Weyl), which is exact for affine maps such as
/// the scalings and rotations that noise and blob arguments usually go through,
/// and `sqrt(|M|_1 |M|_inf)` (Schur's test) for `M` the entries' magnitudes,
/// exact where each row and column holds one entry: folds and mirrors of
/// separate axes (`repeat(p, ...)`), whose slopes are `[-1, 1]` across a face.
fn jacobian_norm(args: &[Jet]) -> f64 {
    let frob = norm_up(args.iter().map(|a| a.k));
    let mut mid = [[0.0; 3]; 3];
    let mut rad = [0.0; 9];
    let mut mag = [[0.0; 3]; 3];
    for (r, (row, arg)) in mid.iter_mut().zip(args).enumerate() {
        for (c, (m, g)) in row.iter_mut().zip(arg.g).enumerate() {
            if !g.is_finite() {
                return frob;
            }
            *m = g.mid();
            rad[3 * r + c] = (g.hi - *m).max(*m - g.lo);
            mag[r][c] = g.mag();
        }
    }
    let weyl = up(spectral_norm_bound(&mid) + norm_up(rad));
    let rows = mag.iter().map(|row| up(row.iter().sum())).fold(0.0, f64::max);
    let columns = (0..3)
        .map(|c| up(mag.iter().map(|row| row[c]).sum()))
        .fold(0.0, f64::max);
    // Roots first: the product of two tiny sums would underflow.
    let schur = up(up(rows.sqrt()) * up(columns.sqrt()));
    frob.min(weyl).min(schur).min(gram_bound(args))
}

/// `sigma(J)` from the Gram matrix `J J^T` of the rows `grad u_i`: its
/// largest eigenvalue is at most its largest absolute row sum (Gershgorin),
/// `max_i (k_i^2 + sum_j |grad u_i . grad u_j|max)`. Rows on separate
/// coordinates (a profile's radius and height, `hex_prism`'s outline and z)
/// are orthogonal: `sigma <= max k_i`.
fn gram_bound(args: &[Jet]) -> f64 {
    if !args.iter().all(|a| a.k == 0.0 || SQUARES_SAFE.contains(&a.k)) {
        return f64::INFINITY;
    }
    let dot = |a: &Jet, b: &Jet| {
        (0..3)
            .fold(Interval::point(0.0), |acc, i| acc.add(a.g[i].mul(b.g[i])))
            .mag()
    };
    let row = |i: usize| {
        let off: f64 = (0..args.len())
            .filter(|&j| j != i)
            .map(|j| dot(&args[i], &args[j]))
            .sum();
        up(args[i].k * args[i].k + off)
    };
    let most = (0..args.len()).map(row).fold(0.0, f64::max);
    up(up(most).sqrt())
}

/// Evaluates jets of a tape over boxes.
pub struct JetEval<'a> {
    tape: &'a Tape,
    regs: Vec<Jet>,
    centre: IntervalEval<'a>,
    /// f at the centres, as the renderer computes it.
    point: PointEval<'a>,
    /// Scratch of [`eval_centred_many`](Self::eval_centred_many).
    lanes: JetLanes,
    /// Whether the tape has polar folds ([`super::folds`]).
    folds: bool,
}

/// Scratch space of centred jets over many boxes at once, reusable across
/// calls and tapes (see [`JetLanes::eval_centred`]).
#[derive(Default)]
pub struct JetLanes {
    /// Registers of the jets, all lanes.
    jets: Vec<Jet>,
    /// Registers of the evaluations at the boxes' centres, all lanes.
    centres: Vec<Interval>,
    /// The boxes as intervals, and their centres.
    boxes: Vec<[Interval; 3]>,
    points: Vec<[Interval; 3]>,
    /// The values at the centres.
    values: Vec<Interval>,
    /// Registers, inputs and values of f computed at the centres as a point
    /// evaluator does (which the interval values there must hold).
    point_regs: Vec<f64>,
    point_inputs: Vec<[f64; 3]>,
    point_values: Vec<f64>,
    /// Registers of the runs that split boxes at polar folds' faces.
    fold_regs: Vec<Jet>,
}

impl JetLanes {
    /// [`JetEval::eval_centred`]'s jets of `tape` over the `n` boxes
    /// `box_of(i) = (lo, hi)` into `out[..n]`, the same bit for bit,
    /// computed op by op over all of them ([`run_lanes`]); allocates only
    /// to grow its scratch.
    pub fn eval_centred(
        &mut self,
        tape: &Tape,
        n: usize,
        box_of: impl Fn(usize) -> ([f64; 3], [f64; 3]),
        out: &mut [Jet],
    ) {
        self.boxes.clear();
        self.points.clear();
        for i in 0..n {
            let (lo, hi) = box_of(i);
            self.boxes.push([0, 1, 2].map(|a| Interval::new(lo[a], hi[a])));
            self.points
                .push([0, 1, 2].map(|a| Interval::point(0.5 * (lo[a] + hi[a]))));
        }
        run_lanes(tape, &mut self.jets, &self.boxes, &mut out[..n]);
        if super::folds::has_folds(tape) {
            for (jet, &inputs) in out.iter_mut().zip(&self.boxes) {
                super::folds::lower_at_folds(tape, &mut self.fold_regs, inputs, jet);
            }
        }
        self.values.clear();
        self.values.resize(n, Interval::point(0.0));
        run_lanes(tape, &mut self.centres, &self.points, &mut self.values);
        self.point_inputs.clear();
        self.point_inputs.extend(self.points.iter().map(|p| p.map(|c| c.lo)));
        self.point_values.clear();
        self.point_values.resize(n, 0.0);
        run_lanes(tape, &mut self.point_regs, &self.point_inputs, &mut self.point_values);
        for (i, (jet, v)) in out.iter_mut().zip(&self.values).enumerate() {
            let (lo, hi) = box_of(i);
            let v = defined_centre(*v, self.point_values[i]);
            *jet = centred(*jet, lo, hi, v, rounding_of(tape));
        }
    }
}

/// The result of one jet evaluation over a box.
#[derive(Clone, Copy, Debug)]
pub struct BoxBound {
    /// The output's jet.
    pub jet: Jet,
    /// Index of the first op whose bound was infinite, if any.
    pub culprit: Option<usize>,
}

impl TapeValue for Jet {
    type Input = Interval;
    fn constant(v: f64) -> Jet {
        Jet::constant(v)
    }
    fn input(v: Interval, axis: usize) -> Jet {
        Jet::input(v, axis)
    }
    /// Its range, with no slope in x, y or z: the rules that need an
    /// operand constant in the point (a period, a divisor) take its range.
    fn param(p: &TapeParam) -> Jet {
        Jet {
            v: Interval::new(p.low, p.high),
            g: [ZERO; 3],
            k: 0.0,
        }
    }
    fn unary(self, op: UnaryOp) -> Jet {
        Jet::unary(self, op).finite_or_unbounded()
    }
    fn binary(self, op: BinaryOp, b: Jet) -> Jet {
        Jet::binary(self, op, b).finite_or_unbounded()
    }
    /// Sums with and products by a constant in a third of the work of the
    /// general rules (which they equal with the constant's zero gradient,
    /// up to rounding: a product by a constant scales each enclosure once).
    fn binary_imm(self, op: BinaryOp, c: f64, imm_left: bool) -> Jet {
        let ci = Interval::point(c);
        let jet = match op {
            BinaryOp::Add => Jet {
                v: self.v.add(ci),
                ..self
            },
            BinaryOp::Sub if imm_left => Jet {
                v: ci.sub(self.v),
                g: self.g.map(Interval::neg),
                k: self.k,
            },
            BinaryOp::Sub => Jet {
                v: self.v.sub(ci),
                ..self
            },
            BinaryOp::Mul if self.k == 0.0 || c == 0.0 => self.binary(op, Jet::constant(c)),
            BinaryOp::Mul => Jet {
                v: self.v.mul(ci),
                g: self.g.map(|g| g.mul(ci)),
                k: up(self.k * c.abs()),
            }
            .tighten(),
            _ if imm_left => Jet::constant(c).binary(op, self),
            _ => self.binary(op, Jet::constant(c)),
        };
        jet.finite_or_unbounded()
    }
    fn blend(self, op: BlendOp, b: Jet, k: f64) -> Jet {
        Jet::blend(self, op, b, k).finite_or_unbounded()
    }
    fn noise(noise: &Noise, args: [Jet; 3]) -> Jet {
        let (l, h) = (args.map(|a| a.v.lo), args.map(|a| a.v.hi));
        Jet::vector(noise.range(l, h), noise.grad_range(l, h), NOISE_LIPSCHITZ, args).finite_or_unbounded()
    }
    fn blobs(set: &BlobSet, args: [Jet; 3]) -> Jet {
        let (l, h) = (args.map(|a| a.v.lo), args.map(|a| a.v.hi));
        let (v, g, k) = set.box_bounds(l, h);
        Jet::vector(v, g, k, args).finite_or_unbounded()
    }
    /// The box distance is 1-Lipschitz. Its partial along axis i has the
    /// sign of `v_i` and lies in [0, 1] in magnitude; it is 0 where the point
    /// is surely outside the box but inside the slab |v_i| < h_i.
    fn box_sdf(h: [f64; 3], args: [Jet; 3]) -> Jet {
        let v = args.map(|a| a.v);
        let q = [0, 1, 2].map(|i| v[i].abs().sub(Interval::point(h[i])));
        let outside = q.iter().any(|c| c.lo > 0.0);
        let gh = [0, 1, 2].map(|i| {
            let m = if outside && q[i].hi < 0.0 { 0.0 } else { 1.0 };
            if v[i].lo >= 0.0 {
                Interval::new(0.0, m)
            } else if v[i].hi <= 0.0 {
                Interval::new(-m, 0.0)
            } else {
                Interval::new(-m, m)
            }
        });
        Jet::vector(crate::eval::box_interval(h, v), gh, 1.0, args).finite_or_unbounded()
    }
}

impl<'a> JetEval<'a> {
    /// An evaluator for `tape`.
    pub fn new(tape: &'a Tape) -> Self {
        JetEval {
            tape,
            regs: Vec::new(),
            centre: IntervalEval::new(tape),
            point: PointEval::new(tape),
            lanes: JetLanes::default(),
            folds: super::folds::has_folds(tape),
        }
    }

    /// The jet of f over the box `[lo, hi]`; where the box crosses faces
    /// of polar folds, its slope bound is the largest over the sides.
    pub fn eval(&mut self, lo: [f64; 3], hi: [f64; 3]) -> BoxBound {
        self.eval_with_params(lo, hi, self.tape.params())
    }

    /// [`eval`](Self::eval) over the ranges of `params` (one for each of
    /// the tape's) instead of the tape's own: the bound search splits them.
    pub fn eval_with_params(&mut self, lo: [f64; 3], hi: [f64; 3], params: &[TapeParam]) -> BoxBound {
        let mut culprit = None;
        let inputs = [0, 1, 2].map(|i| Interval::new(lo[i], hi[i]));
        let mut inspect = |i, j: &Jet| {
            if culprit.is_none() && !j.k.is_finite() {
                culprit = Some(i);
            }
        };
        let jet = if self.folds {
            super::folds::eval(self.tape, &mut self.regs, inputs, params, &mut inspect)
        } else {
            run_with_params(self.tape, &mut self.regs, inputs, params, &mut inspect)
        };
        BoxBound { jet, culprit }
    }

    /// [`eval`](Self::eval) with the value enclosure narrowed by the mean
    /// value form `f(c) + g . (box - c)` about the box's centre `c` (one more
    /// interval evaluation, at `c`): for smooth f over small boxes it is far
    /// tighter than plain interval arithmetic, whose dependency problem (as in
    /// `x^4 - 5 x^2`) makes most boxes near a surface look as if they held it.
    /// Sound for Lipschitz f since `g` encloses its (Clarke) gradient.
    pub fn eval_centred(&mut self, lo: [f64; 3], hi: [f64; 3]) -> BoxBound {
        let mut b = self.eval(lo, hi);
        let c = [0, 1, 2].map(|i| 0.5 * (lo[i] + hi[i]));
        let at_centre = defined_centre(self.centre.eval(c, c), self.point.eval(c));
        b.jet = centred(b.jet, lo, hi, at_centre, rounding_of(self.tape));
        b
    }

    /// [`eval_centred`](Self::eval_centred)'s jets over many boxes
    /// (`boxes[i] = (lo, hi)`), the same bit for bit, computed op by op over
    /// all of them ([`run_lanes`], as the renderer's grids of local bounds
    /// do through [`JetLanes::eval_centred`]: about 8 % faster than one box
    /// at a time, clebsch_cubic at 64^3 cells).
    pub fn eval_centred_many(&mut self, boxes: &[([f64; 3], [f64; 3])], out: &mut [Jet]) {
        self.lanes.eval_centred(self.tape, boxes.len(), |i| boxes[i], out);
    }
}

/// The enclosure `interval` of f at a box's centre, where f computed there
/// as the renderer computes it is `point`; NaN (no narrowing) where that
/// is undefined or outside the enclosure. The mean value form needs the
/// value of the function whose slopes the jet bounds: where the jet
/// dropped a branch that is undefined at the centre (`max(a, min(sqrt(y),
/// b))` with `a` above the root all over the box), f is undefined there,
/// and interval arithmetic, whose ops treat an undefined operand in more
/// than one way (a NaN end is ignored by a `min` of two ends), could give
/// a number for it that is neither.
fn defined_centre(interval: Interval, point: f64) -> Interval {
    if point.is_nan() || !interval.contains(point) {
        return Interval::new(f64::NAN, f64::NAN);
    }
    interval
}

/// `jet` over the box `[lo, hi]` with its value enclosure narrowed by the
/// mean value form about the box's centre, where f is enclosed by `at_centre`.
///
/// The form encloses f as the real function the ops define; f computed in
/// floating point at a point of the box may lie a few roundings away, which
/// a form as narrow as a point (`(y - 0.1) - y`, zero gradient) would not
/// hold. So it is widened by `rounding` (about an epsilon per op) times the
/// magnitude of the plain enclosure, the scale of the values rounded.
fn centred(mut jet: Jet, lo: [f64; 3], hi: [f64; 3], at_centre: Interval, rounding: f64) -> Jet {
    let mut v = at_centre;
    for i in 0..3 {
        let c = 0.5 * (lo[i] + hi[i]);
        let offset = Interval::new(lo[i], hi[i]).sub(Interval::point(c));
        v = v.add(jet.g[i].mul(offset));
    }
    let scale = jet.v.lo.abs().max(jet.v.hi.abs());
    if scale.is_finite() {
        let slack = rounding * scale;
        v = v.add(Interval::new(-slack, slack));
    }
    if !v.is_nan() && !jet.v.is_nan() {
        let (lo, hi) = (jet.v.lo.max(v.lo), jet.v.hi.min(v.hi));
        if lo <= hi {
            jet.v = Interval::new(lo, hi);
        }
    }
    jet
}

/// The relative rounding [`centred`] allows for a tape: two epsilons per op.
fn rounding_of(tape: &Tape) -> f64 {
    2.0 * f64::EPSILON * tape.len().max(1) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tiny_and_huge_gradients_keep_their_bounds() {
        // Norms square their terms: below 1e-154 the squares underflowed and
        // the bound of `1e-170 x` was 0, above 1e154 they overflowed.
        for scale in [1e-170, 1e-200, 1.0, 1e160] {
            for (src, grad) in [
                (format!("surface {scale:e} * x;"), scale),
                (format!("surface {scale:e} * hypot(x, y);"), scale),
                (format!("surface {scale:e} * length(rotate_y(p, 30));"), scale),
                (format!("surface hypot({scale:e} * x, {scale:e} * z);"), scale),
            ] {
                let s = crate::compile::compile_source(&src).unwrap();
                let k = JetEval::new(&s.tape).eval([0.5, 0.5, 0.5], [1.0, 1.0, 1.0]).jet.k;
                if src.starts_with("surface hypot") && scale > 1e154 {
                    // Its squares overflow: f is inf over the box, no bound holds.
                    assert!(k.is_infinite(), "{src}: {k}");
                } else {
                    assert!(k >= grad && k <= 2.0 * grad, "{src}: {k}");
                }
            }
        }
        let scaled = |m: f64| [[m, 0.0, 0.0], [0.0, 2.0 * m, 0.0], [0.0, 0.0, m]];
        for m in [1e-170, 1e160] {
            let s = spectral_norm_bound(&scaled(m));
            assert!(s >= 2.0 * m && s <= 2.0 * m * (1.0 + 1e-6), "{m}: {s}");
        }
    }
}
