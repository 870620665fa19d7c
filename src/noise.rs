//! Seedable 3D gradient noise with an analytic gradient and proven bounds.
//!
//! # Definition
//!
//! Perlin's "improved noise": the integer lattice `Z^3` carries pseudo-random
//! gradients, hashed from the lattice point (modulo 256) by a permutation of
//! `0..256` that the seed shuffles. Every gradient is one of the twelve edge
//! midpoints `S = {(±1, ±1, 0), (±1, 0, ±1), (0, ±1, ±1)}` of the cube, times the
//! constant [`SCALE`]. In the cell with lowest corner `k`, with local
//! coordinates `t = p - k` in `[0, 1]^3`, the noise is
//!
//! ```text
//! n(p) = SCALE * phi_G(t),   phi_G(t) = sum_c w_c(t) g_c . (t - c),
//! ```
//!
//! over the 8 corners `c` of `{0, 1}^3` with gradients `G = (g_c)` in `S^8`, and
//! `w_c(t) = prod_i beta(c_i, t_i)`, `beta(1, t) = s(t)`, `beta(0, t) = 1 - s(t)`,
//! `s(t) = 6t^5 - 15t^4 + 10t^3` the quintic fade. The gradient is the exact
//! derivative `d phi_G / d t_j = sum_c (d w_c / d t_j) g_c . (t - c) + w_c g_{c,j}`
//! ([`Noise::value_grad`]).
//!
//! # Smoothness
//!
//! Inside a cell `n` is a polynomial. `s(0) = 0`, `s(1) = 1` and `s'` and `s''`
//! vanish at 0 and 1. On the face `t_x = 1` of a cell (the face `t_x = 0` of its
//! neighbour) the weights of the corners with `c_x = 0` vanish on both sides,
//! the remaining four corners are the same lattice points with the same hashed
//! gradients and the same offsets `p - corner`, so the two polynomials agree on
//! the face; their normal derivatives agree too, because every `d w_c / d t_x`
//! carries the factor `s'(t_x)`, which is 0 there, leaving
//! `sum_c w_c g_{c,x}` over the shared corners; tangential derivatives agree
//! because the values agree on the face. (The same holds one order higher with
//! `s''`, so `n` is even C2.) Hence `n` is C1 on `R^3` and, integrating along a
//! segment, `|n(p) - n(q)| <= sup |grad n| |p - q|`: [`NOISE_LIPSCHITZ`] is a
//! Lipschitz constant of `n` on the whole space.
//!
//! # The bounds
//!
//! Every cell of every seed is an instance of `phi_G` for some `G` in `S^8`, so
//! it suffices to bound `phi_G` over `t` in `[0, 1]^3` and all `12^8`
//! configurations `G`. These suprema do not depend on the seed.
//!
//! *Separation.* `w_c >= 0` and `phi_G` is linear in each `g_c`, so
//! `max_G phi_G(t) = sum_c w_c(t) h(t - c)` with `h(v) = max_{g in S} g . v`,
//! the sum of the two largest `|v_i|`; `S = -S` makes `min_G = -max_G`. For a
//! direction `e`, `e . grad phi_G(t) = sum_c g_c . v_c` with
//! `v_c = w_c e + (grad w_c . e)(t - c)`, so
//! `max_G e . grad phi_G(t) = F(t, e) = sum_c h(v_c(t, e))`, and
//! `max_G |grad phi_G(t)| = max_{|e| = 1} F(t, e)`; the partial bound is `e`
//! a coordinate axis.
//!
//! *Symmetry.* The 48 symmetries of the cube about the cell centre
//! (`t_i -> 1 - t_i` with `g_i -> -g_i`, using `s(1 - t) = 1 - s(t)`, and the
//! coordinate permutations) map configurations to configurations, `S` being
//! invariant. So `t` is restricted to `[0, 1/2]^3`, and then `e` (with
//! `F(t, -e) = F(t, e)`) to `|e_0| <= |e_1| <= e_2`; for the value to
//! `t_0 <= t_1 <= t_2 <= 1/2`, for the `x` partial to `t` in `[0, 1/2]^3` with
//! `t_1 <= t_2`.
//!
//! *Directions.* `F(t, .)` is convex and positively homogeneous (a sum of
//! maxima of linear forms). For a square patch of the face `e_2 = 1` with
//! corners `c_k` and midpoint `m`, every unit `u` in the patch's cone is
//! `u = sum_k lambda_k c_k / (c_k . m)` with `lambda_k >= 0` and
//! `sum_k lambda_k = u . m <= |m|`, so
//! `F(t, u) <= |m| max_k F(t, c_k) / (c_k . m)`: four point directions bound a
//! patch, with a loss quadratic in its size.
//!
//! *Boxes of `t`.* Over a box, with outward-rounded [`Interval`] arithmetic,
//! take the smaller of (a) the natural bound `sum_c sup h(box of v_c)` and (b) a
//! first-order model: for each corner the gradients `g` that can maximise
//! `g . v_c` somewhere in the box (a superset, from signs and magnitudes), each
//! with the polynomial `g . v_c(t) <= g . v_c(mid) + grad_t(g . v_c)(box) . (t - mid)`
//! (mean-value theorem; the gradient enclosure uses the second derivatives of
//! the weights). The sum over corners of the maximum over candidates is convex
//! in `t - mid`, so its maximum over the box is at one of its 8 vertices.
//!
//! *Branch and bound.* The tests `value_bound_is_proven`,
//! `partial_bound_is_proven` and `lipschitz_bound_is_proven` bisect boxes (and
//! patches) until every bound is at most the target, and fail otherwise. They
//! establish, in raw units (`SCALE = 1`):
//!
//! | quantity | proven upper bound | attained by a configuration |
//! | --- | --- | --- |
//! | `sup abs(phi_G)` | [`RAW_VALUE_BOUND`] `= 1.0364` | `1.036353` near `t = (0.355, 0.482, 0.5)` |
//! | `sup abs(d phi_G / d t_j)` | [`RAW_GRAD_BOUND`] `= 3.752` | `3.75` at the cell centre |
//! | `sup abs(grad phi_G)` | [`RAW_GRAD_BOUND`] `= 3.752` | `3.75` at the cell centre, along an axis |
//!
//! The attained values are checked by `bounds_are_attained` (at the centre,
//! `w_c = 1/8`, `|d w_c / d t_x| = 15/32` and each corner gives `15/32`, so
//! `8 * 15/32 = 3.75`). With `SCALE = 0.9648` the public constants are
//! `NOISE_MAX = 1 >= 0.9648 * 1.0364`, `NOISE_LIPSCHITZ = NOISE_PARTIAL_MAX =
//! 3.62 >= 0.9648 * 3.752`, checked with outward rounding by
//! `public_constants_cover_the_raw_bounds`. Over all configurations the true
//! suprema are therefore within `[0.99987, 1]` for `|n|` and
//! `[3.6180, 3.62]` for `|grad n|` and each `|d n / d x_i|`: the constants
//! exceed them by at most 0.02% and 0.06%.
//!
//! *Floating point.* The constants bound the exact function. [`Noise::value`]
//! and [`Noise::value_grad`] evaluate it with exact local coordinates (up to
//! one rounding for tiny negative inputs) and, per corner, a handful of
//! roundings of relative size `2^-53` on quantities below 4: an error below
//! `1e-13`. The margins above keep the computed values within the same bounds,
//! and the enclosures of [`Noise::range`] and [`Noise::grad_range`] are widened
//! by `FLOAT_SLACK = 1e-12` so that they hold the computed values as well
//! as the exact ones.

use crate::interval::Interval;

