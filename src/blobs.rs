//! Blob sets: weighted sums of radial kernels ("soft objects"), with a
//! spatial index for fast evaluation and sound interval, gradient and
//! Lipschitz bounds over boxes.
//!
//! A blob with centre `c`, radius `R` and strength `w` contributes
//! `w k(q)` at the point `v`, where `q = |v - c| / R`; a set defines
//! `B(v) = sum_i w_i k(|v - c_i| / R_i)`. Strengths may be negative.
//!
//! # Kernels as functions of `s = q^2`
//!
//! All three kernels of `LANGUAGE.md` are functions of `s = q^2`, which is how
//! they are evaluated (no square root for wyvill and blinn) and bounded:
//!
//! | kernel   | `k(s)`                                                         | `dk/ds`                                   |
//! |----------|----------------------------------------------------------------|-------------------------------------------|
//! | wyvill   | `1 - 22/9 s + 17/9 s^2 - 4/9 s^3` for `s < 1`, else 0          | `-2/9 (6 s - 11)(s - 1)`, else 0          |
//! | metaball | `1 - 3 s` for `s <= 1/9`, `3/2 (1 - sqrt s)^2` for `s <= 1`, 0 | `-3`, `-3/2 (1 / sqrt s - 1)`, 0          |
//! | blinn    | `exp(-4 s)`                                                    | `-4 exp(-4 s)`                            |
//!
//! (wyvill: `-22/9 + 34/9 s - 12/9 s^2 = -2/9 (6 s^2 - 17 s + 11)` and
//! `6 s^2 - 17 s + 11 = (6 s - 11)(s - 1)`; also `9 - 22 s + 17 s^2 - 4 s^3 =
//! (1 - s)^2 (9 - 4 s)`, so `k = (1 - s)^2 (1 - 4/9 s)`: both factored forms
//! are what the code evaluates, accurate near `s = 1` and never negative.)
//!
//! ## `k` is nonincreasing and `dk/ds` is nondecreasing and `<= 0` in `s`
//!
//! * wyvill: on `[0, 1)` both `6 s - 11` and `s - 1` are negative, so
//!   `dk/ds <= 0`; it vanishes at `s = 1`, matching the zero beyond, and
//!   `d2k/ds2 = 2/9 (17 - 12 s) > 0` on `[0, 1]`, so `dk/ds` is nondecreasing.
//! * metaball: `-3` on `[0, 1/9]`, then `-3/2 (1/sqrt s - 1)`, which equals
//!   `-3/2 (3 - 1) = -3` at `s = 1/9` (continuous), increases (`1/sqrt s`
//!   decreases) and reaches 0 at `s = 1`, matching the zero beyond.
//! * blinn: `-4 exp(-4 s)` is negative and increasing.
//!
//! Hence over an `s`-interval `[a, b]`: `k in [k(b), k(a)]` and
//! `dk/ds in [dk/ds(a), dk/ds(b)]`. [`BlobSet::range`] and
//! [`BlobSet::grad_range`] evaluate these end values with outward-rounded
//! [`Interval`] arithmetic, so the enclosures are rigorous.
//!
//! ## Maximum slopes
//!
//! `d/dr k(r/R) = (1/R) dk/dq = (1/R) 2 q dk/ds(q^2)`; write
//! `g(q) = 2 q |dk/ds(q^2)|`, the slope magnitude in units of `1/R`.
//!
//! * wyvill: `g(q) = 4/9 q (11 - 6 q^2)(1 - q^2) = 4/9 (11 q - 17 q^3 + 6 q^5)`,
//!   `g'(q) = 4/9 (11 - 51 q^2 + 30 q^4)`, zero at `q^2 = (51 -+ sqrt 1281) / 60`;
//!   only the smaller root `s* = (51 - sqrt 1281)/60 = 0.2534823277...` lies in
//!   `[0, 1]` (`q* = 0.5034702848...`). Using `30 s*^2 = 51 s* - 11`,
//!   `g(q*) = 8/45 sqrt(s*) (22 - 17 s*) = 1.5834297477401705612...`.
//! * metaball: `g(q) = 6 q` on `[0, 1/3]` and `3 (1 - q)` on `[1/3, 1]`:
//!   maximum `2` at `q* = 1/3`.
//! * blinn: for `exp(-a r^2)` the slope is `2 a r exp(-a r^2)`, whose
//!   derivative `2 a exp(-a r^2) (1 - 2 a r^2)` vanishes at `r = 1/sqrt(2 a)`,
//!   giving `sqrt(2 a / e)`; with `a = 4 / R^2` this is
//!   `sqrt(8/e) / R = 1.7155277699214135929... / R` at `q* = 1/sqrt 8`.
//!
//! In all three cases `g` increases on `[0, q*]` and decreases on `[q*, inf)`
//! (wyvill: `g'` has one root in `[0, 1]` and `g = 0` beyond; metaball and
//! blinn: explicit). [`BlobSet::lipschitz`] uses this unimodality to cap each
//! blob's slope by its value at the end of the blob's `q`-range nearest `q*`.
//! [`Kernel::max_slope`] returns these suprema rounded up by a relative
//! `1e-14`, so that they also dominate slopes evaluated in `f64`.
//!
//! ## Smoothness (as functions of `q`)
//!
//! `d2k/dq2 = 2 dk/ds + 4 s d2k/ds2`.
//!
//! * wyvill is C1 everywhere (`k(1) = 0`, `dk/dq(1) = 2 dk/ds(1) = 0`) but not
//!   C2 at `q = 1`: `d2k/dq2 -> 4 * 2/9 * 5 = 40/9` from inside, `0` outside.
//!   It is a polynomial (C-infinity) at `q = 1/3`.
//! * metaball is C1 (value `2/3` and slope `-2` on both sides of `q = 1/3`;
//!   value `0` and slope `0` at `q = 1`) but not C2: `d2k/dq2` jumps from `-6`
//!   to `3` at `q = 1/3` and from `3` to `0` at `q = 1`.
//! * blinn is C-infinity (before the cutoff below).
//!
//! ## Blinn cutoff
//!
//! The Blinn kernel has unbounded support. A set truncates it at
//! `q_c = `[`BlobSet::cutoff`]: the smallest `q_c` in `4, 4.25, 4.5, ...` for
//! which both `sum_i |w_i| exp(-4 q_c^2)` (bound on the value error, each
//! truncated term being at most `|w_i| exp(-4 q_c^2)`) and
//! `sum_i |w_i| / R_i * 8 q_c exp(-4 q_c^2)` (bound on the gradient error,
//! `8 q exp(-4 q^2) / R` decreasing for `q >= 1/sqrt 8`) are below `1e-18`.
//! For `q_c = 4`, `exp(-64) = 1.6e-28`, so `q_c = 4` whenever the total
//! strength is below about `6e9` (and `sum |w_i| / R_i` below about `2e8`):
//! far below the rounding of any realistic sum. [`BlobSet::value`] and
//! [`BlobSet::value_grad`] evaluate the truncated sum; [`BlobSet::range`],
//! [`BlobSet::grad_range`] and [`BlobSet::lipschitz`] are widened by these
//! bounds ([`BlobSet::truncation`]) and so enclose both the exact,
//! untruncated `B` and the truncated one. (The truncated function jumps by at
//! most `1e-18` at the cutoff spheres; the Lipschitz bound is that of the
//! exact `B`.)
//!
//! [`BlobSet::untruncated`] (the language's kernel function `blinn(v, R)`,
//! one blob) asks for errors of exactly 0 instead: its cutoff lies where
//! `exp(-4 q^2)` and the slope bound underflow to 0 (`q_c = 13.75`), so it
//! evaluates the kernel's formula everywhere.
//!
//! # Spatial index
//!
//! Blobs are binned into *levels* by support radius `rho = q_c R` (factors of
//! two above the smallest), so that blobs of very different sizes do not share
//! a grid. Each level is a uniform grid over the bounding box of its blobs'
//! supports, with cell size `h = 0.75` times the level's median support
//! radius (grown if needed so that the level has at most `32 n + 32768`
//! cells), and two CSR structures (flat offset and item arrays, no per-cell
//! `Vec`) over the same cells:
//!
//! * a *support grid*: each cell lists the blobs whose support ball meets the
//!   cell (slightly enlarged against rounding). A point looks up one cell per
//!   level and tests only that list; points outside a level's grid skip it
//!   (so a point outside every support costs a few comparisons).
//! * a *centre grid*: blobs are stored sorted by the cell of their centre, so
//!   a cell's blobs, and a whole row of cells, are one contiguous range. Box
//!   queries scan the cells of the box grown by the level's largest support
//!   radius, reject most blobs with a cheap `f64` distance test (with a
//!   margin), and see every blob at most once.
//!
//! Within a level `rho < 2 rho_min <= 2 h / 0.75`, so a blob's list entries
//! number at most about `(1 + 2 rho / h)^3 < 260` (typically 35), memory is
//! linear in the number of blobs, and a point's list holds only blobs of
//! comparable size whose support comes within about one cell of it. A huge
//! blob among small ones gets its own level with a coarse grid instead of
//! flooding the fine one. Limitation: the cell cap coarsens the grid of a
//! level whose blobs form a few tight clusters far apart (relative to their
//! radii), and then the lists of the clusters' cells grow long; uniform,
//! surface-like and mixed-radius sets are unaffected.
//!
//! # Bounds over boxes
//!
//! * [`BlobSet::range`]: per blob `w [k(s_max), k(s_min)]`, by monotonicity.
//! * [`BlobSet::grad_range`]: per blob `w 2/R^2 [dk/ds(s_min), dk/ds(s_max)]
//!   (box - c)` componentwise, intersected with a mean-value (centred) form
//!   `grad(centre) + H (box - centre)` built from an interval Hessian.
//! * [`BlobSet::lipschitz`]: the smallest of the norm of `grad_range`, the
//!   sum of the blobs' slope bounds, and a vertex bound of the centred form
//!   that is exact to first order in the box size. On a random 12-blob set
//!   in `[-2, 2]^3` (radii 0.4 to 0.9), the largest bound over a `256^3`
//!   subdivision is within 1.1% (wyvill), 2.7% (blinn), 6.3% (metaball) of
//!   the largest sampled `|grad B|` (ratios 1.05 to 1.16 at `128^3`).

use crate::interval::Interval;
use std::fmt;
use std::ops::ControlFlow;

/// Smallest cutoff of the Blinn kernel, in units of `R` (see the module docs).
pub const BLINN_MIN_CUTOFF: f64 = 4.0;

/// Bound on the total truncation error of the Blinn cutoff, for values and
/// for each gradient's magnitude (see the module docs).
pub const BLINN_TRUNCATION: f64 = 1e-18;

/// `s* = (51 - sqrt 1281) / 60`, where the wyvill slope peaks (to f64).
const WYVILL_PEAK_S: f64 = 0.253_482_327_727_557_3;

/// `1/9`, the metaball breakpoint in `s` (to f64).
const NINTH: f64 = 1.0 / 9.0;

/// Cell size of a level, in units of its median support radius. With
/// `x = h / rho`, a cell's list holds the blobs whose centre lies in the cell
/// grown by `rho`, volume `h^3 + 6 h^2 rho + 3 pi h rho^2 + 4/3 pi rho^3`
/// (Steiner), i.e. `(x^3 + 6 x^2 + 3 pi x + 4.19) / 4.19` times the number
/// of supports holding a point (4.9 at `x = 1`, 3.5 at `0.75`, 2.5 at `0.5`),
/// at `(x^3 + 6 x^2 + 3 pi x + 4.19) / x^3` list entries per blob (21, 35,
/// 84): 0.75 balances evaluation time against memory and build time.
const CELL_FACTOR: f64 = 0.75;

/// Relative enlargement of support radii in the index (against rounding).
const REACH_MARGIN: f64 = 1e-9;

/// Radial kernel of a blob set.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Kernel {
    /// Wyvill "soft objects": `1 - 4/9 q^6 + 17/9 q^4 - 22/9 q^2` for `q < 1`.
    Wyvill,
    /// Blinn: `exp(-4 q^2)` (truncated at [`BlobSet::cutoff`]).
    Blinn,
    /// Nishimura metaball: `1 - 3 q^2` for `q <= 1/3`, `1.5 (1 - q)^2` for `q <= 1`.
    Metaball,
}

impl Kernel {
    /// The kernel called `name` in the language (`wyvill`, `blinn`, `metaball`).
    pub fn from_name(name: &str) -> Option<Kernel> {
        match name {
            "wyvill" => Some(Kernel::Wyvill),
            "blinn" => Some(Kernel::Blinn),
            "metaball" => Some(Kernel::Metaball),
            _ => None,
        }
    }

