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

mod enclose;
#[cfg(test)]
mod proof;
#[cfg(test)]
mod tests;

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
/// coordinate 0 (infinities too), and from `2^60` on multiples of 256, so
/// cell 0 (where the cast would saturate); infinities get cell 255. NaN
/// gives NaN.
#[inline(always)]
fn split(x: f64) -> (usize, f64) {
    let i = x as i64;
    let i = i.wrapping_sub(((i as f64) > x) as i64);
    let i = if x.abs() >= 1_152_921_504_606_846_976.0 && x.is_finite() {
        0
    } else {
        i
    };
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