/// The twelve lattice gradients: the edge midpoints of the cube `[-1, 1]^3`.
const GRADIENTS: [[f64; 3]; 12] = [
    [1.0, 1.0, 0.0],
    [-1.0, 1.0, 0.0],
    [1.0, -1.0, 0.0],
    [-1.0, -1.0, 0.0],
    [1.0, 0.0, 1.0],
    [-1.0, 0.0, 1.0],
    [1.0, 0.0, -1.0],
    [-1.0, 0.0, -1.0],
    [0.0, 1.0, 1.0],
    [0.0, -1.0, 1.0],
    [0.0, 1.0, -1.0],
    [0.0, -1.0, -1.0],
];

/// Factor from the raw Perlin sum `phi_G` to the noise value (see the module doc).
pub const SCALE: f64 = 0.9648;

/// Proven bound of `|phi_G|` over all configurations (raw units, `SCALE = 1`).
pub const RAW_VALUE_BOUND: f64 = 1.0364;

/// Proven bound of `|grad phi_G|`, and so of each `|d phi_G / d t_j|`, over all
/// configurations (raw units).
pub const RAW_GRAD_BOUND: f64 = 3.752;

/// Proven sup over R^3 of |grad noise| (Euclidean), for every seed:
/// at least `SCALE * RAW_GRAD_BOUND`, and at most 0.06% above the supremum over
/// all gradient configurations (`3.75 * SCALE`, attained at a cell centre).
pub const NOISE_LIPSCHITZ: f64 = 3.62;

/// Proven sup of |noise|, for every seed: at least `SCALE * RAW_VALUE_BOUND`,
/// and at most 0.02% above the supremum over all gradient configurations.
pub const NOISE_MAX: f64 = 1.0;

/// Proven sup of |d noise / d x_i| for each single component, every seed. The
/// largest gradients point along an axis, so this equals [`NOISE_LIPSCHITZ`].
pub const NOISE_PARTIAL_MAX: f64 = 3.62;

/// Seedable 3D gradient noise with an analytic gradient.
///
/// The lattice point `(x, y, z)` (each modulo 256) gets the gradient
/// `SCALE * GRADIENTS[h % 12]` with `h = P[(P[(P[x] + y) % 256] + z) % 256]`
/// for the seed's permutation `P`; the noise has period 256 along each axis,
/// is 0 at lattice points, and stays within `[-NOISE_MAX, NOISE_MAX]`.
#[derive(Clone, Debug)]
pub struct Noise {
    /// A permutation of `0..256`, the lattice hash.
    perm: [u8; 256],
    /// `grad[h]` is the (scaled) gradient of a lattice point whose hash is `h`.
    grad: [[f64; 3]; 256],
}

/// One step of the SplitMix64 generator.
fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The quintic fade `6t^5 - 15t^4 + 10t^3`.
#[inline(always)]
fn fade(t: f64) -> f64 {
    t * t * t * (t * (t * 6.0 - 15.0) + 10.0)
}

/// Derivative of the fade, `30 t^2 (1 - t)^2`.
#[inline(always)]
fn dfade(t: f64) -> f64 {
    let q = t * (1.0 - t);
    30.0 * q * q
}

/// `a + s (b - a)`.
#[inline(always)]
fn lerp(s: f64, a: f64, b: f64) -> f64 {
    a + s * (b - a)
}

/// The lattice cell of `x` modulo 256 and the local coordinate `x - floor(x)`.
///
/// The floor is a truncation corrected downwards (baseline x86-64 has no
/// rounding instruction, and `f64::floor` is a libm call), exact for
/// `|x| < 2^63`; floats of magnitude `2^52` or more are integers, with local
/// coordinate 0 (infinities too). NaN gives NaN.
#[inline(always)]
fn split(x: f64) -> (usize, f64) {
    let i = x as i64;
    let i = i.wrapping_sub(((i as f64) > x) as i64);
    let t = if x.abs() >= 4_503_599_627_370_496.0 {
        0.0
    } else {
        x - i as f64
    };
    ((i & 255) as usize, t)
}

/// A lattice index reduced modulo the hash period 256.
#[inline(always)]
fn wrap(cell: f64) -> usize {
    (cell as i64 & 255) as usize
}

/// `phi_G(t)` and its gradient for the corner gradients `g` (corner `c` at
/// offset `(c & 1, (c >> 1) & 1, (c >> 2) & 1)`) at local coordinates `t`.
fn cell_value_grad(g: &[[f64; 3]; 8], t: [f64; 3]) -> (f64, [f64; 3]) {
    // beta[i][b]: weight along axis i of a corner with offset bit b; dbeta its derivative.
    let beta: [[f64; 2]; 3] = std::array::from_fn(|i| {
        let s = fade(t[i]);
        [1.0 - s, s]
    });
    let dbeta: [[f64; 2]; 3] = std::array::from_fn(|i| {
        let d = dfade(t[i]);
        [-d, d]
    });
    let mut v = 0.0;
    let mut dv = [0.0; 3];
    for (c, gc) in g.iter().enumerate() {
        let b = [c & 1, (c >> 1) & 1, (c >> 2) & 1];
        let d: [f64; 3] = std::array::from_fn(|i| t[i] - b[i] as f64);
        let a = gc[0] * d[0] + gc[1] * d[1] + gc[2] * d[2];
        let (bx, by, bz) = (beta[0][b[0]], beta[1][b[1]], beta[2][b[2]]);
        let w = bx * by * bz;
        let dw = [
            dbeta[0][b[0]] * by * bz,
            bx * dbeta[1][b[1]] * bz,
            bx * by * dbeta[2][b[2]],
        ];
        v += w * a;
        for j in 0..3 {
            dv[j] += dw[j] * a + w * gc[j];
        }
    }
    (v, dv)
}

impl Default for Noise {
    /// The noise of seed 0.
    fn default() -> Self {
        Noise::new(0)
    }
}

impl Noise {
    /// Noise with this seed.
    pub fn new(seed: u64) -> Self {
        let mut perm = [0u8; 256];
        for (i, p) in perm.iter_mut().enumerate() {
            *p = i as u8;
        }
        let mut state = seed;
        for i in (1..256usize).rev() {
            let j = (splitmix64(&mut state) % (i as u64 + 1)) as usize;
            perm.swap(i, j);
        }
        let mut grad = [[0.0; 3]; 256];
        for (h, g) in grad.iter_mut().enumerate() {
            *g = GRADIENTS[h % 12].map(|v| v * SCALE);
        }
        Noise { perm, grad }
    }

    /// Hash of the lattice point `(x, y, z)` (each already reduced modulo 256).
    #[inline(always)]
    fn hash(&self, x: usize, y: usize, z: usize) -> usize {
        let a = self.perm[x] as usize;
        let b = self.perm[(a + y) & 255] as usize;
        self.perm[(b + z) & 255] as usize
    }

    /// Scaled gradients of the 8 corners of a cell; corner `c` has offset
    /// `(c & 1, (c >> 1) & 1, (c >> 2) & 1)` from the cell's lowest corner.
    fn corner_gradients(&self, cell: [usize; 3]) -> [[f64; 3]; 8] {
        std::array::from_fn(|c| {
            let x = (cell[0] + (c & 1)) & 255;
            let y = (cell[1] + ((c >> 1) & 1)) & 255;
            let z = (cell[2] + ((c >> 2) & 1)) & 255;
            self.grad[self.hash(x, y, z)]
        })
    }