    /// The kernel's name in the language.
    pub fn name(self) -> &'static str {
        match self {
            Kernel::Wyvill => "wyvill",
            Kernel::Blinn => "blinn",
            Kernel::Metaball => "metaball",
        }
    }

    /// `sup_r |d/dr k(r/R)|` times `R`: wyvill `8/45 sqrt(s*) (22 - 17 s*)`
    /// with `s* = (51 - sqrt 1281)/60` (`~1.5834297477`), metaball `2`, blinn
    /// `sqrt(8/e)` (`~1.7155277699`); derived in the module docs. Each is
    /// rounded up by a relative `1e-14`, so it is never below the exact
    /// supremum nor below a slope evaluated in `f64`.
    pub fn max_slope(self) -> f64 {
        match self {
            Kernel::Wyvill => 1.583_429_747_740_186_4,
            Kernel::Metaball => 2.000_000_000_000_02,
            Kernel::Blinn => 1.715_527_769_921_430_9,
        }
    }

    /// Support radius in units of `R`: 1 for wyvill and metaball; for blinn
    /// the smallest cutoff [`BLINN_MIN_CUTOFF`] (a set may use a larger one,
    /// see [`BlobSet::cutoff`]).
    pub fn support(self) -> f64 {
        match self {
            Kernel::Wyvill | Kernel::Metaball => 1.0,
            Kernel::Blinn => BLINN_MIN_CUTOFF,
        }
    }

    /// The `q` at which the slope magnitude peaks: wyvill
    /// `sqrt((51 - sqrt 1281)/60) ~ 0.50347`, metaball `1/3`, blinn `1/sqrt 8`.
    pub fn peak(self) -> f64 {
        self.peak_s().sqrt()
    }

    /// `q*^2`, see [`Kernel::peak`].
    fn peak_s(self) -> f64 {
        match self {
            Kernel::Wyvill => WYVILL_PEAK_S,
            Kernel::Metaball => NINTH,
            Kernel::Blinn => 0.125,
        }
    }

    /// The kernel as a function of `s = q^2 >= 0` (blinn not truncated).
    pub fn profile(self, s: f64) -> f64 {
        match self {
            Kernel::Wyvill if s < 1.0 => Wy::k(s),
            Kernel::Metaball if s < 1.0 => Mb::k(s),
            Kernel::Wyvill | Kernel::Metaball => 0.0,
            Kernel::Blinn => Bl::k(s),
        }
    }

    /// `dk/ds` at `s = q^2 >= 0` (blinn not truncated); `<= 0`, nondecreasing.
    pub fn profile_ds(self, s: f64) -> f64 {
        match self {
            Kernel::Wyvill if s < 1.0 => Wy::k_dk(s).1,
            Kernel::Metaball if s < 1.0 => Mb::k_dk(s).1,
            Kernel::Wyvill | Kernel::Metaball => 0.0,
            Kernel::Blinn => Bl::k_dk(s).1,
        }
    }

    /// The kernel `k(q)` at `q >= 0` (blinn not truncated).
    pub fn value(self, q: f64) -> f64 {
        self.profile(q * q)
    }

    /// `dk/dq = 2 q dk/ds(q^2)` at `q >= 0` (blinn not truncated); `<= 0`.
    pub fn slope(self, q: f64) -> f64 {
        2.0 * q * self.profile_ds(q * q)
    }
}

/// Fast `f64` evaluation of a kernel in `s`, for `s` inside the support
/// (callers test the cutoff). Zero-sized implementors let the hot loops be
/// monomorphised per kernel.
trait Profile {
    /// `k(s)`.
    fn k(s: f64) -> f64;
    /// `(k(s), dk/ds(s))`.
    fn k_dk(s: f64) -> (f64, f64);
    /// `k(s)` for `s < s_cut`, else 0 (`s` finite); equal to [`Profile::k`]
    /// inside, and branch-free where the kernel allows.
    fn cut(s: f64, s_cut: f64) -> f64;
}

/// Wyvill profile, valid for `s < 1`: `k = (1 - s)^2 (1 - 4/9 s)`,
/// `dk/ds = -2/9 (11 - 6 s)(1 - s)`.
struct Wy;
impl Profile for Wy {
    #[inline(always)]
    fn k(s: f64) -> f64 {
        let t = 1.0 - s;
        t * t * (1.0 - (4.0 / 9.0) * s)
    }
    #[inline(always)]
    fn k_dk(s: f64) -> (f64, f64) {
        let t = 1.0 - s;
        (t * t * (1.0 - (4.0 / 9.0) * s), (-2.0 / 9.0) * (11.0 - 6.0 * s) * t)
    }
    #[inline(always)]
    fn cut(s: f64, _: f64) -> f64 {
        let t = (1.0 - s).max(0.0);
        t * t * (1.0 - (4.0 / 9.0) * s)
    }
}

/// Metaball profile, valid for `s < 1`.
struct Mb;
impl Profile for Mb {
    #[inline(always)]
    fn k(s: f64) -> f64 {
        if s <= NINTH {
            1.0 - 3.0 * s
        } else {
            let t = 1.0 - s.sqrt();
            1.5 * t * t
        }
    }
    #[inline(always)]
    fn k_dk(s: f64) -> (f64, f64) {
        if s <= NINTH {
            (1.0 - 3.0 * s, -3.0)
        } else {
            let r = s.sqrt();
            let t = 1.0 - r;
            (1.5 * t * t, -1.5 * t / r)
        }
    }
    #[inline(always)]
    fn cut(s: f64, _: f64) -> f64 {
        let t = (1.0 - s.sqrt()).max(0.0);
        let outer = 1.5 * t * t;
        if s <= NINTH {
            1.0 - 3.0 * s
        } else {
            outer
        }
    }
}

/// Blinn profile (any `s`).
struct Bl;
impl Profile for Bl {
    #[inline(always)]
    fn k(s: f64) -> f64 {
        (-4.0 * s).exp()
    }
    #[inline(always)]
    fn k_dk(s: f64) -> (f64, f64) {
        let e = (-4.0 * s).exp();
        (e, -4.0 * e)
    }
    #[inline(always)]
    fn cut(s: f64, s_cut: f64) -> f64 {
        if s < s_cut {
            Self::k(s)
        } else {
            0.0
        }
    }
}

/// The degenerate interval `[v, v]`.
fn iv(v: f64) -> Interval {
    Interval::point(v)
}

/// Metaball: the hull of the inner (`s <= 1/9`) and outer branch enclosures
/// that can apply at the exact value of `s` (both near the breakpoint, whose
/// `f64` value is inexact); 0 at and beyond `s = 1`.
fn metaball_branches(s: f64, inner: impl Fn() -> Interval, outer: impl Fn() -> Interval) -> Interval {
    if s >= 1.0 {
        return iv(0.0);
    }
    let maybe_inner = s <= NINTH * (1.0 + 1e-15);
    let maybe_outer = s >= NINTH * (1.0 - 1e-15);
    match (maybe_inner, maybe_outer) {
        (true, true) => inner().hull(outer()),
        (true, false) => inner(),
        _ => outer(),
    }
}

/// An enclosure of `1/9` (multiplying by it is much cheaper than dividing).
fn ninth() -> Interval {
    Interval::new(NINTH.next_down(), NINTH.next_up())
}

/// Rigorous enclosure of `k(s)` at the exact value of `s >= 0` (untruncated).
fn k_point(kernel: Kernel, s: f64) -> Interval {
    let x = iv(s);
    match kernel {
        // (1 - s)^2 (9 - 4 s) / 9: integer coefficients are exact.
        Kernel::Wyvill if s >= 1.0 => iv(0.0),
        Kernel::Wyvill => iv(1.0).sub(x).square().mul(iv(9.0).sub(x.scale(4.0))).mul(ninth()),
        Kernel::Metaball => metaball_branches(
            s,
            || iv(1.0).sub(x.scale(3.0)),
            || iv(1.0).sub(x.sqrt()).square().scale(1.5),
        ),
        Kernel::Blinn => x.scale(-4.0).exp(),
    }
}

/// Rigorous enclosure of `dk/ds` at the exact value of `s >= 0` (untruncated).
fn dk_point(kernel: Kernel, s: f64) -> Interval {
    let x = iv(s);
    match kernel {
        // -2 (6 s - 11)(s - 1) / 9
        Kernel::Wyvill if s >= 1.0 => iv(0.0),
        Kernel::Wyvill => x.scale(6.0).sub(iv(11.0)).mul(x.sub(iv(1.0))).mul(ninth().scale(-2.0)),
        Kernel::Metaball => metaball_branches(
            s,
            || iv(-3.0),
            || {
                let r = x.sqrt();
                iv(-1.5).mul(iv(1.0).sub(r)).div(r)
            },
        ),
        Kernel::Blinn => x.scale(-4.0).exp().scale(-4.0),
    }
}

/// Enclosure of `k` over the `s`-interval `s` (k nonincreasing in s).
fn k_over(kernel: Kernel, s: Interval) -> Interval {
    Interval::new(k_point(kernel, s.hi).lo, k_point(kernel, s.lo.max(0.0)).hi)
}

/// Enclosure of `dk/ds` over the `s`-interval `s` (dk/ds nondecreasing in s).
fn dk_over(kernel: Kernel, s: Interval) -> Interval {
    Interval::new(dk_point(kernel, s.lo.max(0.0)).lo, dk_point(kernel, s.hi).hi)
}

/// Enclosure of `d2k/ds2 >= 0` over the `s`-interval `s`, including the
/// one-sided values at the breakpoints where it jumps (wyvill at `s = 1`,
/// metaball at `1/9` and `1`): wyvill `2/9 (17 - 12 s)` on `[0, 1)`,
/// metaball `0` on `[0, 1/9)` and `3/4 s^(-3/2)` on `(1/9, 1)`, blinn
/// `16 exp(-4 s)`, 0 beyond the support; each piece is nonincreasing.
fn d2k_over(kernel: Kernel, s: Interval) -> Interval {
    let (a, b) = (s.lo.max(0.0), s.hi);
    match kernel {
        Kernel::Wyvill => {
            let f = |t: f64| iv(17.0).sub(iv(t).scale(12.0)).mul(ninth().scale(2.0));
            let lo = if b < 1.0 { f(b).lo } else { 0.0 };
            let hi = if a < 1.0 { f(a).hi } else { 0.0 };
            Interval::new(lo, hi)
        }
        Kernel::Metaball => {
            let f = |t: f64| iv(0.75).div(iv(t).mul(iv(t).sqrt()));
            let (n_lo, n_hi) = (NINTH * (1.0 - 1e-15), NINTH * (1.0 + 1e-15));
            let lo = if a > n_hi && b < 1.0 { f(b).lo } else { 0.0 };
            let hi = if b < n_lo || a >= 1.0 { 0.0 } else { f(a.max(n_lo)).hi };
            Interval::new(lo, hi)
        }
        Kernel::Blinn => {
            let f = |t: f64| iv(t).scale(-4.0).exp().scale(16.0);
            Interval::new(f(b).lo, f(a).hi)
        }
    }
}

/// Upper bound of the slope magnitude `g(q) = 2 q |dk/ds(q^2)|` over the
/// `s = q^2` interval `s`, from the unimodality of `g` (peak at `s*`): its
/// value at `s.hi` if the range lies left of the peak, at `s.lo` if right of
/// it, else [`Kernel::max_slope`]. The margins around `s*` exceed the error
/// of its `f64` value by far.
fn slope_cap(kernel: Kernel, s: Interval) -> f64 {
    let g = |t: f64| {
        let t = t.max(0.0);
        iv(t).sqrt().mul(iv(dk_point(kernel, t).mag())).scale(2.0).hi
    };
    let peak = kernel.peak_s();
    let max = kernel.max_slope();
    if s.hi <= peak * (1.0 - 1e-12) {
        g(s.hi).min(max)
    } else if s.lo >= peak * (1.0 + 1e-12) {
        g(s.lo).min(max)
    } else {
        max
    }
}

/// One blob of a set.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Blob {
    /// Centre `c`.
    pub center: [f64; 3],
    /// Radius `R > 0` (the support radius for wyvill and metaball).
    pub radius: f64,
    /// Strength `w` (may be negative).
    pub strength: f64,
}

/// The largest magnitude of a blob's centre coordinates, strength and
/// radius, and the reciprocal of the smallest radius (so that `R^2`,
/// `1/R^2` and all sums stay finite).
pub const BLOB_LIMIT: f64 = 1e100;

impl Blob {
    /// Whether [`BlobSet::new`] accepts the blob: centre coordinates and
    /// strength finite with magnitude at most [`BLOB_LIMIT`], radius in
    /// `[1 / BLOB_LIMIT, BLOB_LIMIT]`.
    pub fn is_valid(&self) -> bool {
        Self::tame(self.strength) && self.center.iter().all(|&c| Self::tame(c)) && Self::radius_ok(self.radius)
    }

