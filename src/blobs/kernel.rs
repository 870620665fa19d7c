//! The three radial kernels as functions of `s = q^2` (see the module docs
//! of [`crate::blobs`]): point values for evaluation and outward-rounded
//! interval enclosures of `k`, `dk/ds` and `d2k/ds2` for box bounds.

use super::BLINN_MIN_CUTOFF;
use crate::interval::Interval;

/// `s* = (51 - sqrt 1281) / 60`, where the wyvill slope peaks (to f64).
pub(super) const WYVILL_PEAK_S: f64 = 0.253_482_327_727_557_3;

/// `1/9`, the metaball breakpoint in `s` (to f64).
const NINTH: f64 = 1.0 / 9.0;
/// Radial kernel of a blob set.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Kernel {
    /// Wyvill "soft objects": `1 - 4/9 q^6 + 17/9 q^4 - 22/9 q^2` for `q < 1`.
    Wyvill,
    /// Blinn: `exp(-4 q^2)` (truncated at [`BlobSet::cutoff`](super::BlobSet::cutoff)).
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
    /// see [`BlobSet::cutoff`](super::BlobSet::cutoff)).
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
pub(super) trait Profile {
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
pub(super) struct Wy;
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
pub(super) struct Mb;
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
pub(super) struct Bl;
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
pub(super) fn iv(v: f64) -> Interval {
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
pub(super) fn k_point(kernel: Kernel, s: f64) -> Interval {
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
pub(super) fn dk_point(kernel: Kernel, s: f64) -> Interval {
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
pub(super) fn k_over(kernel: Kernel, s: Interval) -> Interval {
    Interval::new(k_point(kernel, s.hi).lo, k_point(kernel, s.lo.max(0.0)).hi)
}

/// Enclosure of `dk/ds` over the `s`-interval `s` (dk/ds nondecreasing in s).
pub(super) fn dk_over(kernel: Kernel, s: Interval) -> Interval {
    Interval::new(dk_point(kernel, s.lo.max(0.0)).lo, dk_point(kernel, s.hi).hi)
}

/// Enclosure of `d2k/ds2 >= 0` over the `s`-interval `s`, including the
/// one-sided values at the breakpoints where it jumps (wyvill at `s = 1`,
/// metaball at `1/9` and `1`): wyvill `2/9 (17 - 12 s)` on `[0, 1)`,
/// metaball `0` on `[0, 1/9)` and `3/4 s^(-3/2)` on `(1/9, 1)`, blinn
/// `16 exp(-4 s)`, 0 beyond the support; each piece is nonincreasing.
pub(super) fn d2k_over(kernel: Kernel, s: Interval) -> Interval {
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
pub(super) fn slope_cap(kernel: Kernel, s: Interval) -> f64 {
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