    /// Value at p.
    #[inline(always)]
    pub fn value(&self, p: [f64; 3]) -> f64 {
        let (x0, tx) = split(p[0]);
        let (y0, ty) = split(p[1]);
        let (z0, tz) = split(p[2]);
        let (x1, y1, z1) = ((x0 + 1) & 255, (y0 + 1) & 255, (z0 + 1) & 255);
        let perm = &self.perm;
        let a0 = perm[x0] as usize;
        let a1 = perm[x1] as usize;
        let b00 = perm[(a0 + y0) & 255] as usize;
        let b10 = perm[(a1 + y0) & 255] as usize;
        let b01 = perm[(a0 + y1) & 255] as usize;
        let b11 = perm[(a1 + y1) & 255] as usize;
        let (ux, uy, uz) = (tx - 1.0, ty - 1.0, tz - 1.0);
        let dot = |b: usize, z: usize, x: f64, y: f64, w: f64| {
            let g = &self.grad[perm[(b + z) & 255] as usize];
            g[0] * x + g[1] * y + g[2] * w
        };
        let n000 = dot(b00, z0, tx, ty, tz);
        let n100 = dot(b10, z0, ux, ty, tz);
        let n010 = dot(b01, z0, tx, uy, tz);
        let n110 = dot(b11, z0, ux, uy, tz);
        let n001 = dot(b00, z1, tx, ty, uz);
        let n101 = dot(b10, z1, ux, ty, uz);
        let n011 = dot(b01, z1, tx, uy, uz);
        let n111 = dot(b11, z1, ux, uy, uz);
        let (sx, sy, sz) = (fade(tx), fade(ty), fade(tz));
        let y0v = lerp(sy, lerp(sx, n000, n100), lerp(sx, n010, n110));
        let y1v = lerp(sy, lerp(sx, n001, n101), lerp(sx, n011, n111));
        lerp(sz, y0v, y1v)
    }

    /// Value and analytic gradient at p.
    pub fn value_grad(&self, p: [f64; 3]) -> (f64, [f64; 3]) {
        let parts: [(usize, f64); 3] = std::array::from_fn(|i| split(p[i]));
        let g = self.corner_gradients(parts.map(|(k, _)| k));
        cell_value_grad(&g, parts.map(|(_, t)| t))
    }

    /// Batch: `out[i] = value([xs[i], ys[i], zs[i]])`.
    ///
    /// Panics when the four slices do not have the same length.
    pub fn eval_batch(&self, xs: &[f64], ys: &[f64], zs: &[f64], out: &mut [f64]) {
        let n = out.len();
        assert!(
            xs.len() == n && ys.len() == n && zs.len() == n,
            "eval_batch: slices of different lengths"
        );
        for (((o, &x), &y), &z) in out.iter_mut().zip(xs).zip(ys).zip(zs) {
            *o = self.value([x, y, z]);
        }
    }
}

/// Largest coordinate magnitude for which [`Noise::range`] and [`Noise::grad_range`]
/// look at the lattice; beyond it they return the global bounds.
const BIG: f64 = 1.0e12;

/// Absolute slack added to the enclosures so that they also hold the values
/// computed by [`Noise::value`] and [`Noise::value_grad`] in floating point.
const FLOAT_SLACK: f64 = 1.0e-12;

/// Enclosure of [`fade`] over `t`, which must lie in `[0, 1]` (fade is increasing).
fn fade_iv(t: Interval) -> Interval {
    let at = |x: f64| {
        let x = Interval::point(x);
        let inner = x.mul(x.scale(6.0).sub(Interval::point(15.0)));
        x.mul(x).mul(x).mul(inner.add(Interval::point(10.0)))
    };
    Interval::new(at(t.lo).lo.max(0.0), at(t.hi).hi.min(1.0))
}

/// Enclosure of [`dfade`] over `t`, which must lie in `[0, 1]`:
/// `30 q^2` with `q = t (1 - t)`, which increases up to `1/2` and decreases after.
fn dfade_iv(t: Interval) -> Interval {
    let q = |x: f64| {
        let x = Interval::point(x);
        x.mul(Interval::point(1.0).sub(x))
    };
    let (qa, qb) = (q(t.lo), q(t.hi));
    let lo = qa.lo.min(qb.lo).max(0.0);
    let hi = if t.lo <= 0.5 && 0.5 <= t.hi {
        0.25
    } else {
        qa.hi.max(qb.hi)
    };
    Interval::new(lo, hi).square().scale(30.0)
}

/// The intersection of two enclosures of the same set.
fn meet(a: Interval, b: Interval) -> Interval {
    Interval::new(a.lo.max(b.lo), a.hi.min(b.hi))
}

/// `a` widened by [`FLOAT_SLACK`] on each side.
fn pad(a: Interval) -> Interval {
    a.add(Interval::new(-FLOAT_SLACK, FLOAT_SLACK))
}

/// Enclosures, over a box `t` of local coordinates inside the unit cell, of
/// the fade weights of the 8 corners, their gradients, and the offsets `t - c`.
struct CellWeights {
    /// `w[c]`: the weight `beta_x beta_y beta_z` of corner `c`.
    w: [Interval; 8],
    /// `dw[c][j]`: the derivative of `w[c]` along axis `j`.
    dw: [[Interval; 3]; 8],
    /// `d[c][j] = t_j - c_j`.
    d: [[Interval; 3]; 8],
}

impl CellWeights {
    /// The enclosures over `t` (each component inside `[0, 1]`).
    fn new(t: [Interval; 3]) -> Self {
        let one = Interval::point(1.0);
        let beta: [[Interval; 2]; 3] = std::array::from_fn(|i| {
            let s = fade_iv(t[i]);
            let r = one.sub(s);
            [Interval::new(r.lo.max(0.0), r.hi.min(1.0)), s]
        });
        let dbeta: [[Interval; 2]; 3] = std::array::from_fn(|i| {
            let d = dfade_iv(t[i]);
            [d.neg(), d]
        });
        let off: [[Interval; 2]; 3] = std::array::from_fn(|i| [t[i], t[i].sub(one)]);
        let bits = |c: usize| [c & 1, (c >> 1) & 1, (c >> 2) & 1];
        CellWeights {
            w: std::array::from_fn(|c| {
                let b = bits(c);
                beta[0][b[0]].mul(beta[1][b[1]]).mul(beta[2][b[2]])
            }),
            dw: std::array::from_fn(|c| {
                let b = bits(c);
                let (bx, by, bz) = (beta[0][b[0]], beta[1][b[1]], beta[2][b[2]]);
                [
                    dbeta[0][b[0]].mul(by).mul(bz),
                    bx.mul(dbeta[1][b[1]]).mul(bz),
                    bx.mul(by).mul(dbeta[2][b[2]]),
                ]
            }),
            d: std::array::from_fn(|c| {
                let b = bits(c);
                [off[0][b[0]], off[1][b[1]], off[2][b[2]]]
            }),
        }
    }
}

/// The lattice cells (reduced modulo 256) that `[lo, hi]` meets along one
/// axis, at most two, with the range of the local coordinate in each; `None`
/// when the interval is not finite, too far out, or meets more than two cells.
fn axis_cells(lo: f64, hi: f64) -> Option<([(usize, Interval); 2], usize)> {
    if !(lo <= hi && lo >= -BIG && hi <= BIG) {
        return None;
    }
    let (k0, k1) = (lo.floor(), hi.floor());
    if k1 - k0 > 1.0 {
        return None;
    }
    let local = |k: f64| {
        let t = Interval::point(lo)
            .sub(Interval::point(k))
            .hull(Interval::point(hi).sub(Interval::point(k)));
        (wrap(k), Interval::new(t.lo.max(0.0), t.hi.min(1.0)))
    };
    let first = local(k0);
    Some(if k1 > k0 {
        ([first, local(k1)], 2)
    } else {
        ([first, first], 1)
    })
}

impl Noise {
    /// Enclosures of the value and the gradient over the part of `cell` whose
    /// local coordinates lie in `t`.
    fn cell_enclosure(&self, cell: [usize; 3], t: [Interval; 3]) -> (Interval, [Interval; 3]) {
        let cw = CellWeights::new(t);
        let g = self.corner_gradients(cell);
        let mut v = Interval::point(0.0);
        let mut dv = [Interval::point(0.0); 3];
        for (c, gc) in g.iter().enumerate() {
            let d = &cw.d[c];
            let a = d[0].scale(gc[0]).add(d[1].scale(gc[1])).add(d[2].scale(gc[2]));
            v = v.add(cw.w[c].mul(a));
            for (j, dvj) in dv.iter_mut().enumerate() {
                *dvj = dvj.add(cw.dw[c][j].mul(a)).add(cw.w[c].scale(gc[j]));
            }
        }
        (v, dv)
    }