    /// Whether `v` may be a centre coordinate or a strength.
    pub fn tame(v: f64) -> bool {
        v.is_finite() && v.abs() <= BLOB_LIMIT
    }

    /// Whether `r` may be a radius.
    pub fn radius_ok(r: f64) -> bool {
        (1.0 / BLOB_LIMIT..=BLOB_LIMIT).contains(&r)
    }
}

/// Per-blob data read by the evaluation hot loop (sorted order).
#[derive(Clone, Copy, Debug)]
struct Packed {
    c: [f64; 3],
    inv_r2: f64,
    st: f64,
}

/// Per-blob data read by the box queries (sorted order).
#[derive(Clone, Copy, Debug)]
struct Exact {
    /// Enclosure of `1/R`.
    inv_r: Interval,
    /// Enclosure of `1/R^2`.
    inv_r2: Interval,
    /// Index into [`BlobSet::blobs`].
    orig: u32,
}

/// One level of the index: a uniform grid with its support and centre CSR
/// structures (see the module docs).
#[derive(Clone, Debug)]
struct Level {
    origin: [f64; 3],
    h: f64,
    inv_h: f64,
    dims: [usize; 3],
    /// Enlargement of cell boxes in the support test, per axis.
    slack: [f64; 3],
    /// Largest support radius (with margin) of the level's blobs.
    reach: f64,
    /// `center_start[cell]..center_start[cell + 1]`: the (sorted) blobs whose
    /// centre lies in the cell; absolute indices.
    center_start: Vec<u32>,
    /// `sup_items[sup_start[cell]..sup_start[cell + 1]]`: the blobs whose
    /// support meets the cell.
    sup_start: Vec<u32>,
    sup_items: Vec<u32>,
}

impl Level {
    /// The grid over `[lo, hi]` with cell size about `h0`, grown so that there
    /// are at most `32 n + 32768` cells.
    fn with_geometry(lo: [f64; 3], hi: [f64; 3], h0: f64, reach: f64, n: usize) -> Level {
        let cap = (32 * n + 32768) as f64;
        let mut h = h0;
        loop {
            let inv_h = 1.0 / h;
            let d: [f64; 3] = std::array::from_fn(|a| ((hi[a] - lo[a]) * inv_h).floor() + 1.0);
            let cells = d[0] * d[1] * d[2];
            if cells <= cap {
                let dims = d.map(|x| x as usize);
                let slack = std::array::from_fn(|a| 1e-6 * h + 1e-14 * (lo[a].abs() + hi[a].abs() + d[a] * h));
                return Level {
                    origin: lo,
                    h,
                    inv_h,
                    dims,
                    slack,
                    reach,
                    center_start: Vec::new(),
                    sup_start: Vec::new(),
                    sup_items: Vec::new(),
                };
            }
            h *= (cells / cap).cbrt() * 1.01;
        }
    }

    fn cells(&self) -> usize {
        self.dims[0] * self.dims[1] * self.dims[2]
    }

    /// Unclamped cell coordinate of `x` along axis `a` (monotone in `x`).
    #[inline(always)]
    fn coord(&self, x: f64, a: usize) -> f64 {
        ((x - self.origin[a]) * self.inv_h).floor()
    }

    #[inline(always)]
    fn cell_id(&self, i: [usize; 3]) -> usize {
        (i[2] * self.dims[1] + i[1]) * self.dims[0] + i[0]
    }

    /// The cell holding `v`, or `None` outside the grid.
    #[inline(always)]
    fn cell_of(&self, v: [f64; 3]) -> Option<usize> {
        let mut i = [0usize; 3];
        for a in 0..3 {
            let c = self.coord(v[a], a);
            if !(c >= 0.0 && c < self.dims[a] as f64) {
                return None;
            }
            i[a] = c as usize;
        }
        Some(self.cell_id(i))
    }

    /// Inclusive cell ranges per axis of the cells meeting `[lo, hi]`
    /// (clamped to the grid), or `None` if the box misses the grid.
    fn cell_range(&self, lo: [f64; 3], hi: [f64; 3]) -> Option<([usize; 3], [usize; 3])> {
        let mut i0 = [0usize; 3];
        let mut i1 = [0usize; 3];
        for a in 0..3 {
            let (c0, c1) = (self.coord(lo[a], a), self.coord(hi[a], a));
            let n = self.dims[a] as f64;
            if !(c1 >= 0.0 && c0 < n) {
                return None;
            }
            i0[a] = c0.max(0.0) as usize;
            i1[a] = c1.min(n - 1.0) as usize;
        }
        Some((i0, i1))
    }

    /// Calls `f` with every cell whose (slightly enlarged) box meets the ball
    /// of centre `c` and radius `r`.
    fn for_each_cell_meeting(&self, c: [f64; 3], r: f64, mut f: impl FnMut(usize)) {
        let lo = c.map(|x| (x - r).next_down());
        let hi = c.map(|x| (x + r).next_up());
        let Some((i0, i1)) = self.cell_range(lo, hi) else {
            return;
        };
        let gap = |i: usize, a: usize| {
            let lo = self.origin[a] + i as f64 * self.h - self.slack[a];
            let hi = self.origin[a] + (i + 1) as f64 * self.h + self.slack[a];
            (lo - c[a]).max(c[a] - hi).max(0.0)
        };
        for iz in i0[2]..=i1[2] {
            let dz = gap(iz, 2);
            for iy in i0[1]..=i1[1] {
                let dy = gap(iy, 1);
                for ix in i0[0]..=i1[0] {
                    let dx = gap(ix, 0);
                    if dx * dx + dy * dy + dz * dz <= r * r {
                        f(self.cell_id([ix, iy, iz]));
                    }
                }
            }
        }
    }
}

/// Upper bound of the Euclidean norm of the points of an interval vector.
fn norm_up(g: [Interval; 3]) -> f64 {
    g.iter().fold(iv(0.0), |acc, c| acc.add(iv(c.mag()).square())).sqrt().hi
}

/// Gradient bounds of a set over a box `centre + [-half, half]`, summed over
/// the blobs meeting it (Blinn truncation bound included).
struct GradBounds {
    /// Direct componentwise enclosure (see [`BlobSet::grad_range`]).
    naive: [Interval; 3],
    /// Enclosure of the gradient at the centre.
    mid: [Interval; 3],
    /// Interval Hessian over the box (symmetric).
    hess: [[Interval; 3]; 3],
    /// Sum of the blobs' slope bounds `m_i`.
    slope_sum: Interval,
    /// Half-widths of the box about its centre (rounded up).
    half: [f64; 3],
    /// Whether `mid` and `hess` were computed and are finite.
    centered: bool,
    /// Enclosure of the value (as [`BlobSet::range`]), summed in the same visit.
    value: Interval,
    /// Whether some blob's support meets the box.
    met: bool,
}

impl GradBounds {
    /// The direct enclosure intersected with the mean-value one.
    fn components(&self) -> [Interval; 3] {
        // With no blob met the centred form adds nothing to the tails.
        if !self.centered || !self.met {
            return self.naive;
        }
        std::array::from_fn(|j| {
            let mv = (0..3).fold(self.mid[j], |acc, l| {
                acc.add(self.hess[j][l].mul(Interval::new(-self.half[l], self.half[l])))
            });
            let n = self.naive[j];
            // Both contain every gradient component on the box: they meet.
            Interval::new(n.lo.max(mv.lo), n.hi.min(mv.hi))
        })
    }

    /// [`BlobSet::lipschitz`] from these bounds, given their `components`:
    /// the least of the three bounds. With no blob met only the Blinn
    /// tails remain (`[-t, t]` per component, slope sum `t`, vertex bound
    /// `sqrt 3 t`), and the slope sum is the answer without the vertices.
    fn lipschitz(&self, components: [Interval; 3]) -> f64 {
        if !self.met {
            return self.slope_sum.hi;
        }
        norm_up(components).min(self.slope_sum.hi).min(self.vertex_bound())
    }

    /// The mean-value vertex bound of [`BlobSet::lipschitz`].
    fn vertex_bound(&self) -> f64 {
        if !self.centered {
            return f64::INFINITY;
        }
        let hc: [[f64; 3]; 3] = self.hess.map(|row| row.map(|h| h.mid()));
        // e_j = sum_l Hr_jl r_l, with Hr_jl = |H_jl - Hc_jl| (rounded up).
        let e: [f64; 3] = std::array::from_fn(|j| {
            (0..3)
                .fold(iv(0.0), |acc, l| {
                    let hr = self.hess[j][l].sub(iv(hc[j][l])).mag();
                    acc.add(iv(hr).scale(self.half[l]))
                })
                .hi
        });
        // Columns Hc_l r_l; a vertex is base + sum_l +-col_l (negation is exact).
        let base: [Interval; 3] = std::array::from_fn(|j| self.mid[j].add(Interval::new(-e[j], e[j])));
        let col: [[Interval; 3]; 3] =
            std::array::from_fn(|l| std::array::from_fn(|j| iv(hc[j][l]).scale(self.half[l])));
        let mut best = 0.0f64;
        for corner in 0..8 {
            let w: [Interval; 3] = std::array::from_fn(|j| {
                (0..3).fold(base[j], |acc, l| {
                    let c = col[l][j];
                    acc.add(if corner >> l & 1 == 1 { c } else { c.neg() })
                })
            });
            let n = norm_up(w);
            if !n.is_finite() {
                return f64::INFINITY;
            }
            best = best.max(n);
        }
        best
    }
}

/// Size of a set's spatial index (diagnostics).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct IndexStats {
    /// Number of levels (radius classes).
    pub levels: usize,
    /// Total number of grid cells.
    pub cells: usize,
    /// Total number of support-list entries.
    pub entries: usize,
    /// Longest support list: the most blobs a point evaluation tests per level.
    pub max_list: usize,
}

/// A set of blobs with one kernel, indexed for evaluation and box queries.
#[derive(Clone)]
pub struct BlobSet {
    kernel: Kernel,
    blobs: Vec<Blob>,
    /// Hot data, sorted by level then by centre cell.
    packed: Vec<Packed>,
    /// Box-query data, same order as `packed`.
    exact: Vec<Exact>,
    levels: Vec<Level>,
    cutoff: f64,
    s_cut: f64,
    value_tail: f64,
    grad_tail: f64,
}

impl fmt::Debug for BlobSet {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("BlobSet")
            .field("kernel", &self.kernel)
            .field("len", &self.len())
            .field("cutoff", &self.cutoff)
            .field("index", &self.index_stats())
            .finish()
    }
}

/// Blinn cutoff and truncation bounds of a set (see the module docs).
/// The cutoff is the first whose error bounds are below `truncation`, or
/// both exactly 0.
fn blinn_cutoff(blobs: &[Blob], truncation: f64) -> (f64, f64, f64) {
    // Margin 1.001 covers the rounding of the sums and of `exp`.
    let sw: f64 = blobs.iter().map(|b| b.strength.abs()).sum::<f64>() * 1.001;
    let sg: f64 = blobs.iter().map(|b| b.strength.abs() / b.radius).sum::<f64>() * 1.001;
    let mut q = BLINN_MIN_CUTOFF;
    loop {
        let e = (-4.0 * q * q).exp();
        let (vt, gt) = (sw * e, sg * 8.0 * q * e);
        // exp underflows to 0 long before q = 40 for valid blobs.
        if (vt < truncation && gt < truncation) || (vt == 0.0 && gt == 0.0) || q >= 40.0 {
            return (q, vt, gt);
        }
        q += 0.25;
    }
}

/// True when `lo <= hi` on every axis (false with NaN).
fn box_ok(lo: [f64; 3], hi: [f64; 3]) -> bool {
    (0..3).all(|a| lo[a] <= hi[a])
}

impl BlobSet {
    /// Builds the set and its spatial index (linear time after a sort by
    /// radius class; 10 000 blobs take about a millisecond).
    ///
    /// # Panics
    ///
    /// If a blob is not [`Blob::is_valid`] (callers validate first), or if
    /// there are more than `2^31` blobs or index entries.
    pub fn new(kernel: Kernel, blobs: Vec<Blob>) -> Self {
        Self::truncated_at(kernel, blobs, BLINN_TRUNCATION)
    }

    /// As [`BlobSet::new`], but a Blinn term is dropped only where it is 0
    /// in `f64` (`exp(-4 q^2)` underflows beyond `q` of about 13.7), so the
    /// sum is the untruncated one. Fine for a few blobs (the kernel
    /// functions `blinn(v, R)` of the language); a large set pays for the
    /// longer reach in every lookup.
    pub fn untruncated(kernel: Kernel, blobs: Vec<Blob>) -> Self {
        Self::truncated_at(kernel, blobs, 0.0)
    }

    /// The set with a Blinn cutoff whose value and gradient errors are
    /// below `truncation` (or exactly 0 when it is 0).
    fn truncated_at(kernel: Kernel, blobs: Vec<Blob>, truncation: f64) -> Self {
        if let Some(b) = blobs.iter().find(|b| !b.is_valid()) {
            panic!("invalid blob {b:?}");
        }
        assert!(blobs.len() < 1 << 31, "too many blobs");
        let (cutoff, value_tail, grad_tail) = match kernel {
            Kernel::Blinn => blinn_cutoff(&blobs, truncation),
            Kernel::Wyvill | Kernel::Metaball => (1.0, 0.0, 0.0),
        };
        let reach = |b: &Blob| b.radius * cutoff * (1.0 + REACH_MARGIN);
        let rmin = blobs.iter().map(reach).fold(f64::INFINITY, f64::min);
        let class = |i: u32| (reach(&blobs[i as usize]) / rmin).log2().floor().max(0.0) as u32;
        let mut order: Vec<u32> = (0..blobs.len() as u32).collect();
        order.sort_by_cached_key(|&i| class(i));
        let mut set = BlobSet {
            kernel,
            blobs: Vec::new(),
            packed: Vec::with_capacity(blobs.len()),
            exact: Vec::with_capacity(blobs.len()),
            levels: Vec::new(),
            cutoff,
            s_cut: cutoff * cutoff,
            value_tail,
            grad_tail,
        };
        for members in order.chunk_by(|&a, &b| class(a) == class(b)) {
            set.add_level(members, &blobs, reach);
        }
        set.blobs = blobs;
        set
    }

    /// Appends the level of the blobs `members` (indices into `blobs`).
    fn add_level(&mut self, members: &[u32], blobs: &[Blob], reach: impl Fn(&Blob) -> f64) {
        let base = self.packed.len();
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        let mut rmax = 0.0f64;
        for &i in members {
            let b = &blobs[i as usize];
            let r = reach(b);
            rmax = rmax.max(r);
            for a in 0..3 {
                lo[a] = lo[a].min(b.center[a] - r);
                hi[a] = hi[a].max(b.center[a] + r);
            }
        }
        let mut rs: Vec<f64> = members.iter().map(|&i| reach(&blobs[i as usize])).collect();
        let mid = rs.len() / 2;
        let median = *rs.select_nth_unstable_by(mid, f64::total_cmp).1;
        let h = CELL_FACTOR * median;
        let mut level = Level::with_geometry(lo, hi, h, rmax, members.len());
        let cells = level.cells();

        // Centre grid: counting sort of the members by the cell of their centre.
        let clamped_cell = |v: [f64; 3]| {
            let i: [usize; 3] =
                std::array::from_fn(|a| level.coord(v[a], a).clamp(0.0, (level.dims[a] - 1) as f64) as usize);
            level.cell_id(i)
        };
        let cell_of_member: Vec<usize> = members
            .iter()
            .map(|&i| clamped_cell(blobs[i as usize].center))
            .collect();
        let mut start = vec![0usize; cells + 1];
        for &c in &cell_of_member {
            start[c + 1] += 1;
        }
        for c in 0..cells {
            start[c + 1] += start[c];
        }
        let mut cursor = start.clone();
        let mut sorted = vec![0u32; members.len()];
        for (&i, &c) in members.iter().zip(&cell_of_member) {
            sorted[cursor[c]] = i;
            cursor[c] += 1;
        }
        let mut reaches = Vec::with_capacity(members.len());
        for &i in &sorted {
            let b = &blobs[i as usize];
            self.packed.push(Packed {
                c: b.center,
                inv_r2: 1.0 / (b.radius * b.radius),
                st: b.strength,
            });
            self.exact.push(Exact {
                inv_r: iv(1.0).div(iv(b.radius)),
                inv_r2: iv(1.0).div(iv(b.radius).square()),
                orig: i,
            });
            reaches.push(reach(b));
        }
        level.center_start = start.iter().map(|&s| (s + base) as u32).collect();

        // Support grid: two passes (count, fill) over the cells each blob meets.
        let mut sup_start = vec![0usize; cells + 1];
        for (p, &r) in self.packed[base..].iter().zip(&reaches) {
            level.for_each_cell_meeting(p.c, r, |c| sup_start[c + 1] += 1);
        }
        for c in 0..cells {
            sup_start[c + 1] += sup_start[c];
        }
        assert!(sup_start[cells] < 1 << 31, "blob index too large");
        let mut cursor = sup_start.clone();
        let mut items = vec![0u32; sup_start[cells]];
        for (k, (p, &r)) in self.packed[base..].iter().zip(&reaches).enumerate() {
            level.for_each_cell_meeting(p.c, r, |c| {
                items[cursor[c]] = (base + k) as u32;
                cursor[c] += 1;
            });
        }
        level.sup_start = sup_start.iter().map(|&s| s as u32).collect();
        level.sup_items = items;
        self.levels.push(level);
    }

    /// Number of blobs.
    pub fn len(&self) -> usize {
        self.blobs.len()
    }

    /// True when the set has no blobs (then `B = 0`).
    pub fn is_empty(&self) -> bool {
        self.blobs.is_empty()
    }

    /// The set's kernel.
    pub fn kernel(&self) -> Kernel {
        self.kernel
    }

    /// The blobs, in the order given to [`BlobSet::new`].
    pub fn blobs(&self) -> &[Blob] {
        &self.blobs
    }

    /// Support radius in units of `R` actually used: 1 for wyvill and
    /// metaball, the Blinn cutoff `q_c >= 4` for blinn (see the module docs).
    pub fn cutoff(&self) -> f64 {
        self.cutoff
    }

    /// Bounds `(value, gradient)` on the difference between the truncated sum
    /// evaluated by [`BlobSet::value`] / [`BlobSet::value_grad`] and the exact
    /// Blinn sum: both below [`BLINN_TRUNCATION`]; `(0, 0)` for the other
    /// kernels, which have compact support.
    pub fn truncation(&self) -> (f64, f64) {
        (self.value_tail, self.grad_tail)
    }

    /// Size of the spatial index.
    pub fn index_stats(&self) -> IndexStats {
        let mut st = IndexStats {
            levels: self.levels.len(),
            cells: 0,
            entries: 0,
            max_list: 0,
        };
        for lv in &self.levels {
            st.cells += lv.cells();
            st.entries += lv.sup_items.len();
            let longest = lv.sup_start.windows(2).map(|w| w[1] - w[0]).max();
            st.max_list = st.max_list.max(longest.unwrap_or(0) as usize);
        }
        st
    }

    /// How many blobs a query near the blobs visits, on average: the mean
    /// support-list length over the index cells that have any, summed over
    /// the levels (the cost model of [`crate::lipschitz::JetEval::cost`]).
    pub fn mean_visits(&self) -> f64 {
        self.levels
            .iter()
            .map(|lv| {
                let lists = lv.sup_start.windows(2).map(|w| w[1] - w[0]).filter(|&n| n > 0);
                let (count, sum) = lists.fold((0u64, 0u64), |(c, s), n| (c + 1, s + u64::from(n)));
                if count == 0 {
                    0.0
                } else {
                    sum as f64 / count as f64
                }
            })
            .sum()
    }

    /// How many blobs' supports a box of `size` meets, on average over the
    /// boxes of that size tiling a region of `volume` that holds the blobs:
    /// a blob whose support spans `2 rho` meets about
    /// `prod_a (size_a + 2 rho) / size_a` of them. Unlike
    /// [`mean_visits`](Self::mean_visits) (a query near the blobs), this
    /// counts the empty boxes too, and shrinks with the boxes: the blob
    /// set's share of what a grid of local bounds costs. At most the number
    /// of blobs; `mean_visits` where `volume` is not positive.
    pub fn visits_per_box(&self, size: [f64; 3], volume: f64) -> f64 {
        if volume.is_nan() || volume <= 0.0 {
            return self.mean_visits();
        }
        let s = self.s_cut.sqrt();
        let met: f64 = self
            .blobs
            .iter()
            .map(|b| size.iter().map(|&h| h + 2.0 * s * b.radius).product::<f64>())
            .sum();
        (met / volume).min(self.len() as f64)
    }

    /// The blobs tested for a point in `cell` of `lv`.
    #[inline(always)]
    fn list(lv: &Level, cell: usize) -> &[u32] {
        &lv.sup_items[lv.sup_start[cell] as usize..lv.sup_start[cell + 1] as usize]
    }

    #[inline(always)]
    fn point_value<P: Profile>(&self, v: [f64; 3]) -> f64 {
        let s_cut = self.s_cut;
        let mut acc = 0.0;
        for lv in &self.levels {
            let Some(cell) = lv.cell_of(v) else {
                continue;
            };
            let term = |k: u32| {
                let p = &self.packed[k as usize];
                let (dx, dy, dz) = (v[0] - p.c[0], v[1] - p.c[1], v[2] - p.c[2]);
                let s = (dx * dx + dy * dy + dz * dz) * p.inv_r2;
                p.st * P::cut(s, s_cut)
            };
            // Four partial sums break the latency chain of the additions.
            let list = Self::list(lv, cell);
            let mut quads = list.chunks_exact(4);
            let mut part = [0.0; 4];
            for q in &mut quads {
                for (a, &k) in part.iter_mut().zip(q) {
                    *a += term(k);
                }
            }
            for &k in quads.remainder() {
                part[0] += term(k);
            }
            acc += (part[0] + part[1]) + (part[2] + part[3]);
        }
        acc
    }