    /// Enclosures of the value and the gradient over the box `[lo, hi]`, the
    /// hull over the (at most 8) cells it meets; `None` when it meets more.
    fn box_enclosure(&self, lo: [f64; 3], hi: [f64; 3]) -> Option<(Interval, [Interval; 3])> {
        let (cx, nx) = axis_cells(lo[0], hi[0])?;
        let (cy, ny) = axis_cells(lo[1], hi[1])?;
        let (cz, nz) = axis_cells(lo[2], hi[2])?;
        let mut out: Option<(Interval, [Interval; 3])> = None;
        for &(x, tx) in &cx[..nx] {
            for &(y, ty) in &cy[..ny] {
                for &(z, tz) in &cz[..nz] {
                    let (v, g) = self.cell_enclosure([x, y, z], [tx, ty, tz]);
                    out = Some(match out {
                        None => (v, g),
                        Some((ov, og)) => (ov.hull(v), std::array::from_fn(|j| og[j].hull(g[j]))),
                    });
                }
            }
        }
        out
    }

    /// Sound enclosure of the values over the box `[lo, hi]`.
    ///
    /// The intersection of the global range `[-NOISE_MAX, NOISE_MAX]`, the
    /// Lipschitz bound around the box's centre, and, when the box meets at
    /// most two lattice cells per axis, the interval evaluation of the cell
    /// polynomials and the mean-value form with [`Noise::grad_range`]-style
    /// gradient enclosures. It also holds the floating-point results of
    /// [`Noise::value`] at the box's points.
    pub fn range(&self, lo: [f64; 3], hi: [f64; 3]) -> Interval {
        let global = Interval::new(-NOISE_MAX, NOISE_MAX);
        if !(0..3).all(|i| lo[i] <= hi[i] && lo[i] >= -BIG && hi[i] <= BIG) {
            return global;
        }
        let c: [f64; 3] = std::array::from_fn(|i| (0.5 * lo[i] + 0.5 * hi[i]).clamp(lo[i], hi[i]));
        let Some((vc, _)) = self.box_enclosure(c, c) else {
            return global;
        };
        let off: [Interval; 3] = std::array::from_fn(|i| {
            let p = Interval::point(c[i]);
            Interval::point(lo[i]).sub(p).hull(Interval::point(hi[i]).sub(p))
        });
        let r2 = off
            .iter()
            .fold(Interval::point(0.0), |s, o| s.add(Interval::point(o.mag()).square()));
        let r = r2.sqrt().hi;
        let lip = Interval::new(-r, r).scale(NOISE_LIPSCHITZ);
        let mut out = meet(global, vc.add(lip));
        if let Some((v, g)) = self.box_enclosure(lo, hi) {
            let gmax = Interval::new(-NOISE_PARTIAL_MAX, NOISE_PARTIAL_MAX);
            let mv = (0..3).fold(vc, |s, i| s.add(meet(g[i], gmax).mul(off[i])));
            out = meet(meet(out, v), mv);
        }
        meet(pad(out), global)
    }