    fn point_value_grad<P: Profile>(&self, v: [f64; 3]) -> (f64, [f64; 3]) {
        let mut acc = 0.0;
        let mut g = [0.0; 3];
        for lv in &self.levels {
            let Some(cell) = lv.cell_of(v) else {
                continue;
            };
            // The value is summed exactly as in `point_value` (same four
            // partial sums), so both return the same bits.
            let list = Self::list(lv, cell);
            let quads = list.len() - list.len() % 4;
            let mut part = [0.0; 4];
            for (i, &k) in list.iter().enumerate() {
                let p = &self.packed[k as usize];
                let d = [v[0] - p.c[0], v[1] - p.c[1], v[2] - p.c[2]];
                let s = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]) * p.inv_r2;
                let (kv, dk) = if s < self.s_cut { P::k_dk(s) } else { (0.0, 0.0) };
                part[if i < quads { i % 4 } else { 0 }] += p.st * kv;
                let f = 2.0 * p.st * dk * p.inv_r2;
                for a in 0..3 {
                    g[a] += f * d[a];
                }
            }
            acc += (part[0] + part[1]) + (part[2] + part[3]);
        }
        (acc, g)
    }

    fn batch<P: Profile>(&self, xs: &[f64], ys: &[f64], zs: &[f64], out: &mut [f64]) {
        for (((o, &x), &y), &z) in out.iter_mut().zip(xs).zip(ys).zip(zs) {
            *o = self.point_value::<P>([x, y, z]);
        }
    }

    /// `B(v)` (Blinn truncated at [`BlobSet::cutoff`]); 0 outside all supports.
    pub fn value(&self, v: [f64; 3]) -> f64 {
        match self.kernel {
            Kernel::Wyvill => self.point_value::<Wy>(v),
            Kernel::Metaball => self.point_value::<Mb>(v),
            Kernel::Blinn => self.point_value::<Bl>(v),
        }
    }

    /// `B(v)` and its gradient `sum_i w_i dk/ds(s_i) 2 (v - c_i) / R_i^2`.
    pub fn value_grad(&self, v: [f64; 3]) -> (f64, [f64; 3]) {
        match self.kernel {
            Kernel::Wyvill => self.point_value_grad::<Wy>(v),
            Kernel::Metaball => self.point_value_grad::<Mb>(v),
            Kernel::Blinn => self.point_value_grad::<Bl>(v),
        }
    }

    /// `out[i] = B(xs[i], ys[i], zs[i])`, identical to [`BlobSet::value`]. No
    /// allocation; each point tests only its cell's list in each level.
    ///
    /// # Panics
    ///
    /// If the four slices do not have the same length.
    pub fn eval_batch(&self, xs: &[f64], ys: &[f64], zs: &[f64], out: &mut [f64]) {
        assert!(
            xs.len() == out.len() && ys.len() == out.len() && zs.len() == out.len(),
            "eval_batch: slices of different lengths"
        );
        match self.kernel {
            Kernel::Wyvill => self.batch::<Wy>(xs, ys, zs, out),
            Kernel::Metaball => self.batch::<Mb>(xs, ys, zs, out),
            Kernel::Blinn => self.batch::<Bl>(xs, ys, zs, out),
        }
    }

    /// Calls `f(k, x, s)` for every blob `k` (sorted index) that may meet the
    /// box `[lo, hi]` (`lo <= hi`), with `x[a]` the interval of `v_a - c_a`
    /// and `s` the enclosure of `|v - c|^2 / R^2` over the box, whenever
    /// `s.lo` is below the cutoff. Every blob whose support meets the box is
    /// visited exactly once: its centre lies within the level's largest
    /// support radius of the box, and cell coordinates are monotone.
    fn visit(&self, lo: [f64; 3], hi: [f64; 3], mut f: impl FnMut(usize, [Interval; 3], Interval)) {
        self.visit_until(lo, hi, |k, x, s| {
            f(k, x, s);
            ControlFlow::Continue(())
        });
    }

    /// [`visit`](Self::visit) until `f` breaks; true if it did.
    fn visit_until(
        &self,
        lo: [f64; 3],
        hi: [f64; 3],
        mut f: impl FnMut(usize, [Interval; 3], Interval) -> ControlFlow<()>,
    ) -> bool {
        let bx: [Interval; 3] = std::array::from_fn(|a| Interval::new(lo[a], hi[a]));
        for lv in &self.levels {
            let elo = lo.map(|x| (x - lv.reach).next_down());
            let ehi = hi.map(|x| (x + lv.reach).next_up());
            let Some((i0, i1)) = lv.cell_range(elo, ehi) else {
                continue;
            };
            for iz in i0[2]..=i1[2] {
                for iy in i0[1]..=i1[1] {
                    // A row of cells is one contiguous range of blobs.
                    let first = lv.center_start[lv.cell_id([i0[0], iy, iz])] as usize;
                    let last = lv.center_start[lv.cell_id([i1[0], iy, iz]) + 1] as usize;
                    for k in first..last {
                        let c = self.packed[k].c;
                        // Cheap rejection in f64: its relative error (< 1e-15)
                        // is far below the margin, so a rejected blob's support
                        // misses the box.
                        let d2: f64 = (0..3).map(|a| (lo[a] - c[a]).max(c[a] - hi[a]).max(0.0).powi(2)).sum();
                        if d2 * self.packed[k].inv_r2 > self.s_cut * (1.0 + 1e-9) {
                            continue;
                        }
                        let x: [Interval; 3] = std::array::from_fn(|a| bx[a].sub(iv(c[a])));
                        let s = x[0]
                            .square()
                            .add(x[1].square())
                            .add(x[2].square())
                            .mul(self.exact[k].inv_r2);
                        if s.lo < self.s_cut && f(k, x, s).is_break() {
                            return true;
                        }
                    }
                }
            }
        }
        false
    }

    /// Sound enclosure of `B` over the box `[lo, hi]`: the sum over blobs
    /// whose support meets the box of `w [k(s_max), k(s_min)]` (k is
    /// nonincreasing in `s`; `s_min`, `s_max` are the outward-rounded extreme
    /// squared distances from the box to the centre over `R^2`), widened by
    /// the Blinn truncation bound. Encloses both the exact and the truncated
    /// Blinn sums. The whole line if the box is inverted or NaN.
    pub fn range(&self, lo: [f64; 3], hi: [f64; 3]) -> Interval {
        if !box_ok(lo, hi) {
            return Interval::entire();
        }
        let mut acc = iv(0.0);
        self.visit(lo, hi, |k, _, s| {
            acc = acc.add(k_over(self.kernel, s).scale(self.packed[k].st));
        });
        if self.value_tail > 0.0 {
            acc = acc.add(Interval::new(-self.value_tail, self.value_tail));
        }
        acc
    }

    /// Accumulates the gradient bounds of the blobs meeting the box
    /// `[lo, hi]` (see [`GradBounds`]).
    fn grad_bounds(&self, lo: [f64; 3], hi: [f64; 3]) -> GradBounds {
        let finite = lo.iter().chain(&hi).all(|v| v.is_finite());
        let center: [f64; 3] = std::array::from_fn(|a| 0.5 * lo[a] + 0.5 * hi[a]);
        let half: [f64; 3] = std::array::from_fn(|a| {
            let (l, h) = (iv(center[a]).sub(iv(lo[a])), iv(hi[a]).sub(iv(center[a])));
            l.hi.max(h.hi)
        });
        let mut gb = GradBounds {
            naive: [iv(0.0); 3],
            mid: [iv(0.0); 3],
            hess: [[iv(0.0); 3]; 3],
            slope_sum: iv(0.0),
            half,
            centered: finite,
            value: iv(0.0),
            met: false,
        };
        let kernel = self.kernel;
        self.visit(lo, hi, |k, x, s| {
            let (p, e) = (&self.packed[k], &self.exact[k]);
            gb.met = true;
            gb.value = gb.value.add(k_over(kernel, s).scale(p.st));
            // Slope bound m_i = |w| g_i / R.
            let m = e.inv_r.scale(slope_cap(kernel, s)).scale(p.st.abs()).hi;
            gb.slope_sum = gb.slope_sum.add(iv(m));
            // grad_i = F dk/ds x with F = 2 w / R^2; the direct enclosure is
            // clipped to the slope bound.
            let f = e.inv_r2.scale(2.0 * p.st);
            let fd = f.mul(dk_over(kernel, s));
            for (n, &xa) in gb.naive.iter_mut().zip(&x) {
                let c = fd.mul(xa);
                *n = n.add(Interval::new(c.lo.max(-m), c.hi.min(m)));
            }
            if !finite {
                return;
            }
            // Gradient at the centre, and the Hessian
            // F (dk/ds I + d2k/ds2 2 x x^T / R^2) over the box.
            let xm: [Interval; 3] = std::array::from_fn(|a| iv(center[a]).sub(iv(p.c[a])));
            let sm = xm[0].square().add(xm[1].square()).add(xm[2].square()).mul(e.inv_r2);
            let fm = f.mul(dk_over(kernel, sm));
            let f2 = f.mul(d2k_over(kernel, s)).mul(e.inv_r2).scale(2.0);
            for j in 0..3 {
                gb.mid[j] = gb.mid[j].add(fm.mul(xm[j]));
                gb.hess[j][j] = gb.hess[j][j].add(f2.mul(x[j].square()).add(fd));
                for l in j + 1..3 {
                    gb.hess[j][l] = gb.hess[j][l].add(f2.mul(x[j].mul(x[l])));
                }
            }
        });
        for j in 0..3 {
            for l in 0..j {
                gb.hess[j][l] = gb.hess[l][j];
            }
        }
        // Huge boxes can overflow the Hessian (and `inf - inf` would give NaN
        // ends): use the centred form only when everything is finite.
        let all_finite =
            gb.hess.iter().flatten().chain(&gb.mid).all(|h| h.is_finite()) && gb.half.iter().all(|h| h.is_finite());
        gb.centered &= all_finite;
        if self.value_tail > 0.0 {
            gb.value = gb.value.add(Interval::new(-self.value_tail, self.value_tail));
        }
        if self.grad_tail > 0.0 {
            gb.slope_sum = gb.slope_sum.add(iv(self.grad_tail));
            let t = Interval::new(-self.grad_tail, self.grad_tail);
            gb.naive = gb.naive.map(|c| c.add(t));
            gb.mid = gb.mid.map(|c| c.add(t));
        }
        gb
    }

    /// Sound enclosure of each gradient component over the box: the
    /// intersection of two enclosures, each summed over the blobs meeting the
    /// box componentwise (so that opposite gradients of neighbouring blobs
    /// partly cancel) and widened by the Blinn gradient truncation bound.
    ///
    /// * Direct: per blob, `grad = w dk/ds(s) 2 (v - c) / R^2`, enclosed by
    ///   `w [dk/ds(s_min), dk/ds(s_max)] 2 / R^2 (box_a - c_a)` (dk/ds is
    ///   nondecreasing in `s`) and clipped to the blob's slope bound `+-m_i`
    ///   of [`BlobSet::lipschitz`]. Width `O(box size)`.
    /// * Mean value: `grad(centre) + H (box - centre)`, with `H` the interval
    ///   Hessian `sum_i 2 w_i / R_i^2 (dk/ds I + d2k/ds2 2 x x^T / R_i^2)` over
    ///   the box, `x = v - c_i` (`grad` is continuous and piecewise C1, so the
    ///   mean value theorem holds with `H` in the hull of the one-sided
    ///   Hessians where `d2k/ds2` jumps).
    ///
    /// All components are the whole line if the box is inverted or NaN.
    pub fn grad_range(&self, lo: [f64; 3], hi: [f64; 3]) -> [Interval; 3] {
        if !box_ok(lo, hi) {
            return [Interval::entire(); 3];
        }
        self.grad_bounds(lo, hi).components()
    }

    /// Sound bound of `|grad B|` over the box (hence a Lipschitz constant of
    /// `B` on it, `B` being C1): the smallest of
    ///
    /// * the Euclidean norm of the magnitudes of [`BlobSet::grad_range`];
    /// * `sum_i m_i` over the blobs meeting the box, `m_i = |w_i| g_i / R_i`,
    ///   where `g_i` is the largest slope `2 q |dk/ds(q^2)|` over the blob's
    ///   `q`-range on the box (the slope is unimodal in `q`, so this is its
    ///   value at the end of the range nearest the peak, or
    ///   [`Kernel::max_slope`] if the range holds the peak), plus the Blinn
    ///   gradient truncation bound;
    /// * the mean-value bound: with `H = Hc + [-Hr, Hr]` and `delta = v -
    ///   centre` in `[-r, r]`, `grad(v)` lies in the box
    ///   `grad(centre) + Hc delta + [-Hr r, Hr r]`, whose largest norm is a
    ///   convex function of `delta`, so its maximum over the 8 vertices
    ///   `delta = (+-r_x, +-r_y, +-r_z)` bounds `|grad|` on the box. It is
    ///   exact to first order in the box size (the error is `O(r^2)`), so
    ///   the bound approaches `max |grad|` quickly as boxes shrink.
    ///
    /// Infinite if the box is inverted or NaN.
    pub fn lipschitz(&self, lo: [f64; 3], hi: [f64; 3]) -> f64 {
        if !box_ok(lo, hi) {
            return f64::INFINITY;
        }
        let gb = self.grad_bounds(lo, hi);
        gb.lipschitz(gb.components())
    }

    /// [`range`](Self::range), [`grad_range`](Self::grad_range) and
    /// [`lipschitz`](Self::lipschitz) over the box at once, the same values
    /// from one visit of the blobs meeting it instead of three (what an
    /// interval jet of a blob set needs).
    pub fn box_bounds(&self, lo: [f64; 3], hi: [f64; 3]) -> (Interval, [Interval; 3], f64) {
        if !box_ok(lo, hi) {
            return (Interval::entire(), [Interval::entire(); 3], f64::INFINITY);
        }
        let gb = self.grad_bounds(lo, hi);
        let g = gb.components();
        (gb.value, g, gb.lipschitz(g))
    }

    /// Whether some blob's support meets the box `[lo, hi]`: exactly when
    /// [`blobs_meeting`](Self::blobs_meeting) would list one, found without
    /// listing them (the first one ends the search).
    pub fn meets_any(&self, lo: [f64; 3], hi: [f64; 3]) -> bool {
        if !box_ok(lo, hi) {
            return !self.is_empty();
        }
        self.visit_until(lo, hi, |_, _, _| ControlFlow::Break(()))
    }

    /// Writes into `out` (cleared first), in increasing order, the indices
    /// (into [`BlobSet::blobs`]) of the blobs whose support meets the box
    /// `[lo, hi]`; blobs that miss it only within rounding may be included,
    /// never a blob that meets it left out. Every blob if the box is inverted
    /// or NaN.
    pub fn blobs_meeting(&self, lo: [f64; 3], hi: [f64; 3], out: &mut Vec<u32>) {
        out.clear();
        if !box_ok(lo, hi) {
            out.extend(0..self.len() as u32);
            return;
        }
        self.visit(lo, hi, |k, _, _| out.push(self.exact[k].orig));
        out.sort_unstable();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::time::Instant;

    const KERNELS: [Kernel; 3] = [Kernel::Wyvill, Kernel::Blinn, Kernel::Metaball];

    /// SplitMix64.
    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> u64 {
            self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            z ^ (z >> 31)
        }
        fn uniform(&mut self, a: f64, b: f64) -> f64 {
            a + (b - a) * ((self.next() >> 11) as f64 / (1u64 << 53) as f64)
        }
        fn point(&mut self, a: f64, b: f64) -> [f64; 3] {
            [self.uniform(a, b), self.uniform(a, b), self.uniform(a, b)]
        }
    }

    /// `n` blobs with centres in `[-1, 1]^3`, radii `10^[lr0, lr1]`,
    /// strengths in `[-1, 1.5]`.
    fn random_blobs(rng: &mut Rng, n: usize, lr0: f64, lr1: f64) -> Vec<Blob> {
        (0..n)
            .map(|_| Blob {
                center: rng.point(-1.0, 1.0),
                radius: 10f64.powf(rng.uniform(lr0, lr1)),
                strength: rng.uniform(-1.0, 1.5),
            })
            .collect()
    }

    /// Brute-force sum over all blobs, truncated like the set, and the sum of
    /// the terms' magnitudes.
    fn brute(set: &BlobSet, v: [f64; 3]) -> (f64, f64) {
        let (mut sum, mut mag) = (0.0, 0.0);
        for b in set.blobs() {
            let q = dist(v, b.center) / b.radius;
            if q < set.cutoff() {
                let t = b.strength * set.kernel().value(q);
                sum += t;
                mag += t.abs();
            }
        }
        (sum, mag)
    }

    /// Exact (untruncated) value and gradient, brute force in `q`.
    fn exact(set: &BlobSet, v: [f64; 3]) -> (f64, [f64; 3]) {
        let (mut sum, mut g) = (0.0, [0.0; 3]);
        for b in set.blobs() {
            let d = dist(v, b.center);
            let q = d / b.radius;
            sum += b.strength * set.kernel().value(q);
            if d > 0.0 {
                let f = b.strength * set.kernel().slope(q) / (b.radius * d);
                for a in 0..3 {
                    g[a] += f * (v[a] - b.center[a]);
                }
            }
        }
        (sum, g)
    }

    fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
    }

    fn norm(g: [f64; 3]) -> f64 {
        (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt()
    }

    #[test]
    fn names_round_trip() {
        for k in KERNELS {
            assert_eq!(Kernel::from_name(k.name()), Some(k));
        }
        assert_eq!(Kernel::from_name("gauss"), None);
    }

    #[test]
    fn kernels_match_language_formulas() {
        for i in 0..=3000 {
            let q = i as f64 * 0.0005;
            let wy = if q < 1.0 {
                1.0 - 4.0 / 9.0 * q.powi(6) + 17.0 / 9.0 * q.powi(4) - 22.0 / 9.0 * q.powi(2)
            } else {
                0.0
            };
            let mb = if q <= 1.0 / 3.0 {
                1.0 - 3.0 * q * q
            } else if q <= 1.0 {
                1.5 * (1.0 - q).powi(2)
            } else {
                0.0
            };
            let bl = (-4.0 * q * q).exp();
            assert!((Kernel::Wyvill.value(q) - wy).abs() < 1e-14, "wyvill {q}");
            assert!((Kernel::Metaball.value(q) - mb).abs() < 1e-14, "metaball {q}");
            assert!((Kernel::Blinn.value(q) - bl).abs() < 1e-14, "blinn {q}");
            // The rigorous point enclosures hold the formulas too.
            for (k, want) in [(Kernel::Wyvill, wy), (Kernel::Metaball, mb), (Kernel::Blinn, bl)] {
                let e = k_point(k, q * q);
                assert!(e.lo - 1e-14 <= want && want <= e.hi + 1e-14, "{k:?} {q} {e}");
                assert!(e.width() < 1e-14);
            }
        }
        assert_eq!(Kernel::Wyvill.value(0.0), 1.0);
        assert_eq!(Kernel::Metaball.value(1.0), 0.0);
        assert_eq!(Kernel::Wyvill.value(1.0), 0.0);
    }

    #[test]
    fn slopes_are_derivatives_and_enclosed() {
        for k in KERNELS {
            for i in 1..4000 {
                let q = i as f64 * 0.0003 + 1e-4;
                let h = 1e-6;
                let fd = (k.value(q + h) - k.value(q - h)) / (2.0 * h);
                assert!((fd - k.slope(q)).abs() < 1e-5, "{k:?} q {q}: {fd} vs {}", k.slope(q));
                let e = dk_point(k, q * q);
                let ds = k.profile_ds(q * q);
                assert!(e.lo - 1e-13 <= ds && ds <= e.hi + 1e-13, "{k:?} {q}");
            }
        }
    }

    #[test]
    fn monotone_in_s() {
        for k in KERNELS {
            let top = if k == Kernel::Blinn { 20.0 } else { 1.5 };
            let n = 200_000;
            let (mut pk, mut pd) = (k.profile(0.0), k.profile_ds(0.0));
            for i in 1..=n {
                let s = top * i as f64 / n as f64;
                let (kv, d) = (k.profile(s), k.profile_ds(s));
                assert!(d <= 0.0, "{k:?} dk/ds({s}) = {d} > 0");
                assert!(kv <= pk + 1e-15, "{k:?} k increases at {s}");
                assert!(d >= pd - 1e-12, "{k:?} dk/ds decreases at {s}: {pd} -> {d}");
                (pk, pd) = (kv, d);
            }
        }
    }

    #[test]
    fn kernels_are_c1_and_c2_where_documented() {
        let second = |k: Kernel, q: f64, e: f64| (k.slope(q + e) - k.slope(q)) / e;
        // (kernel, breakpoint, C2 there?)
        let cases = [
            (Kernel::Wyvill, 1.0 / 3.0, true),
            (Kernel::Wyvill, 1.0, false),
            (Kernel::Metaball, 1.0 / 3.0, false),
            (Kernel::Metaball, 1.0, false),
            (Kernel::Blinn, 1.0 / 3.0, true),
            (Kernel::Blinn, 1.0, true),
        ];
        for (k, q0, c2) in cases {
            let e = 1e-8;
            assert!((k.value(q0 + e) - k.value(q0 - e)).abs() < 1e-7, "{k:?} C0 at {q0}");
            assert!((k.slope(q0 + e) - k.slope(q0 - e)).abs() < 1e-6, "{k:?} C1 at {q0}");
            let e = 1e-5;
            let left = second(k, q0 - 2.0 * e, e);
            let right = second(k, q0 + e, e);
            let jump = (right - left).abs();
            if c2 {
                assert!(jump < 1e-2, "{k:?} should be C2 at {q0}: jump {jump}");
            } else {
                assert!(jump > 1.0, "{k:?} should not be C2 at {q0}: jump {jump}");
            }
        }
        // The documented jumps: wyvill 40/9 at 1, metaball -6 | 3 and 3 | 0.
        let e = 1e-6;
        let wy = second(Kernel::Wyvill, 1.0 - 2.0 * e, e);
        assert!((wy - 40.0 / 9.0).abs() < 1e-3, "{wy}");
        let mb = second(Kernel::Metaball, 1.0 / 3.0 - 2.0 * e, e);
        assert!((mb + 6.0).abs() < 1e-3, "{mb}");
        let mb = second(Kernel::Metaball, 1.0 / 3.0 + e, e);
        assert!((mb - 3.0).abs() < 1e-3, "{mb}");
    }

    #[test]
    fn max_slopes_match_dense_sampling() {
        // Exact suprema (40 digits computed with mpmath), and q*.
        let exact = [
            (Kernel::Wyvill, 1.583_429_747_740_170_6, 0.503_470_284_850_612_9),
            (Kernel::Blinn, 1.715_527_769_921_413_6, 0.353_553_390_593_273_8),
            (Kernel::Metaball, 2.0, 1.0 / 3.0),
        ];
        for (k, sup, qstar) in exact {
            let n = 2_000_000;
            let (mut best, mut at) = (0.0f64, 0.0);
            for i in 0..=n {
                let q = k.support() * i as f64 / n as f64;
                let g = k.slope(q).abs();
                assert!(g <= k.max_slope(), "{k:?}: slope {g} at {q} above max_slope");
                if g > best {
                    (best, at) = (g, q);
                }
            }
            assert!(
                (best - k.max_slope()).abs() < 1e-6,
                "{k:?}: {best} vs {}",
                k.max_slope()
            );
            assert!((at - qstar).abs() < 1e-5, "{k:?}: peak at {at}, want {qstar}");
            assert!((k.peak() - qstar).abs() < 1e-12, "{k:?} peak()");
            assert!(k.max_slope() >= sup && k.max_slope() - sup < 1e-13, "{k:?}");
        }
        // Derived closed forms.
        let s = (51.0 - 1281f64.sqrt()) / 60.0;
        assert!((s - WYVILL_PEAK_S).abs() < 1e-16);
        let w = 8.0 / 45.0 * s.sqrt() * (22.0 - 17.0 * s);
        assert!((w - 1.583_429_747_740_170_6).abs() < 1e-14);
        assert!(((8.0 / std::f64::consts::E).sqrt() - 1.715_527_769_921_413_6).abs() < 1e-14);
    }

    #[test]
    fn slope_cap_bounds_sampled_slopes() {
        let mut rng = Rng(11);
        for k in KERNELS {
            for _ in 0..2000 {
                let a = rng.uniform(0.0, 1.2);
                let b = a + rng.uniform(0.0, 0.3).powi(2);
                // Outward-rounded, as the box queries make them.
                let s = Interval::new((a * a).next_down(), (b * b).next_up());
                let cap = slope_cap(k, s);
                for j in 0..=20 {
                    let q = a + (b - a) * j as f64 / 20.0;
                    let g = k.slope(q).abs();
                    // (f64 slopes carry ~1e-16 absolute rounding)
                    let tol = cap * 1e-14 + 1e-15;
                    assert!(g <= cap + tol, "{k:?} [{a}, {b}] at {q}: {g} > {cap}");
                }
            }
        }
    }

    #[test]
    fn mean_visits_counts_blobs_near_a_query() {
        let row = |gap: f64| {
            let blobs = (0..20)
                .map(|i| Blob {
                    center: [i as f64 * gap, 0.0, 0.0],
                    radius: 0.5,
                    strength: 1.0,
                })
                .collect();
            BlobSet::new(Kernel::Wyvill, blobs).mean_visits()
        };
        // Far apart, a query near one blob meets about one; packed at a
        // tenth of their radius, about ten.
        let (apart, packed) = (row(10.0), row(0.05));
        assert!((1.0..3.0).contains(&apart), "{apart}");
        assert!(packed > 3.0 * apart, "{packed} vs {apart}");
        assert_eq!(BlobSet::new(Kernel::Wyvill, vec![]).mean_visits(), 0.0);
    }

    #[test]
    fn empty_set() {
        for k in KERNELS {
            let set = BlobSet::new(k, vec![]);
            assert!(set.is_empty());
            assert_eq!(set.len(), 0);
            assert_eq!(set.value([0.0; 3]), 0.0);
            assert_eq!(set.value_grad([1.0; 3]), (0.0, [0.0; 3]));
            let mut out = [1.0; 2];
            set.eval_batch(&[0.0, 1.0], &[0.0, 1.0], &[0.0, 1.0], &mut out);
            assert_eq!(out, [0.0, 0.0]);
            assert_eq!(set.range([-1.0; 3], [1.0; 3]), Interval::point(0.0));
            assert_eq!(set.grad_range([-1.0; 3], [1.0; 3]), [Interval::point(0.0); 3]);
            assert_eq!(set.lipschitz([-1.0; 3], [1.0; 3]), 0.0);
            let mut ids = vec![7];
            set.blobs_meeting([-1.0; 3], [1.0; 3], &mut ids);
            assert!(ids.is_empty());
            assert_eq!(set.index_stats().levels, 0);
        }
    }

    #[test]
    fn boxes_out_of_every_support_take_the_short_path() {
        // No support meets the box: the short path of the gradient bounds
        // must give what the full one would (with the Blinn tails nonzero),
        // the same from `box_bounds` as from the three separate bounds.
        let blobs = vec![Blob {
            center: [0.0; 3],
            radius: 0.5,
            strength: 2.0,
        }];
        for k in KERNELS {
            let set = BlobSet::new(k, blobs.clone());
            let (lo, hi) = ([5.0, 5.0, 5.0], [6.0, 6.5, 7.0]);
            let (v, g, lip) = set.box_bounds(lo, hi);
            assert_eq!(v, set.range(lo, hi));
            assert_eq!(g, set.grad_range(lo, hi));
            assert_eq!(lip.to_bits(), set.lipschitz(lo, hi).to_bits(), "{k:?}");
            // What the full path gives: the tails, and the least of the
            // bounds `t` (norm and vertex bound `sqrt 3 t`).
            let (vt, t) = set.truncation();
            let tail = |t: f64| {
                if t > 0.0 {
                    Interval::new(-t, t)
                } else {
                    Interval::point(0.0)
                }
            };
            assert_eq!((v, g, lip), (tail(vt), [tail(t); 3], t), "{k:?}");
            assert!(lip < 1e-15 && v.mag() < 1e-15);
            assert!(!set.meets_any(lo, hi) && set.meets_any([-0.1; 3], [0.1; 3]));
        }
    }

    #[test]
    fn unbounded_and_degenerate_boxes() {
        let mut rng = Rng(9);
        for k in KERNELS {
            let set = BlobSet::new(k, random_blobs(&mut rng, 20, -0.7, -0.2));
            let (lo, hi) = ([f64::NEG_INFINITY; 3], [f64::INFINITY; 3]);
            let r = set.range(lo, hi);
            let g = set.grad_range(lo, hi);
            let lip = set.lipschitz(lo, hi);
            let sum: f64 = set
                .blobs()
                .iter()
                .map(|b| b.strength.abs() * k.max_slope() / b.radius)
                .sum();
            assert!(r.is_finite() && lip.is_finite() && lip <= sum * 1.000_001 + 1e-12);
            let mut ids = Vec::new();
            set.blobs_meeting(lo, hi, &mut ids);
            assert_eq!(ids.len(), set.len());
            for _ in 0..200 {
                let p = rng.point(-2.0, 2.0);
                let (v, gv) = set.value_grad(p);
                assert!(r.contains(v));
                assert!((0..3).all(|a| g[a].contains(gv[a])));
                assert!(norm(gv) <= lip);
                // A point box.
                let gp = set.grad_range(p, p);
                assert!((0..3).all(|a| gp[a].contains(gv[a]) && gp[a].width() < 1e-9 * (1.0 + sum)));
                assert!(set.range(p, p).contains(v));
                assert!(set.lipschitz(p, p) >= norm(gv));
            }
            // A huge finite box.
            let (lo, hi) = ([-1e200; 3], [1e200; 3]);
            let lip = set.lipschitz(lo, hi);
            let g = set.grad_range(lo, hi);
            assert!(lip.is_finite() && lip <= sum * 1.000_001 + 1e-12);
            for _ in 0..50 {
                let (_, gv) = set.value_grad(rng.point(-2.0, 2.0));
                assert!(norm(gv) <= lip && (0..3).all(|a| g[a].contains(gv[a])));
            }
            let nan = [f64::NAN, 0.0, 0.0];
            assert_eq!(set.range(nan, [1.0; 3]), Interval::entire());
            assert_eq!(set.lipschitz([1.0; 3], [0.0; 3]), f64::INFINITY);
        }
    }

    #[test]
    #[should_panic(expected = "invalid blob")]
    fn invalid_blob_is_rejected() {
        let b = Blob {
            center: [0.0; 3],
            radius: 0.0,
            strength: 1.0,
        };
        assert!(!b.is_valid());
        BlobSet::new(Kernel::Wyvill, vec![b]);
    }

    /// Random sets: uniform radii, radii over 2.5 decades, and outliers (a far
    /// blob, a huge blob, two blobs at the same centre).
    fn test_sets(rng: &mut Rng, k: Kernel) -> Vec<BlobSet> {
        let mut mixed = random_blobs(rng, 300, -2.0, 0.5);
        mixed.push(Blob {
            center: [40.0, -3.0, 2.0],
            radius: 0.2,
            strength: 2.0,
        });
        mixed.push(Blob {
            center: [0.0, 0.5, 0.0],
            radius: 6.0,
            strength: -0.5,
        });
        mixed.push(mixed[0]);
        vec![
            BlobSet::new(k, random_blobs(rng, 200, -0.7, -0.5)),
            BlobSet::new(k, mixed),
            BlobSet::new(k, random_blobs(rng, 1, -0.3, -0.3)),
        ]
    }

    #[test]
    fn index_matches_brute_force() {
        let mut rng = Rng(1);
        for k in KERNELS {
            for set in test_sets(&mut rng, k) {
                let mut pts: Vec<[f64; 3]> = (0..3000).map(|_| rng.point(-3.0, 3.0)).collect();
                pts.extend((0..200).map(|_| rng.point(-60.0, 60.0)));
                pts.extend(set.blobs().iter().take(20).map(|b| b.center));
                pts.push([40.1, -3.0, 2.0]);
                let xs: Vec<f64> = pts.iter().map(|p| p[0]).collect();
                let ys: Vec<f64> = pts.iter().map(|p| p[1]).collect();
                let zs: Vec<f64> = pts.iter().map(|p| p[2]).collect();
                let mut out = vec![f64::NAN; pts.len()];
                set.eval_batch(&xs, &ys, &zs, &mut out);
                let mut nonzero = 0;
                for (p, &o) in pts.iter().zip(&out) {
                    let v = set.value(*p);
                    assert_eq!(o.to_bits(), v.to_bits(), "batch vs value at {p:?}");
                    assert_eq!(set.value_grad(*p).0.to_bits(), v.to_bits());
                    let (b, mag) = brute(&set, *p);
                    assert!((v - b).abs() <= 1e-13 * (1.0 + mag), "{k:?} {p:?}: {v} vs {b}");
                    let (e, _) = exact(&set, *p);
                    assert!((v - e).abs() <= 1e-13 * (1.0 + mag) + set.truncation().0);
                    nonzero += usize::from(v != 0.0);
                }
                assert!(nonzero > 5, "{k:?}: test points miss the set");
            }
        }
    }

    #[test]
    fn value_grad_matches_finite_differences() {
        let mut rng = Rng(2);
        for k in KERNELS {
            for set in test_sets(&mut rng, k).into_iter().skip(1) {
                // |d2B/dv2| <= sum |w| 10 / R^2 bounds the central-difference error.
                let c2: f64 = set
                    .blobs()
                    .iter()
                    .map(|b| b.strength.abs() * 10.0 / (b.radius * b.radius))
                    .sum();
                for _ in 0..500 {
                    let p = rng.point(-1.5, 1.5);
                    let (v, g) = set.value_grad(p);
                    let h = 1e-6;
                    for a in 0..3 {
                        let (mut p1, mut p0) = (p, p);
                        p1[a] += h;
                        p0[a] -= h;
                        let fd = (set.value(p1) - set.value(p0)) / (2.0 * h);
                        let tol = h * c2 + 1e-7 * (1.0 + v.abs());
                        assert!((fd - g[a]).abs() <= tol, "{k:?} {p:?} axis {a}: {fd} vs {}", g[a]);
                    }
                    let (_, ge) = exact(&set, p);
                    for a in 0..3 {
                        assert!((ge[a] - g[a]).abs() <= 1e-9 * (1.0 + c2) + set.truncation().1);
                    }
                }
            }
        }
    }

    #[test]
    fn blinn_cutoff_and_truncation() {
        let mut rng = Rng(3);
        let set = BlobSet::new(Kernel::Blinn, random_blobs(&mut rng, 50, -1.0, -0.3));
        assert_eq!(set.cutoff(), 4.0);
        let (vt, gt) = set.truncation();
        assert!(vt > 0.0 && vt < 1e-25 && gt > 0.0 && gt < 1e-23, "{vt} {gt}");
        // A huge total strength pushes the cutoff out, keeping the bound.
        let heavy: Vec<Blob> = (0..10)
            .map(|i| Blob {
                center: [i as f64, 0.0, 0.0],
                radius: 1e-3,
                strength: 1e20,
            })
            .collect();
        let set = BlobSet::new(Kernel::Blinn, heavy);
        assert!(set.cutoff() > 4.0);
        let (vt, gt) = set.truncation();
        assert!(vt < BLINN_TRUNCATION && gt < BLINN_TRUNCATION);
        // Just outside the cutoff the exact value is within the bound of 0.
        let q = set.cutoff() * 1.000_001;
        let p = [1e-3 * q, 0.0, 0.0];
        assert_eq!(set.value(p), 0.0);
        assert!(exact(&set, p).0 < vt);
        assert!(Kernel::Wyvill.support() == 1.0 && Kernel::Blinn.support() == 4.0);
    }

    #[test]
    fn an_untruncated_blinn_is_its_formula_everywhere() {
        let blob = Blob {
            center: [0.5, 0.0, 0.0],
            radius: 2.0,
            strength: 1.0,
        };
        let set = BlobSet::untruncated(Kernel::Blinn, vec![blob]);
        assert_eq!(set.truncation(), (0.0, 0.0));
        // Beyond the usual cutoff (q = 4) the kernel is still exp(-4 q^2) > 0.
        for q in [3.9f64, 4.0, 5.0, 9.0, 13.0, 13.6] {
            let p = [0.5 + 2.0 * q, 0.0, 0.0];
            let want = (-4.0 * q * q).exp();
            assert!(want > 0.0);
            assert!(
                (set.value(p) - want).abs() <= 1e-12 * want,
                "q {q}: {} vs {want}",
                set.value(p)
            );
            let (v, g) = set.value_grad(p);
            assert!(v > 0.0 && g[0] < 0.0, "q {q}: {v} {g:?}");
        }
        // Where exp underflows both are 0, and so is what the set computes.
        assert_eq!(set.value([0.5 + 2.0 * 14.0, 0.0, 0.0]), 0.0);
        // A set keeps its cheap cutoff.
        assert_eq!(BlobSet::new(Kernel::Blinn, vec![blob]).cutoff(), 4.0);
    }

    #[test]
    fn uniform_10k_lists_are_short() {
        let mut rng = Rng(4);
        let mut blobs: Vec<Blob> = (0..10_000)
            .map(|_| Blob {
                center: rng.point(-2.0, 2.0),
                radius: rng.uniform(0.2, 0.3),
                strength: 1.0,
            })
            .collect();
        // A few huge blobs get their own level instead of flooding the lists.
        blobs.extend((0..5).map(|i| Blob {
            center: [i as f64 - 2.0, 0.0, 0.0],
            radius: 3.0,
            strength: -0.1,
        }));
        let t = Instant::now();
        let set = BlobSet::new(Kernel::Wyvill, blobs);
        let build = t.elapsed().as_secs_f64();
        let st = set.index_stats();
        println!("10 005 blobs: build {:.1} ms (debug), {st:?}", build * 1e3);
        // ~156 blobs per unit^3, support ball 0.065 => ~10 per point on average.
        assert_eq!(st.levels, 2);
        assert!(st.max_list < 150, "{st:?}");
        assert!(st.entries < 60 * set.len(), "{st:?}");
        for _ in 0..300 {
            let p = rng.point(-2.5, 2.5);
            let (b, mag) = brute(&set, p);
            assert!((set.value(p) - b).abs() <= 1e-13 * (1.0 + mag));
        }
    }

    fn arb_blobs() -> impl Strategy<Value = (Kernel, Vec<Blob>)> {
        let blob =
            (prop::array::uniform3(-1.0f64..1.0), -1.5f64..0.2, -1.0f64..1.5).prop_map(|(center, lr, strength)| Blob {
                center,
                radius: 10f64.powf(lr),
                strength,
            });
        (0usize..3, prop::collection::vec(blob, 0..14)).prop_map(|(k, v)| (KERNELS[k], v))
    }

    fn arb_box() -> impl Strategy<Value = ([f64; 3], [f64; 3])> {
        (prop::array::uniform3(-1.6f64..1.6), prop::array::uniform3(-3.0f64..0.5)).prop_map(|(lo, lw)| {
            let hi = std::array::from_fn(|a| lo[a] + 10f64.powf(lw[a]));
            (lo, hi)
        })
    }

    fn arb_fracs() -> impl Strategy<Value = Vec<[f64; 3]>> {
        let t = prop_oneof![Just(0.0), Just(1.0), 0.0f64..1.0];
        prop::collection::vec([t.clone(), t.clone(), t], 12)
    }

    fn at(lo: [f64; 3], hi: [f64; 3], t: [f64; 3]) -> [f64; 3] {
        std::array::from_fn(|a| (lo[a] + (hi[a] - lo[a]) * t[a]).clamp(lo[a], hi[a]))
    }

    proptest! {
        #[test]
        fn range_contains_values((k, blobs) in arb_blobs(), (lo, hi) in arb_box(), ts in arb_fracs()) {
            let set = BlobSet::new(k, blobs);
            let r = set.range(lo, hi);
            for t in ts {
                let p = at(lo, hi, t);
                let v = set.value(p);
                prop_assert!(r.contains(v), "{k:?} {r} misses {v} at {p:?}");
                let e = exact(&set, p).0;
                prop_assert!(r.contains(e), "{k:?} {r} misses exact {e} at {p:?}");
            }
        }

        #[test]
        fn grad_range_contains_gradients((k, blobs) in arb_blobs(), (lo, hi) in arb_box(), ts in arb_fracs()) {
            let set = BlobSet::new(k, blobs);
            let g = set.grad_range(lo, hi);
            let lip = set.lipschitz(lo, hi);
            for t in ts {
                let p = at(lo, hi, t);
                let (_, gv) = set.value_grad(p);
                let (_, ge) = exact(&set, p);
                for a in 0..3 {
                    prop_assert!(g[a].contains(gv[a]), "{k:?} axis {a}: {} misses {}", g[a], gv[a]);
                    prop_assert!(g[a].contains(ge[a]), "{k:?} axis {a}: {} misses exact {}", g[a], ge[a]);
                }
                prop_assert!(lip >= norm(gv), "{k:?} lipschitz {lip} < |grad| {}", norm(gv));
                prop_assert!(lip >= norm(ge) * (1.0 - 1e-12), "{k:?} lipschitz {lip} < exact {}", norm(ge));
            }
        }

        #[test]
        fn box_bounds_are_range_grad_range_and_lipschitz((k, blobs) in arb_blobs(), (lo, hi) in arb_box()) {
            let set = BlobSet::new(k, blobs);
            let (v, g, lip) = set.box_bounds(lo, hi);
            prop_assert_eq!(v, set.range(lo, hi));
            prop_assert_eq!(g, set.grad_range(lo, hi));
            prop_assert_eq!(lip.to_bits(), set.lipschitz(lo, hi).to_bits());
        }

        #[test]
        fn blobs_meeting_is_exactly_the_touching_blobs((k, blobs) in arb_blobs(), (lo, hi) in arb_box()) {
            let set = BlobSet::new(k, blobs);
            let mut ids = Vec::new();
            set.blobs_meeting(lo, hi, &mut ids);
            prop_assert!(ids.windows(2).all(|w| w[0] < w[1]));
            prop_assert_eq!(set.meets_any(lo, hi), !ids.is_empty());
            for (i, b) in set.blobs().iter().enumerate() {
                let d2: f64 = (0..3)
                    .map(|a| (lo[a] - b.center[a]).max(b.center[a] - hi[a]).max(0.0).powi(2))
                    .sum();
                let rho2 = (b.radius * set.cutoff()).powi(2);
                let listed = ids.binary_search(&(i as u32)).is_ok();
                if d2 < rho2 * (1.0 - 1e-9) {
                    prop_assert!(listed, "blob {i} meets the box but is not listed");
                }
                if d2 > rho2 * (1.0 + 1e-9) {
                    prop_assert!(!listed, "blob {i} misses the box but is listed");
                }
            }
        }
    }

    /// The largest `|grad B|` found by sampling `[-2, 2]^3` on a lattice and
    /// hill-climbing from the 30 best lattice points.
    fn best_sampled_grad(set: &BlobSet) -> f64 {
        let (a, w, m) = (-2.0, 4.0, 80);
        let gn = |p: [f64; 3]| norm(set.value_grad(p).1);
        let mut samples: Vec<(f64, [f64; 3])> = Vec::new();
        for i in 0..=m {
            for j in 0..=m {
                for l in 0..=m {
                    let p = [i, j, l].map(|t| a + w * t as f64 / m as f64);
                    samples.push((gn(p), p));
                }
            }
        }
        samples.sort_by(|x, y| y.0.total_cmp(&x.0));
        let mut best = 0.0f64;
        for &(mut g, mut p) in samples.iter().take(30) {
            let mut step = w / m as f64;
            while step > 1e-7 {
                let mut moved = false;
                for a in 0..3 {
                    for sgn in [-1.0, 1.0] {
                        let mut q = p;
                        q[a] += sgn * step;
                        let gq = gn(q);
                        if gq > g {
                            (g, p, moved) = (gq, q, true);
                        }
                    }
                }
                if !moved {
                    step *= 0.5;
                }
            }
            best = best.max(g);
        }
        best
    }

    /// Brute force: max of `lipschitz(cell)` over the `n^3` cells of `[-2, 2]^3`.
    fn max_cell_lipschitz_brute(set: &BlobSet, n: usize) -> f64 {
        let h = 4.0 / n as f64;
        let mut lip = 0.0f64;
        for i in 0..n {
            for j in 0..n {
                for l in 0..n {
                    let lo = [i, j, l].map(|t| -2.0 + t as f64 * h);
                    lip = lip.max(set.lipschitz(lo, lo.map(|x| x + h)));
                }
            }
        }
        lip
    }

    /// Cell of an octree over `[-2, 2]^3`, ordered by its Lipschitz bound.
    struct Node(f64, [f64; 3], u32);
    impl PartialEq for Node {
        fn eq(&self, o: &Self) -> bool {
            self.0 == o.0
        }
    }
    impl Eq for Node {}
    impl PartialOrd for Node {
        fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
            Some(self.cmp(o))
        }
    }
    impl Ord for Node {
        fn cmp(&self, o: &Self) -> std::cmp::Ordering {
            self.0.total_cmp(&o.0)
        }
    }

    /// Max of `lipschitz(cell)` over the `(2^depth)^3` cells of `[-2, 2]^3`,
    /// by best-first branch and bound. Coarser cells are keyed by the part of
    /// the bound that is inclusion-monotone (direct componentwise norm and
    /// slope sum; interval arithmetic is inclusion-isotone), which is at
    /// least `lipschitz` of every finest cell inside, so the first finest
    /// cell popped has the largest bound of all.
    fn max_cell_lipschitz(set: &BlobSet, depth: u32) -> f64 {
        let key = |lo: [f64; 3], hi: [f64; 3], d: u32| {
            if d == depth {
                set.lipschitz(lo, hi)
            } else {
                let gb = set.grad_bounds(lo, hi);
                norm_up(gb.naive).min(gb.slope_sum.hi)
            }
        };
        let mut heap = std::collections::BinaryHeap::new();
        heap.push(Node(key([-2.0; 3], [2.0; 3], 0), [-2.0; 3], 0));
        while let Some(Node(bound, lo, d)) = heap.pop() {
            if d == depth {
                return bound;
            }
            let h = 4.0 / f64::from(1u32 << (d + 1));
            for c in 0..8 {
                let clo: [f64; 3] = std::array::from_fn(|a| lo[a] + h * f64::from((c >> a) & 1));
                let b = key(clo, clo.map(|x| x + h), d + 1);
                assert!(b <= bound, "bound not inclusion-monotone");
                heap.push(Node(b, clo, d + 1));
            }
        }
        unreachable!("the heap never empties before the finest level")
    }

    fn twelve(k: Kernel, seed: u64) -> BlobSet {
        let mut rng = Rng(seed);
        let blobs = (0..12)
            .map(|_| Blob {
                center: rng.point(-1.0, 1.0),
                radius: rng.uniform(0.4, 0.9),
                strength: rng.uniform(-0.5, 1.5),
            })
            .collect();
        BlobSet::new(k, blobs)
    }

    #[test]
    fn lipschitz_is_tight_on_fine_cells() {
        for k in KERNELS {
            let set = twelve(k, 5);
            let best = best_sampled_grad(&set);
            // The branch and bound agrees with brute force.
            let brute = max_cell_lipschitz_brute(&set, 16);
            assert_eq!(brute, max_cell_lipschitz(&set, 4), "{k:?}");
            let ratios: Vec<f64> = (4..=7).map(|d| max_cell_lipschitz(&set, d) / best).collect();
            println!("{k:?}: max |grad| sampled {best:.6}; max cell bound / it, 16^3..128^3: {ratios:.4?}");
            assert!(ratios.iter().all(|&r| r >= 1.0), "{k:?}: unsound");
            assert!(ratios.windows(2).all(|w| w[1] <= w[0]), "{k:?}: finer cells looser");
            assert!(ratios[3] <= 1.5, "{k:?}: ratio {} at 128^3", ratios[3]);
        }
    }

    /// Smallest wall time of `reps` runs of `f`, in seconds (the machine is
    /// shared: the minimum is the least disturbed run).
    fn best_of(reps: usize, mut f: impl FnMut()) -> f64 {
        (0..reps)
            .map(|_| {
                let t = Instant::now();
                f();
                t.elapsed().as_secs_f64()
            })
            .fold(f64::INFINITY, f64::min)
    }

    /// `cargo test --release -- --ignored --nocapture timing`
    #[test]
    #[ignore]
    fn timing() {
        use std::hint::black_box;
        for (k, r) in [
            (Kernel::Wyvill, 0.15),
            (Kernel::Wyvill, 0.25),
            (Kernel::Wyvill, 0.35),
            (Kernel::Metaball, 0.25),
            (Kernel::Blinn, 0.1),
        ] {
            let mut rng = Rng(6);
            let blobs: Vec<Blob> = (0..10_000)
                .map(|_| Blob {
                    center: rng.point(-2.0, 2.0),
                    radius: r * rng.uniform(0.8, 1.2),
                    strength: rng.uniform(-0.2, 1.0),
                })
                .collect();
            let build = best_of(7, || {
                black_box(BlobSet::new(k, black_box(blobs.clone())));
            });
            let set = BlobSet::new(k, blobs.clone());
            let st = set.index_stats();
            // Coherent points: a 100 x 100 x 20 lattice slab in scan order;
            // random points in the set's cube.
            let (mut xs, mut ys, mut zs) = (vec![], vec![], vec![]);
            for i in 0..20 {
                for j in 0..100 {
                    for l in 0..100 {
                        xs.push(-2.0 + 0.04 * l as f64);
                        ys.push(-2.0 + 0.04 * j as f64);
                        zs.push(-0.4 + 0.04 * i as f64);
                    }
                }
            }
            let m = xs.len();
            let (mut xr, mut yr, mut zr) = (vec![], vec![], vec![]);
            for _ in 0..m {
                let p = rng.point(-2.0, 2.0);
                xr.push(p[0]);
                yr.push(p[1]);
                zr.push(p[2]);
            }
            let mut out = vec![0.0; m];
            let coherent = best_of(9, || set.eval_batch(&xs, &ys, &zs, black_box(&mut out)));
            let random = best_of(9, || set.eval_batch(&xr, &yr, &zr, black_box(&mut out)));
            let (coherent, random) = (coherent * 1e9 / m as f64, random * 1e9 / m as f64);
            let supports = (0..2000)
                .map(|p| {
                    let v = [xr[p], yr[p], zr[p]];
                    let inside = |b: &&Blob| dist(v, b.center) < b.radius * set.cutoff();
                    blobs.iter().filter(inside).count()
                })
                .sum::<usize>() as f64
                / 2000.0;
            let scanned = (0..m)
                .map(|p| {
                    let v = [xr[p], yr[p], zr[p]];
                    let len = |lv: &Level| lv.cell_of(v).map_or(0, |c| BlobSet::list(lv, c).len());
                    set.levels.iter().map(len).sum::<usize>()
                })
                .sum::<usize>() as f64
                / m as f64;
            // Calibration: the same kernel on 32 contiguous blobs per point.
            let few = BlobSet::new(k, blobs[..32].to_vec());
            let calib = best_of(9, || {
                let mut acc = 0.0;
                for p in 0..20_000 {
                    let v = black_box([xr[p], yr[p], zr[p]]);
                    for q in &few.packed {
                        let d = [v[0] - q.c[0], v[1] - q.c[1], v[2] - q.c[2]];
                        let s = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]) * q.inv_r2;
                        acc += q.st * few.kernel.profile(s.min(few.s_cut));
                    }
                }
                black_box(acc);
            }) * 1e9
                / (20_000.0 * 32.0);
            let boxes: Vec<[f64; 3]> = (0..5000).map(|_| rng.point(-2.0, 1.95)).collect();
            let per_box = |f: &dyn Fn([f64; 3], [f64; 3]) -> f64| {
                best_of(5, || {
                    for lo in &boxes {
                        black_box(f(*lo, lo.map(|x| x + 0.05)));
                    }
                }) * 1e6
                    / boxes.len() as f64
            };
            let t_range = per_box(&|lo, hi| set.range(lo, hi).hi);
            let t_lip = per_box(&|lo, hi| set.lipschitz(lo, hi));
            let meeting = boxes
                .iter()
                .map(|lo| {
                    let mut ids = Vec::new();
                    set.blobs_meeting(*lo, lo.map(|x| x + 0.05), &mut ids);
                    ids.len()
                })
                .sum::<usize>() as f64
                / boxes.len() as f64;
            println!(
                "{k:?} R {r}: build {:.2} ms, {st:?}; {supports:.1} supports and {scanned:.1} \
                 list entries per point; eval_batch {coherent:.1} ns/pt coherent, {random:.1} \
                 ns/pt random (plain loop {calib:.2} ns/term); 0.05 box ({meeting:.1} blobs): \
                 range {t_range:.2} us, lipschitz {t_lip:.2} us",
                build * 1e3,
            );
            assert!(build < 0.1);
        }
        for k in KERNELS {
            let set = twelve(k, 5);
            let best = best_sampled_grad(&set);
            let t = Instant::now();
            let r: Vec<f64> = (4..=9).map(|d| max_cell_lipschitz(&set, d) / best).collect();
            let secs = t.elapsed().as_secs_f64();
            println!("{k:?}: tightness ratios 16^3..512^3 {r:.4?} ({secs:.2} s)");
        }
    }
}