    /// Sound enclosure of each gradient component over the box `[lo, hi]`.
    ///
    /// When the box meets at most two lattice cells per axis, the hull of the
    /// interval evaluations of the analytic gradient of each cell polynomial,
    /// intersected with `[-NOISE_PARTIAL_MAX, NOISE_PARTIAL_MAX]`; that
    /// interval otherwise. It also holds the floating-point gradients of
    /// [`Noise::value_grad`] at the box's points.
    pub fn grad_range(&self, lo: [f64; 3], hi: [f64; 3]) -> [Interval; 3] {
        let global = Interval::new(-NOISE_PARTIAL_MAX, NOISE_PARTIAL_MAX);
        match self.box_enclosure(lo, hi) {
            Some((_, g)) => g.map(|gi| meet(pad(gi), global)),
            None => [global; 3],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    // ----- the proofs of the constants -----

    /// A box of local coordinates.
    type TBox = [Interval; 3];

    /// Upper bound of `h(v) = max_{g in S} g . v` (the sum of the two largest
    /// `|v_i|`) over a box of vectors `v`.
    fn h_upper(v: &[Interval; 3]) -> f64 {
        let m = v.map(|x| x.mag());
        (m[0] + m[1])
            .next_up()
            .max((m[0] + m[2]).next_up())
            .max((m[1] + m[2]).next_up())
    }

    /// `g . v` for a vector `g` of point coefficients.
    fn dot_iv(g: [f64; 3], v: &[Interval; 3]) -> Interval {
        v[0].scale(g[0]).add(v[1].scale(g[1])).add(v[2].scale(g[2]))
    }

    /// Enclosure of the second derivative of the fade, `60 t (1 - t) (1 - 2t)`.
    fn d2fade_iv(t: Interval) -> Interval {
        let one = Interval::point(1.0);
        t.mul(one.sub(t)).mul(one.sub(t.scale(2.0))).scale(60.0)
    }

    /// What the bounds need of a box of local coordinates.
    struct Local {
        /// Weights, their gradients and offsets over the box.
        cw: CellWeights,
        /// `hess[c][j][k]`: second derivatives of the weight of corner `c` over the box.
        hess: [[[Interval; 3]; 3]; 8],
        /// Weights, their gradients and offsets at the box's midpoint.
        mid: CellWeights,
        /// `t - midpoint` over the box.
        off: [Interval; 3],
    }

    impl Local {
        fn new(t: &TBox) -> Self {
            let m = t.map(|i| Interval::point(i.mid()));
            let one = Interval::point(1.0);
            // f[l][order][bit]: derivative of that order of the weight factor along axis l.
            let f: [[[Interval; 2]; 3]; 3] = std::array::from_fn(|l| {
                let s = fade_iv(t[l]);
                let d = dfade_iv(t[l]);
                let dd = d2fade_iv(t[l]);
                [[one.sub(s), s], [d.neg(), d], [dd.neg(), dd]]
            });
            let mut hess = [[[one; 3]; 3]; 8];
            for (c, hc) in hess.iter_mut().enumerate() {
                let bits = [c & 1, (c >> 1) & 1, (c >> 2) & 1];
                for j in 0..3 {
                    for k in j..3 {
                        let mut p = one;
                        for l in 0..3 {
                            p = p.mul(f[l][(j == l) as usize + (k == l) as usize][bits[l]]);
                        }
                        hc[j][k] = p;
                        hc[k][j] = p;
                    }
                }
            }
            Local {
                cw: CellWeights::new(*t),
                hess,
                mid: CellWeights::new(m),
                off: std::array::from_fn(|j| t[j].sub(m[j])),
            }
        }
    }

    /// One linear upper model `alpha + beta . delta` (with `beta` an enclosure) of a
    /// corner's share over the box, `delta` being the offset from the box's midpoint.
    #[derive(Clone, Copy)]
    struct Model {
        alpha: f64,
        beta: [Interval; 3],
    }

    /// The models of the 8 corners (at most 12 each).
    struct Models {
        m: [[Model; 12]; 8],
        n: [usize; 8],
    }

    impl Models {
        fn new() -> Self {
            let z = Model {
                alpha: 0.0,
                beta: [Interval::point(0.0); 3],
            };
            Models {
                m: [[z; 12]; 8],
                n: [0; 8],
            }
        }

        /// Adds the models of corner `c` for every lattice gradient `g` that maximises
        /// `g . v` for some `v` of the box `vb` (a superset: `g`'s nonzero entries
        /// `g_i v_i` can be at least the smallest `|v_k|` on its zero entry `k`): the
        /// share is `g . v(t)` with `g . v(mid) <= sum_i g_i a_i` and
        /// `d/dt_l (g . v) in sum_i g_i p[i][l] + g_l x`.
        fn push(&mut self, c: usize, vb: &[Interval; 3], a: &[Interval; 3], p: &[[Interval; 3]; 3], x: Interval) {
            let signed = |s: f64, v: Interval| if s > 0.0 { v } else { v.neg() };
            for (i, j, k) in [(0, 1, 2), (0, 2, 1), (1, 2, 0)] {
                let floor = vb[k].mig();
                for (si, sj) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
                    if signed(si, vb[i]).hi < floor || signed(sj, vb[j]).hi < floor {
                        continue;
                    }
                    let mut beta = [Interval::point(0.0); 3];
                    for (l, b) in beta.iter_mut().enumerate() {
                        *b = signed(si, p[i][l]).add(signed(sj, p[j][l]));
                    }
                    beta[i] = beta[i].add(signed(si, x));
                    beta[j] = beta[j].add(signed(sj, x));
                    self.m[c][self.n[c]] = Model {
                        alpha: signed(si, a[i]).add(signed(sj, a[j])).hi,
                        beta,
                    };
                    self.n[c] += 1;
                }
            }
        }

        /// Upper bound of `sum_c max_models (alpha + beta . delta)` over the box of
        /// offsets: the function is convex in `delta`, so its maximum is at a vertex.
        fn bound(&self, off: &[Interval; 3]) -> f64 {
            let lin = |b: Interval, d: f64| {
                if d >= 0.0 {
                    (b.hi * d).next_up()
                } else {
                    (b.lo * d).next_up()
                }
            };
            let mut best = f64::NEG_INFINITY;
            for vertex in 0..8 {
                let delta: [f64; 3] =
                    std::array::from_fn(|j| if (vertex >> j) & 1 == 1 { off[j].hi } else { off[j].lo });
                let mut sum = 0.0f64;
                for c in 0..8 {
                    assert!(self.n[c] > 0, "a corner without a candidate gradient");
                    let mut share = f64::NEG_INFINITY;
                    for m in &self.m[c][..self.n[c]] {
                        let mut s = m.alpha;
                        for (b, d) in m.beta.iter().zip(delta) {
                            s = (s + lin(*b, d)).next_up();
                        }
                        share = share.max(s);
                    }
                    sum = (sum + share).next_up();
                }
                best = best.max(sum);
            }
            best
        }
    }

    /// Upper bound over the box of `max_G phi_G = sum_c w_c h(d_c)` (raw units): the
    /// natural interval bound when it is at most `enough`, else the smaller of it and
    /// the first-order model bound (polynomials `w_c g . d_c`).
    fn value_upper(l: &Local, enough: f64) -> f64 {
        let (cw, cm) = (&l.cw, &l.mid);
        let naive = (0..8).fold(0.0f64, |s, c| {
            (s + (cw.w[c].hi * h_upper(&cw.d[c])).next_up()).next_up()
        });
        if naive <= enough {
            return naive;
        }
        let mut models = Models::new();
        for c in 0..8 {
            // d/dt_l (w_c g . d_c) = sum_i g_i d_i dw_l + g_l w_c.
            let mut p = [[Interval::point(0.0); 3]; 3];
            for (i, pi) in p.iter_mut().enumerate() {
                for (l, pil) in pi.iter_mut().enumerate() {
                    *pil = cw.d[c][i].mul(cw.dw[c][l]);
                }
            }
            let a = cm.d[c].map(|di| di.mul(cm.w[c]));
            models.push(c, &cw.d[c], &a, &p, cw.w[c]);
        }
        naive.min(models.bound(&l.off))
    }

    /// `v_c = w_c e + (grad w_c . e) d_c`, whose `h` is corner `c`'s share of `F(t, e)`.
    fn corner_vector(cw: &CellWeights, c: usize, e: [f64; 3]) -> [Interval; 3] {
        let de = dot_iv(e, &cw.dw[c]);
        std::array::from_fn(|i| cw.w[c].scale(e[i]).add(de.mul(cw.d[c][i])))
    }

    /// Upper bound over the box of `F(t, e) = max_G e . grad phi_G = sum_c h(v_c)`, as
    /// in [`value_upper`] with the polynomials `(g . e) w_c + (grad w_c . e) (g . d_c)`.
    fn direction_upper(l: &Local, e: [f64; 3], enough: f64) -> f64 {
        let (cw, cm) = (&l.cw, &l.mid);
        let v: [[Interval; 3]; 8] = std::array::from_fn(|c| corner_vector(cw, c, e));
        let naive = v.iter().fold(0.0f64, |s, vc| (s + h_upper(vc)).next_up());
        if naive <= enough {
            return naive;
        }
        let mut models = Models::new();
        for (c, vc) in v.iter().enumerate() {
            // d/dt_m = sum_i g_i (e_i dw_m + d_i (H e)_m) + g_m (grad w_c . e).
            let de = dot_iv(e, &cw.dw[c]);
            let he: [Interval; 3] = std::array::from_fn(|m| dot_iv(e, &l.hess[c][m]));
            let mut p = [[Interval::point(0.0); 3]; 3];
            for (i, pi) in p.iter_mut().enumerate() {
                for (m, pim) in pi.iter_mut().enumerate() {
                    *pim = cw.dw[c][m].scale(e[i]).add(cw.d[c][i].mul(he[m]));
                }
            }
            models.push(c, vc, &corner_vector(cm, c, e), &p, de);
        }
        naive.min(models.bound(&l.off))
    }

    /// A box of local coordinates times a patch `{e_2 = 1, e_0 in a, e_1 in b}` of
    /// directions.
    #[derive(Clone, Copy, Debug)]
    struct DBox {
        t: TBox,
        a: Interval,
        b: Interval,
    }

    /// Upper bound of `max_G u . grad phi_G` over the t-box and the unit directions `u`
    /// of the patch's cone, `|m| max_k F(t, c_k) / (c_k . m)` over the patch corners
    /// `c_k` ([`direction_upper`] told `enough` so as to meet `target`); once a
    /// corner shows the box is above `target`, the partial maximum is returned.
    /// Patches outside `|e_0| <= |e_1|` give `-inf`.
    fn lipschitz_upper(d: &DBox, target: f64) -> f64 {
        if d.a.mig() > d.b.mag() {
            return f64::NEG_INFINITY;
        }
        let loc = Local::new(&d.t);
        let m = [d.a.mid(), d.b.mid(), 1.0];
        let norm_m = dot_iv(m, &m.map(Interval::point)).sqrt().hi;
        let mut best = 0.0f64;
        for k in 0..4 {
            let e = [[d.a.lo, d.a.hi][k & 1], [d.b.lo, d.b.hi][k >> 1], 1.0];
            let dot = dot_iv(e, &m.map(Interval::point));
            assert!(dot.lo > 0.0);
            // Only saves work: any returned value is an upper bound.
            let enough = target * dot.lo / norm_m * (1.0 - 1e-9);
            let f = direction_upper(&loc, e, enough);
            best = best.max(Interval::point(f).div(dot).hi);
            if best * norm_m > target {
                break;
            }
        }
        Interval::point(best).mul(Interval::point(norm_m)).hi
    }

    fn halves(i: Interval) -> (Interval, Interval) {
        let m = i.mid();
        (Interval::new(i.lo, m), Interval::new(m, i.hi))
    }

    fn split_t(t: &TBox) -> (TBox, TBox) {
        let k = (0..3).fold(0, |k, i| if t[i].width() > t[k].width() { i } else { k });
        let (l, r) = halves(t[k]);
        let (mut a, mut b) = (*t, *t);
        a[k] = l;
        b[k] = r;
        (a, b)
    }

    fn width_t(t: &TBox) -> f64 {
        t.iter().map(|i| i.width()).fold(0.0, f64::max)
    }

    /// How much wider than local-coordinate widths patch widths may grow before they
    /// are split (tuned: it minimises the number of boxes).
    const PATCH_RATIO: f64 = 8.0;

    fn split_d(d: &DBox) -> (DBox, DBox) {
        let (mut l, mut r) = (*d, *d);
        if width_t(&d.t) * PATCH_RATIO >= d.a.width().max(d.b.width()) {
            (l.t, r.t) = split_t(&d.t);
        } else if d.a.width() >= d.b.width() {
            (l.a, r.a) = halves(d.a);
        } else {
            (l.b, r.b) = halves(d.b);
        }
        (l, r)
    }

    /// Depth-first branch and bound proving `upper(box, target) <= target` on a
    /// cover of the root; `Err` when a box of width below `1e-6` is still above.
    fn prove<B: Copy + std::fmt::Debug>(
        root: B,
        upper: impl Fn(&B, f64) -> f64,
        split: impl Fn(&B) -> (B, B),
        width: impl Fn(&B) -> f64,
        target: f64,
    ) -> Result<usize, String> {
        let mut stack = vec![root];
        let mut n = 0usize;
        while let Some(b) = stack.pop() {
            n += 1;
            let u = upper(&b, target);
            if u <= target {
                continue;
            }
            if width(&b) < 1e-6 {
                return Err(format!("bound {u} > {target} on {b:?}"));
            }
            let (l, r) = split(&b);
            stack.push(l);
            stack.push(r);
        }
        Ok(n)
    }

    fn half_cube() -> TBox {
        [Interval::new(0.0, 0.5); 3]
    }

    fn value_box_upper(t: &TBox, target: f64) -> f64 {
        if t[0].lo > t[1].hi || t[1].lo > t[2].hi {
            return f64::NEG_INFINITY; // outside t_0 <= t_1 <= t_2
        }
        value_upper(&Local::new(t), target)
    }

    fn partial_box_upper(t: &TBox, target: f64) -> f64 {
        if t[1].lo > t[2].hi {
            return f64::NEG_INFINITY; // outside t_1 <= t_2
        }
        direction_upper(&Local::new(t), [1.0, 0.0, 0.0], target)
    }

    fn root_d() -> DBox {
        DBox {
            t: half_cube(),
            a: Interval::new(-1.0, 1.0),
            b: Interval::new(-1.0, 1.0),
        }
    }

    fn width_d(d: &DBox) -> f64 {
        width_t(&d.t).max(d.a.width()).max(d.b.width())
    }

    #[test]
    fn value_bound_is_proven() {
        let r = prove(half_cube(), value_box_upper, split_t, width_t, RAW_VALUE_BOUND);
        assert!(r.is_ok(), "{r:?}");
    }

    #[test]
    fn partial_bound_is_proven() {
        let r = prove(half_cube(), partial_box_upper, split_t, width_t, RAW_GRAD_BOUND);
        assert!(r.is_ok(), "{r:?}");
    }

    #[test]
    fn lipschitz_bound_is_proven() {
        let r = prove(root_d(), lipschitz_upper, split_d, width_d, RAW_GRAD_BOUND);
        assert!(r.is_ok(), "{r:?}");
    }

    #[test]
    fn a_bound_below_the_maximum_is_not_proven() {
        // The machinery can fail: 1.03 is below the attained 1.03635.
        assert!(prove(half_cube(), value_box_upper, split_t, width_t, 1.03).is_err());
    }

    #[test]
    fn public_constants_cover_the_raw_bounds() {
        let s = Interval::point(SCALE);
        assert!(s.mul(Interval::point(RAW_VALUE_BOUND)).hi <= NOISE_MAX);
        assert!(s.mul(Interval::point(RAW_GRAD_BOUND)).hi <= NOISE_LIPSCHITZ);
        assert!(s.mul(Interval::point(RAW_GRAD_BOUND)).hi <= NOISE_PARTIAL_MAX);
        const { assert!(NOISE_PARTIAL_MAX <= NOISE_LIPSCHITZ) };
    }

    // ----- helpers -----

    /// Uniform in `[0, 1)`.
    fn unit(state: &mut u64) -> f64 {
        (splitmix64(state) >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    fn uniform(state: &mut u64, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * unit(state)
    }

    fn random_point(state: &mut u64, r: f64) -> [f64; 3] {
        std::array::from_fn(|_| uniform(state, -r, r))
    }

    fn norm(v: [f64; 3]) -> f64 {
        (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
    }

    /// The configuration that maximises `sum_c g_c . v_c` corner by corner.
    fn best_config(v: impl Fn(usize) -> [f64; 3]) -> [[f64; 3]; 8] {
        std::array::from_fn(|c| {
            let vc = v(c);
            let score = |g: &[f64; 3]| g[0] * vc[0] + g[1] * vc[1] + g[2] * vc[2];
            *GRADIENTS.iter().max_by(|a, b| score(a).total_cmp(&score(b))).unwrap()
        })
    }

    /// Local hill climbing from `p`: the best value of `f` found.
    fn climb(f: &impl Fn([f64; 3]) -> f64, mut p: [f64; 3], state: &mut u64, steps: usize) -> f64 {
        let mut best = f(p);
        let mut step = 0.05;
        for _ in 0..steps {
            let q: [f64; 3] = std::array::from_fn(|i| p[i] + step * uniform(state, -1.0, 1.0));
            let v = f(q);
            if v > best {
                best = v;
                p = q;
                step *= 1.5;
            } else {
                step = (step * 0.8).max(1e-7);
            }
        }
        best
    }

    // ----- the bounds are tight and the bounding code is sound -----

    #[test]
    fn bounds_are_attained() {
        // Gradient: at the centre along x.
        let t = [0.5; 3];
        let cw = CellWeights::new(t.map(Interval::point));
        let g = best_config(|c| corner_vector(&cw, c, [1.0, 0.0, 0.0]).map(|i| i.mid()));
        let (_, d) = cell_value_grad(&g, t);
        assert!(
            (norm(d) - 3.75).abs() < 1e-12 && (d[0].abs() - 3.75).abs() < 1e-12,
            "{d:?}"
        );
        // Value: near (0.355, 0.482, 0.5).
        let t = [0.35523, 0.48193, 0.5];
        let cw = CellWeights::new(t.map(Interval::point));
        let g = best_config(|c| cw.d[c].map(|i| i.mid()));
        let (v, _) = cell_value_grad(&g, t);
        assert!(v > 1.03635 && v <= RAW_VALUE_BOUND, "{v}");
    }

    #[test]
    fn bounding_functions_hold_sampled_configurations() {
        let mut st = 11u64;
        for i in 0..400 {
            // A random sub-box of [0, 1/2]^3 (the bounds are valid on all of [0, 1]^3).
            let w = 0.5 * 0.5f64.powi(i % 9);
            let t: TBox = std::array::from_fn(|_| {
                let lo = uniform(&mut st, 0.0, 0.5 - w);
                Interval::new(lo, lo + w)
            });
            let loc = Local::new(&t);
            let a = uniform(&mut st, -1.0, 1.0 - w);
            let b = uniform(&mut st, -1.0, 1.0 - w);
            let d = DBox {
                t,
                a: Interval::new(a, a + w),
                b: Interval::new(b, b + w),
            };
            let e = [uniform(&mut st, -1.0, 1.0), uniform(&mut st, -1.0, 1.0), 1.0];
            let (vu, du) = (
                value_upper(&loc, f64::NEG_INFINITY),
                direction_upper(&loc, e, f64::NEG_INFINITY),
            );
            let lu = lipschitz_upper(&d, f64::INFINITY);
            for _ in 0..20 {
                let p: [f64; 3] = std::array::from_fn(|j| uniform(&mut st, t[j].lo, t[j].hi));
                let pw = CellWeights::new(p.map(Interval::point));
                // Random and worst configurations.
                let random: [[f64; 3]; 8] = std::array::from_fn(|_| GRADIENTS[(splitmix64(&mut st) % 12) as usize]);
                let worst_v = best_config(|c| pw.d[c].map(|i| i.mid()));
                let worst_e = best_config(|c| corner_vector(&pw, c, e).map(|i| i.mid()));
                let u = [uniform(&mut st, d.a.lo, d.a.hi), uniform(&mut st, d.b.lo, d.b.hi), 1.0];
                let u = u.map(|x| x / norm(u));
                let worst_u = best_config(|c| corner_vector(&pw, c, u).map(|i| i.mid()));
                for g in [random, worst_v, worst_e, worst_u] {
                    let (v, grad) = cell_value_grad(&g, p);
                    let along = |e: [f64; 3]| grad[0] * e[0] + grad[1] * e[1] + grad[2] * e[2];
                    assert!(v <= vu, "value {v} > {vu}");
                    assert!(along(e) <= du, "directional {} > {du}", along(e));
                    if d.a.mig() <= d.b.mag() {
                        assert!(along(u) <= lu, "unit directional {} > {lu}", along(u));
                    }
                }
            }
        }
    }

    // ----- the noise itself -----

    #[test]
    fn analytic_gradient_matches_finite_differences() {
        let mut st = 1u64;
        for seed in [0, 3, 99] {
            let n = Noise::new(seed);
            for _ in 0..2000 {
                let p = random_point(&mut st, 300.0);
                let (v, g) = n.value_grad(p);
                assert!((v - n.value(p)).abs() < 1e-13);
                let h = 1e-5;
                for j in 0..3 {
                    let (mut a, mut b) = (p, p);
                    a[j] += h;
                    b[j] -= h;
                    let fd = (n.value(a) - n.value(b)) / (2.0 * h);
                    assert!((fd - g[j]).abs() < 1e-6, "at {p:?}: d{j} {} vs fd {fd}", g[j]);
                }
            }
        }
    }

    #[test]
    fn sampled_extremes_stay_within_the_bounds() {
        let mut st = 5u64;
        for seed in [0, 1, 42, u64::MAX] {
            let n = Noise::new(seed);
            let gnorm = |p: [f64; 3]| norm(n.value_grad(p).1);
            let gx = |p: [f64; 3]| n.value_grad(p).1[0].abs();
            let (mut vmin, mut vmax, mut gmax, mut pmax) = (f64::MAX, f64::MIN, 0.0f64, 0.0f64);
            for _ in 0..300 {
                let p = random_point(&mut st, 256.0);
                vmax = vmax.max(climb(&|q| n.value(q), p, &mut st, 60));
                vmin = vmin.min(-climb(&|q| -n.value(q), p, &mut st, 60));
                gmax = gmax.max(climb(&gnorm, p, &mut st, 60));
                pmax = pmax.max(climb(&gx, p, &mut st, 60));
            }
            println!("seed {seed}: value in [{vmin:.4}, {vmax:.4}], max |grad| {gmax:.4}, max |d/dx| {pmax:.4}");
            assert!(vmax <= NOISE_MAX && -vmin <= NOISE_MAX);
            assert!(gmax <= NOISE_LIPSCHITZ && pmax <= NOISE_PARTIAL_MAX);
            // Roughly [-1, 1]: the range is used.
            assert!(vmax > 0.8 && vmin < -0.8, "[{vmin}, {vmax}]");
            assert!(gmax > 2.5, "{gmax}");
        }
    }

    #[test]
    fn seeds_select_the_noise() {
        let mut st = 8u64;
        let points: Vec<[f64; 3]> = (0..100).map(|_| random_point(&mut st, 50.0)).collect();
        let values = |seed: u64| {
            let n = Noise::new(seed);
            points.iter().map(|&p| n.value(p)).collect::<Vec<_>>()
        };
        assert_eq!(values(7), values(7));
        assert_eq!(values(0), {
            let d = Noise::default();
            points.iter().map(|&p| d.value(p)).collect::<Vec<_>>()
        });
        let all: Vec<Vec<f64>> = (0..6).chain([u64::MAX]).map(values).collect();
        for i in 0..all.len() {
            for j in 0..i {
                let diff = all[i]
                    .iter()
                    .zip(&all[j])
                    .filter(|(a, b)| (*a - *b).abs() > 1e-3)
                    .count();
                assert!(diff > 50, "seeds {i} and {j} agree at {} of 100 points", 100 - diff);
            }
        }
    }

    #[test]
    fn noise_is_periodic_and_zero_on_the_lattice() {
        let n = Noise::new(4);
        let mut st = 2u64;
        for _ in 0..200 {
            let p = random_point(&mut st, 100.0);
            let q = [p[0] + 256.0, p[1] - 512.0, p[2]];
            assert!((n.value(p) - n.value(q)).abs() < 1e-9);
            let k = p.map(f64::floor);
            assert_eq!(n.value(k), 0.0);
        }
    }

    #[test]
    fn an_infinite_coordinate_counts_as_the_lattice_plane_255() {
        let n = Noise::new(4);
        let mut st = 5u64;
        for _ in 0..50 {
            let p = random_point(&mut st, 100.0);
            for axis in 0..3 {
                let mut plane = p;
                plane[axis] = 255.0;
                let (v, vg) = (n.value(plane), n.value_grad(plane));
                for inf in [f64::INFINITY, f64::NEG_INFINITY] {
                    let mut q = p;
                    q[axis] = inf;
                    assert_eq!(n.value(q), v, "{q:?}");
                    assert_eq!(n.value_grad(q), vg, "{q:?}");
                }
            }
            assert_eq!(n.value([f64::INFINITY, f64::NEG_INFINITY, p[2].floor()]), 0.0);
        }
        assert!(n.value([0.5, f64::NAN, 0.5]).is_nan());
    }

    #[test]
    fn continuous_across_cell_faces() {
        let mut st = 3u64;
        let n = Noise::new(9);
        for _ in 0..500 {
            let k: [f64; 3] = std::array::from_fn(|_| (uniform(&mut st, -300.0, 300.0)).floor());
            let axis = (splitmix64(&mut st) % 3) as usize;
            let mut t: [f64; 3] = std::array::from_fn(|_| unit(&mut st));
            // The face t_axis = 1 of cell k is the face t_axis = 0 of its neighbour.
            t[axis] = 1.0;
            let mut k2 = k;
            k2[axis] += 1.0;
            let g1 = n.corner_gradients(k.map(wrap));
            let g2 = n.corner_gradients(k2.map(wrap));
            let mut t2 = t;
            t2[axis] = 0.0;
            let (v1, d1) = cell_value_grad(&g1, t);
            let (v2, d2) = cell_value_grad(&g2, t2);
            assert!((v1 - v2).abs() < 1e-14, "{v1} vs {v2}");
            for j in 0..3 {
                assert!((d1[j] - d2[j]).abs() < 1e-13, "d{j}: {} vs {}", d1[j], d2[j]);
            }
            // And through the public evaluation, just either side of the face.
            let mut p: [f64; 3] = std::array::from_fn(|i| k[i] + t[i]);
            p[axis] = k2[axis];
            let (mut a, mut b) = (p, p);
            a[axis] -= 1e-9;
            b[axis] += 1e-9;
            let ((va, ga), (vb, gb)) = (n.value_grad(a), n.value_grad(b));
            assert!((va - vb).abs() <= NOISE_LIPSCHITZ * 2e-9 + 1e-13);
            assert!((0..3).all(|j| (ga[j] - gb[j]).abs() < 1e-6));
        }
    }

    #[test]
    fn split_matches_floor() {
        let mut st = 14u64;
        let big = 4503599627370496.0;
        let mut xs = vec![0.0, -0.0, 1.0, -1.0, 0.5, -0.5, -1e-300, big - 0.5, 0.5 - big];
        xs.extend([big, -big - 1.0, 1e300, -1e300, f64::INFINITY, f64::NEG_INFINITY]);
        xs.extend((0..10_000).map(|i| uniform(&mut st, -1.0, 1.0) * 10f64.powi(i % 17)));
        for x in xs {
            let (k, t) = split(x);
            if x.abs() < 1e15 {
                assert_eq!(k, wrap(x.floor()), "{x}");
            }
            let want = if x.is_finite() { x - x.floor() } else { 0.0 };
            assert_eq!(t, want, "{x}");
        }
        assert!(split(f64::NAN).1.is_nan());
    }

    #[test]
    fn eval_batch_matches_value() {
        let n = Noise::new(17);
        let mut st = 4u64;
        let len = 1000;
        let mut xs: Vec<f64> = (0..len).map(|_| uniform(&mut st, -1e3, 1e3)).collect();
        let ys: Vec<f64> = (0..len).map(|_| uniform(&mut st, -1e3, 1e3)).collect();
        let zs: Vec<f64> = (0..len).map(|_| uniform(&mut st, -1.0, 1.0)).collect();
        xs[0] = 0.0;
        xs[1] = -1e-20;
        xs[2] = 3.0;
        xs[3] = 1e9 + 0.25;
        let mut out = vec![0.0; len];
        n.eval_batch(&xs, &ys, &zs, &mut out);
        for i in 0..len {
            assert_eq!(out[i], n.value([xs[i], ys[i], zs[i]]), "point {i}");
        }
    }

    #[test]
    #[should_panic(expected = "different lengths")]
    fn eval_batch_rejects_mismatched_slices() {
        let mut out = [0.0; 2];
        Noise::new(0).eval_batch(&[0.0; 2], &[0.0; 2], &[0.0; 3], &mut out);
    }

    #[test]
    fn enclosures_of_a_point_are_tight() {
        let n = Noise::new(2);
        let mut st = 6u64;
        for _ in 0..200 {
            let p = random_point(&mut st, 100.0);
            let (v, g) = n.value_grad(p);
            let r = n.range(p, p);
            assert!(r.contains(v) && r.width() < 1e-11, "{r}");
            let gr = n.grad_range(p, p);
            assert!((0..3).all(|j| gr[j].contains(g[j]) && gr[j].width() < 1e-11));
        }
        // Far out or inverted boxes get the global bounds.
        let r = n.range([1e13; 3], [1e13 + 1.0; 3]);
        assert_eq!((r.lo, r.hi), (-NOISE_MAX, NOISE_MAX));
        let r = n.range([1.0; 3], [0.0; 3]);
        assert_eq!((r.lo, r.hi), (-NOISE_MAX, NOISE_MAX));
        let g = n.grad_range([0.0; 3], [5.0; 3]);
        assert_eq!((g[1].lo, g[1].hi), (-NOISE_PARTIAL_MAX, NOISE_PARTIAL_MAX));
    }

    #[test]
    fn enclosures_shrink_with_the_box() {
        // On boxes of half-width 0.01 the enclosures are far inside the global ones.
        let n = Noise::new(0);
        let mut st = 10u64;
        let (mut rw, mut gw) = (0.0, 0.0);
        for _ in 0..200 {
            let c = random_point(&mut st, 100.0);
            let r = n.range(c.map(|x| x - 0.01), c.map(|x| x + 0.01));
            let g = n.grad_range(c.map(|x| x - 0.01), c.map(|x| x + 0.01));
            rw += r.width() / 200.0;
            gw += g[0].width() / 200.0;
        }
        println!("mean widths at half-width 0.01: value {rw:.4}, d/dx {gw:.4}");
        assert!(rw < 0.1 && gw < 0.5, "{rw} {gw}");
    }

    fn box_strategy() -> impl Strategy<Value = ([f64; 3], [f64; 3], [f64; 3])> {
        let c = prop::array::uniform3(-600.0f64..600.0);
        let w = prop::array::uniform3(prop_oneof![0.0f64..1e-3, 0.0f64..0.3, 0.0f64..3.0]);
        let s = prop::array::uniform3(0.0f64..1.0);
        (c, w, s)
    }

    proptest! {
        #[test]
        fn range_and_grad_range_hold_samples((c, w, s) in box_strategy(), seed in 0u64..4) {
            let n = Noise::new(seed);
            let lo: [f64; 3] = std::array::from_fn(|i| c[i] - w[i]);
            let hi: [f64; 3] = std::array::from_fn(|i| c[i] + w[i]);
            let r = n.range(lo, hi);
            let gr = n.grad_range(lo, hi);
            prop_assert!(r.lo >= -NOISE_MAX && r.hi <= NOISE_MAX);
            let mut st = s[0].to_bits() ^ s[1].to_bits();
            let corner: [f64; 3] = std::array::from_fn(|i| if s[i] < 0.5 { lo[i] } else { hi[i] });
            let mut points = vec![lo, hi, corner];
            for _ in 0..40 {
                points.push(std::array::from_fn(|i| lo[i] + (hi[i] - lo[i]) * unit(&mut st)));
            }
            for p in points {
                let (v, g) = n.value_grad(p);
                let v2 = n.value(p);
                prop_assert!(r.contains(v) && r.contains(v2), "{v} not in {r} at {p:?}");
                for j in 0..3 {
                    prop_assert!(gr[j].contains(g[j]), "d{j} {} not in {} at {p:?}", g[j], gr[j]);
                }
            }
        }
    }

    // ----- a slow search (run with --release --ignored --nocapture) -----

    #[test]
    #[ignore]
    fn search_extremes() {
        // Screen the cells of one period on a grid of local points, then hill-climb the best.
        for seed in [0u64, 1, 2] {
            let n = Noise::new(seed);
            let mut st = 13u64 + seed;
            let grid = [0.25, 0.5, 0.75];
            let mut top_g: Vec<(f64, [f64; 3])> = vec![];
            let mut top_v = top_g.clone();
            for x in 0..256 {
                for y in 0..256 {
                    for z in 0..64 {
                        let (mut bg, mut bv) = ((0.0, [0.0; 3]), (0.0, [0.0; 3]));
                        for &a in &grid {
                            for &b in &grid {
                                for &c in &grid {
                                    let p = [x as f64 + a, y as f64 + b, z as f64 + c];
                                    let (v, g) = n.value_grad(p);
                                    if norm(g) > bg.0 {
                                        bg = (norm(g), p);
                                    }
                                    if v.abs() > bv.0 {
                                        bv = (v.abs(), p);
                                    }
                                }
                            }
                        }
                        top_g.push(bg);
                        top_v.push(bv);
                    }
                }
                if x % 64 == 63 {
                    top_g.sort_by(|a, b| b.0.total_cmp(&a.0));
                    top_g.truncate(300);
                    top_v.sort_by(|a, b| b.0.total_cmp(&a.0));
                    top_v.truncate(300);
                }
            }
            let gnorm = |p: [f64; 3]| norm(n.value_grad(p).1);
            let vabs = |p: [f64; 3]| n.value(p).abs();
            let gm = top_g
                .iter()
                .map(|&(_, p)| (0..20).map(|_| climb(&gnorm, p, &mut st, 400)).fold(0.0, f64::max))
                .fold(0.0, f64::max);
            let vm = top_v
                .iter()
                .map(|&(_, p)| (0..20).map(|_| climb(&vabs, p, &mut st, 400)).fold(0.0, f64::max))
                .fold(0.0, f64::max);
            println!(
                "seed {seed}: max |grad| {gm:.5} (NOISE_LIPSCHITZ / it = {:.4}), max |value| {vm:.5} (NOISE_MAX / it = {:.4})",
                NOISE_LIPSCHITZ / gm,
                NOISE_MAX / vm
            );
            // The proven bounds hold what the search found, and are not
            // far above it (the search finds most of the maximum).
            assert!(gm <= NOISE_LIPSCHITZ && vm <= NOISE_MAX, "seed {seed}: {gm} {vm}");
            assert!(
                gm > 0.8 * NOISE_LIPSCHITZ && vm > 0.8 * NOISE_MAX,
                "seed {seed}: {gm} {vm}"
            );
        }
    }
}
