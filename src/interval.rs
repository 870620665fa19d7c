//! Closed intervals of `f64` with outward rounding.
//!
//! Every operation returns an interval that contains the exact result of the
//! operation applied to every pair of points of its operands. Rust gives no
//! control of the FPU rounding mode, so results computed with round-to-nearest
//! are widened by one ulp on each side (`next_down` / `next_up`); library
//! transcendental functions (`exp`, `sin`, `cos`), whose error is not
//! guaranteed to be below half an ulp, are widened by [`LIBM_ULPS`] ulps.
//! Ends known to be exact are not widened: a sum or difference that is zero
//! or subnormal, and a zero product, quotient, square or root of an exact
//! zero. Widening them would make subnormal ends, and on x86 every operation
//! on a subnormal takes a microcode assist (about a hundred times slower): a
//! blob set's gradient bounds over a box, where kernels and their slopes
//! vanish at the supports' edges, ran 3x slower that way.
//!
//! An interval may be unbounded (`-inf` or `+inf` ends). The empty interval is
//! never produced: an operation outside its domain (the square root of a
//! negative interval) yields NaN ends, which [`Interval::is_nan`] reports.

use std::fmt;

/// How many ulps a libm transcendental result is widened by on each side.
pub const LIBM_ULPS: u32 = 2;

/// A closed interval `[lo, hi]` with `lo <= hi` (or NaN ends when undefined).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Interval {
    /// Lower end.
    pub lo: f64,
    /// Upper end.
    pub hi: f64,
}

/// Widen `v` downwards by `n` ulps.
fn down(v: f64, n: u32) -> f64 {
    let mut v = v;
    for _ in 0..n {
        v = v.next_down();
    }
    v
}

/// Widen `v` upwards by `n` ulps.
fn up(v: f64, n: u32) -> f64 {
    let mut v = v;
    for _ in 0..n {
        v = v.next_up();
    }
    v
}

/// `x.next_up()` for a finite nonzero `x`, from its bits: one more for a
/// positive `x`, one less for a negative one (the standard function also
/// tests for NaN, infinities and zeros; `Interval::mul`'s common case, which
/// knows its ends are finite and nonzero, ran 1.5x faster without them).
fn next_up_finite(x: f64) -> f64 {
    debug_assert!(x.is_finite() && x != 0.0, "{x}");
    let bits = x.to_bits();
    f64::from_bits(bits.wrapping_add(1).wrapping_sub((bits >> 63) << 1))
}

/// `x.next_down()` for a finite nonzero `x` (see [`next_up_finite`]).
fn next_down_finite(x: f64) -> f64 {
    debug_assert!(x.is_finite() && x != 0.0, "{x}");
    let bits = x.to_bits();
    f64::from_bits(bits.wrapping_sub(1).wrapping_add((bits >> 63) << 1))
}

/// The hull of the rounded products or quotients `v`, widened by one ulp on
/// each side, except for an end that is an exact 0 (`inexact_zero` tells
/// whether some zero in `v` underflowed): kept, as in [`sum_down`].
fn round_out(v: [f64; 4], inexact_zero: bool) -> Interval {
    let lo = v[0].min(v[1]).min(v[2].min(v[3]));
    let hi = v[0].max(v[1]).max(v[2].max(v[3]));
    let exact = |e: f64| e == 0.0 && !inexact_zero;
    Interval::new(
        if exact(lo) { lo } else { down(lo, 1) },
        if exact(hi) { hi } else { up(hi, 1) },
    )
}

/// An upper bound of `x^n` for `n >= 2` (`x^n` computed with at most `n`
/// roundings; 0 is exact for `x = 0`).
fn pow_up(x: f64, n: u32) -> f64 {
    if x == 0.0 {
        0.0
    } else {
        up(x.powi(n as i32), n)
    }
}

/// The lower end of a rounded sum or difference `v`. A floating-point sum
/// whose result is zero or subnormal is exact (the exact sum of two floats is
/// a multiple of the smallest subnormal, and every such multiple below the
/// smallest normal is representable), so it is not widened: widening an exact
/// 0 would make a subnormal end, and arithmetic on subnormals is about a
/// hundred times slower on x86 (a microcode assist per operation).
fn sum_down(v: f64) -> f64 {
    if v.abs() < f64::MIN_POSITIVE {
        v
    } else {
        v.next_down()
    }
}

/// The upper end of a rounded sum or difference `v` (see [`sum_down`]).
fn sum_up(v: f64) -> f64 {
    if v.abs() < f64::MIN_POSITIVE {
        v
    } else {
        v.next_up()
    }
}

// Named methods (`a.add(b)`) rather than operator traits: interval formulas
// read as what they compute, and no operator hides an outward rounding.
#[allow(clippy::should_implement_trait)]
impl Interval {
    /// The interval `[lo, hi]`; callers guarantee `lo <= hi`.
    pub fn new(lo: f64, hi: f64) -> Self {
        debug_assert!(
            lo <= hi || lo.is_nan() || hi.is_nan(),
            "interval [{lo}, {hi}] is inverted"
        );
        Interval { lo, hi }
    }

    /// The degenerate interval `[v, v]`.
    pub fn point(v: f64) -> Self {
        Interval { lo: v, hi: v }
    }

    /// The whole real line.
    pub fn entire() -> Self {
        Interval {
            lo: f64::NEG_INFINITY,
            hi: f64::INFINITY,
        }
    }

    /// True when either end is NaN (the operation was undefined somewhere).
    pub fn is_nan(self) -> bool {
        self.lo.is_nan() || self.hi.is_nan()
    }

    /// True when both ends are finite.
    pub fn is_finite(self) -> bool {
        self.lo.is_finite() && self.hi.is_finite()
    }

    /// True when `v` lies in the interval.
    pub fn contains(self, v: f64) -> bool {
        self.lo <= v && v <= self.hi
    }

    /// Width `hi - lo` (rounded up).
    pub fn width(self) -> f64 {
        up(self.hi - self.lo, 1)
    }

    /// Midpoint (not rounded: a point inside the interval, not a bound).
    pub fn mid(self) -> f64 {
        0.5 * self.lo + 0.5 * self.hi
    }

    /// Largest absolute value of the interval's points.
    pub fn mag(self) -> f64 {
        self.lo.abs().max(self.hi.abs())
    }

    /// Smallest absolute value of the interval's points.
    pub fn mig(self) -> f64 {
        if self.lo > 0.0 {
            self.lo
        } else if self.hi < 0.0 {
            -self.hi
        } else {
            0.0
        }
    }

    /// The smallest interval holding both operands.
    pub fn hull(self, o: Interval) -> Interval {
        Interval::new(self.lo.min(o.lo), self.hi.max(o.hi))
    }

    /// Negation (exact).
    pub fn neg(self) -> Interval {
        Interval::new(-self.hi, -self.lo)
    }

    /// True for the point interval `[0, 0]`, the partial derivatives of a
    /// term that does not depend on an axis (so the jets skip their work).
    pub fn is_zero(self) -> bool {
        self.lo == 0.0 && self.hi == 0.0
    }

    /// Sum.
    pub fn add(self, o: Interval) -> Interval {
        if o.is_zero() {
            return self;
        }
        if self.is_zero() {
            return o;
        }
        Interval::new(sum_down(self.lo + o.lo), sum_up(self.hi + o.hi))
    }

    /// Difference.
    pub fn sub(self, o: Interval) -> Interval {
        if o.is_zero() {
            return self;
        }
        Interval::new(sum_down(self.lo - o.hi), sum_up(self.hi - o.lo))
    }

    /// Product. `0 * inf` is taken as 0 (the limit a bounded factor gives).
    pub fn mul(self, o: Interval) -> Interval {
        // The common case first: four finite nonzero products (a NaN or an
        // infinity makes the sum NaN or infinite; so may an overflowing sum
        // of finite ones, which the general case below widens the same),
        // widened by an ulp each way. `&` rather than `&&`: no branches.
        let (a, b, c, d) = (self.lo * o.lo, self.lo * o.hi, self.hi * o.lo, self.hi * o.hi);
        let lo = a.min(b).min(c.min(d));
        let hi = a.max(b).max(c.max(d));
        if (a != 0.0) & (b != 0.0) & (c != 0.0) & (d != 0.0) & (a + b + c + d).is_finite() {
            return Interval::new(next_down_finite(lo), next_up_finite(hi));
        }
        if self.is_nan() || o.is_nan() {
            return Interval::new(f64::NAN, f64::NAN);
        }
        if self.is_zero() || o.is_zero() {
            return Interval::point(0.0);
        }
        // With no NaN operand, a NaN product is 0 * inf.
        let p = |a: f64, b: f64| {
            let p = a * b;
            if p.is_nan() {
                0.0
            } else {
                p
            }
        };
        let (a, b, c, d) = (p(self.lo, o.lo), p(self.lo, o.hi), p(self.hi, o.lo), p(self.hi, o.hi));
        // A zero product of nonzero factors underflowed; other zeros are exact.
        let underflow = |x: f64, y: f64, p: f64| p == 0.0 && x != 0.0 && y != 0.0;
        let inexact_zero = underflow(self.lo, o.lo, a)
            || underflow(self.lo, o.hi, b)
            || underflow(self.hi, o.lo, c)
            || underflow(self.hi, o.hi, d);
        round_out([a, b, c, d], inexact_zero)
    }

    /// Product with a constant.
    pub fn scale(self, k: f64) -> Interval {
        self.mul(Interval::point(k))
    }

    /// Quotient; the whole line when the divisor contains 0.
    pub fn div(self, o: Interval) -> Interval {
        if o.lo <= 0.0 && o.hi >= 0.0 {
            return Interval::entire();
        }
        let c = [self.lo / o.lo, self.lo / o.hi, self.hi / o.lo, self.hi / o.hi];
        // A zero quotient of a nonzero by a finite divisor underflowed; a
        // zero dividend, or an infinite divisor (the limit), gives an exact 0.
        let underflow = |x: f64, y: f64, q: f64| q == 0.0 && x != 0.0 && y.is_finite();
        let inexact_zero = underflow(self.lo, o.lo, c[0])
            || underflow(self.lo, o.hi, c[1])
            || underflow(self.hi, o.lo, c[2])
            || underflow(self.hi, o.hi, c[3]);
        round_out(c, inexact_zero)
    }

    /// Square (tight: never negative).
    pub fn square(self) -> Interval {
        let m = self.mag();
        let n = self.mig();
        // The square of 0 is exactly 0 (see `sum_down` on why it stays 0).
        let hi = if m == 0.0 { 0.0 } else { up(m * m, 1) };
        Interval::new(down(n * n, 1).max(0.0), hi)
    }

    /// Integer power `x^n` (tight for even and odd n).
    pub fn powi(self, n: u32) -> Interval {
        match n {
            0 => Interval::point(1.0),
            1 => self,
            _ if n.is_multiple_of(2) => {
                let m = self.mag();
                let k = self.mig();
                Interval::new(down(k.powi(n as i32), n).max(0.0), pow_up(m, n))
            }
            _ => Interval::new(-pow_up(-self.lo, n), pow_up(self.hi, n)),
        }
    }

    /// Absolute value.
    pub fn abs(self) -> Interval {
        Interval::new(self.mig(), self.mag())
    }

    /// Square root; NaN ends when the whole interval is negative, and the
    /// negative part is clipped otherwise (the tape's `sqrt` gives NaN there,
    /// which the tracers treat as "no surface").
    pub fn sqrt(self) -> Interval {
        if self.hi < 0.0 {
            return Interval::new(f64::NAN, f64::NAN);
        }
        // The square root of 0 is exactly 0 (see `sum_down`).
        let hi = if self.hi == 0.0 { 0.0 } else { up(self.hi.sqrt(), 1) };
        Interval::new(down(self.lo.max(0.0).sqrt(), 1).max(0.0), hi)
    }

    /// The sign of `self - o` ([`crate::tape::compare`]): -1, 0 or 1 at
    /// every pair of points, so the hull of those the difference allows.
    pub fn compare(self, o: Interval) -> Interval {
        if self.is_nan() || o.is_nan() {
            return Interval::new(f64::NAN, f64::NAN);
        }
        // By comparing ends, as the point form compares (the difference of
        // two equal infinities is NaN, their comparison 0).
        let below = self.lo < o.hi;
        let above = self.hi > o.lo;
        let equal = self.lo <= o.hi && o.lo <= self.hi;
        let lo = if below {
            -1.0
        } else if equal {
            0.0
        } else {
            1.0
        };
        let hi = if above {
            1.0
        } else if equal {
            0.0
        } else {
            -1.0
        };
        Interval::new(lo, hi)
    }

    /// Whether `atan2` is continuous over the box `y x x` (`self` is `y`):
    /// it misses the cut `x <= 0, y = 0` (the origin included), across
    /// which the angle jumps by `2 pi`.
    pub fn atan2_continuous(self, x: Interval) -> bool {
        !(self.is_nan() || x.is_nan() || (self.lo <= 0.0 && self.hi >= 0.0 && x.lo <= 0.0))
    }

    /// `atan2(y, x)` over the box `y x x` (`self` is `y`): off the cut the
    /// hull of its corners' angles (over a convex set away from the origin
    /// the angle is extreme at its corners), else all of `[-pi, pi]`.
    pub fn atan2(self, x: Interval) -> Interval {
        if self.is_nan() || x.is_nan() {
            return Interval::new(f64::NAN, f64::NAN);
        }
        let pi = std::f64::consts::PI.next_up();
        if !(self.atan2_continuous(x) && self.is_finite() && x.is_finite()) {
            return Interval::new(-pi, pi);
        }
        let c = [
            self.lo.atan2(x.lo),
            self.lo.atan2(x.hi),
            self.hi.atan2(x.lo),
            self.hi.atan2(x.hi),
        ];
        let (lo, hi) = (
            c.iter().copied().fold(f64::INFINITY, f64::min),
            c.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        );
        Interval::new(down(lo, LIBM_ULPS).max(-pi), up(hi, LIBM_ULPS).min(pi))
    }

    /// Tangent: increasing between its poles at `pi/2 + k pi`; the whole
    /// line over an interval that may hold one (or is not finite).
    pub fn tan(self) -> Interval {
        if self.is_nan() {
            return Interval::new(f64::NAN, f64::NAN);
        }
        let pi = std::f64::consts::PI;
        // Generous slack: a pole within rounding of an end counts as inside.
        let k_lo = ((self.lo - 0.5 * pi) / pi - 1e-9).ceil();
        let k_hi = ((self.hi - 0.5 * pi) / pi + 1e-9).floor();
        // Far out, a float's ulp is no longer small against pi.
        if !(self.lo.abs() < 1e12 && self.hi.abs() < 1e12) || k_lo <= k_hi {
            return Interval::entire();
        }
        Interval::new(down(self.lo.tan(), LIBM_ULPS), up(self.hi.tan(), LIBM_ULPS))
    }

    /// Arc sine over the part of the interval in [-1, 1] (NaN if none is;
    /// the part outside has no value, which [`crate::eval::SoundInterval`]
    /// tracks).
    pub fn asin(self) -> Interval {
        let (lo, hi) = (self.lo.max(-1.0), self.hi.min(1.0));
        if self.is_nan() || lo > hi {
            return Interval::new(f64::NAN, f64::NAN);
        }
        let h = std::f64::consts::FRAC_PI_2.next_up();
        Interval::new(down(lo.asin(), LIBM_ULPS).max(-h), up(hi.asin(), LIBM_ULPS).min(h))
    }

    /// Arc cosine (decreasing) over the part of the interval in [-1, 1], as
    /// [`asin`](Self::asin).
    pub fn acos(self) -> Interval {
        let (lo, hi) = (self.lo.max(-1.0), self.hi.min(1.0));
        if self.is_nan() || lo > hi {
            return Interval::new(f64::NAN, f64::NAN);
        }
        let p = std::f64::consts::PI.next_up();
        Interval::new(down(hi.acos(), LIBM_ULPS).max(0.0), up(lo.acos(), LIBM_ULPS).min(p))
    }

    /// Arc tangent (increasing, within +-pi/2).
    pub fn atan(self) -> Interval {
        if self.is_nan() {
            return Interval::new(f64::NAN, f64::NAN);
        }
        let h = std::f64::consts::FRAC_PI_2.next_up();
        Interval::new(
            down(self.lo.atan(), LIBM_ULPS).max(-h),
            up(self.hi.atan(), LIBM_ULPS).min(h),
        )
    }

    /// A nondecreasing step function `f` (floor, ceil, round, exact on
    /// floats) over the interval: from `f(lo)` to `f(hi)`.
    pub fn step(self, f: impl Fn(f64) -> f64) -> Interval {
        if self.is_nan() {
            return Interval::new(f64::NAN, f64::NAN);
        }
        Interval::new(f(self.lo), f(self.hi))
    }

    /// `1` where the value is 0, else `0`, over the interval (undefined
    /// where it is).
    pub fn not(self) -> Interval {
        if self.is_nan() {
            return Interval::new(f64::NAN, f64::NAN);
        }
        match (self.lo == 0.0 && self.hi == 0.0, self.contains(0.0)) {
            (true, _) => Interval::point(1.0),
            (false, true) => Interval::new(0.0, 1.0),
            (false, false) => Interval::point(0.0),
        }
    }

    /// Whether `rem_euclid(a, b)` (`self` is `a`) is continuous over the
    /// box: `b` a nonzero point and `a` within one period `[k |b|, (k + 1) |b|)`.
    pub fn rem_euclid_continuous(self, b: Interval) -> bool {
        let m = b.lo.abs();
        if !(b.lo == b.hi && m > 0.0 && m.is_finite() && self.is_finite()) {
            return false;
        }
        // Periods counted with slack: an end within rounding of a jump counts as on it.
        let (k_lo, k_hi) = ((self.lo / m).floor(), (self.hi / m).floor());
        k_lo == k_hi && self.lo - k_lo * m > 1e-12 * m && (k_lo + 1.0) * m - self.hi > 1e-12 * m
    }

    /// `rem_euclid(a, b)` over the box (`self` is `a`): within one period
    /// of a constant `b`, `a` shifted by the period's start; else every
    /// remainder `[0, max |b|]` allows.
    pub fn rem_euclid(self, b: Interval) -> Interval {
        // A remainder by 0 is undefined (`rem_euclid` gives NaN).
        if self.is_nan() || b.is_nan() || b.is_zero() {
            return Interval::new(f64::NAN, f64::NAN);
        }
        if self.rem_euclid_continuous(b) {
            let m = b.lo.abs();
            let start = Interval::point((self.lo / m).floor()).mul(Interval::point(m));
            return self.sub(start).max(Interval::point(0.0)).min(Interval::point(m));
        }
        Interval::new(0.0, b.mag())
    }

    /// The index `j` of the one linear piece of `fold(a, m)` (`self` is
    /// `a`) that holds the whole interval, with its margin for rounding:
    /// piece `j` is `a` in `[(j - 1/2) m, (j + 1/2) m]`, where the fold is
    /// `(-1)^j (a - j m)`.
    pub fn fold_piece(self, m: f64) -> Option<f64> {
        let (lo, hi) = self.fold_pieces(m)?;
        (lo == hi).then_some(lo)
    }

    /// The first and last linear pieces of `fold(a, m)` the interval meets
    /// (see [`fold_piece`](Self::fold_piece)), each end moved out by a
    /// rounding margin; none unless `m` and the interval are finite.
    fn fold_pieces(self, m: f64) -> Option<(f64, f64)> {
        if !(m > 0.0 && m.is_finite() && self.is_finite()) {
            return None;
        }
        let slack = 1e-12 * (1.0 + self.mag() / m);
        Some(((self.lo / m + 0.5 - slack).floor(), (self.hi / m + 0.5 + slack).floor()))
    }

    /// `fold(a, b)` (`self` is `a`; [`crate::tape::fold`]): for a constant
    /// period `m = |b|`, the lines `(-1)^j (a - j m)` of the pieces the
    /// interval meets and the peak between two of them; across more pieces,
    /// or for a period that varies, every value `[-m/2, m/2]` allows.
    pub fn fold(self, b: Interval) -> Interval {
        if self.is_nan() || b.is_nan() || b.is_zero() {
            return Interval::new(f64::NAN, f64::NAN);
        }
        let h = up(0.5 * b.mag(), 1);
        let all = Interval::new(-h, h);
        let m = b.lo.abs();
        let Some((j_lo, j_hi)) = self.fold_pieces(m).filter(|(lo, hi)| b.lo == b.hi && hi - lo <= 1.0) else {
            return all;
        };
        let line = |j: f64, a: Interval| {
            let d = a.sub(Interval::point(j).mul(Interval::point(m)));
            if j.rem_euclid(2.0) == 0.0 {
                d
            } else {
                d.neg()
            }
        };
        let v = if j_lo == j_hi {
            line(j_lo, self)
        } else {
            // The two lines meet at the face between them, at +h after an
            // even piece (a peak), -h after an odd one.
            let peak = if j_lo.rem_euclid(2.0) == 0.0 { h } else { -h };
            line(j_lo, Interval::point(self.lo))
                .hull(line(j_hi, Interval::point(self.hi)))
                .hull(Interval::point(peak))
        };
        // An end within rounding of a face may be given its neighbour's
        // line, within rounding of the fold there (the lines meet at the face).
        let slack = 1e-12 * (m + self.mag());
        let v = v.add(Interval::new(-slack, slack));
        Interval::new(v.lo.max(-h), v.hi.min(h))
    }

    /// The angles `atan2(b, a)` over the box `a x b`, on a branch continuous
    /// over it: `(-pi, pi]` off the cut, else (the box reaching `a < 0,
    /// b = 0`) the angles shifted by `2 pi` where `b < 0`, around `pi`. None
    /// where the box may hold the origin or is not finite.
    pub fn polar_angle(a: Interval, b: Interval) -> Option<Interval> {
        if !(a.is_finite() && b.is_finite()) || a.is_nan() || b.is_nan() {
            return None;
        }
        if b.atan2_continuous(a) {
            return Some(b.atan2(a));
        }
        // Across the cut: the angles of the half-turned box, plus pi.
        if a.hi < 0.0 {
            let pi = Interval::new(std::f64::consts::PI, std::f64::consts::PI.next_up());
            return Some(b.neg().atan2(a.neg()).add(pi));
        }
        None
    }

    /// The sector `(phi, s)` of [`crate::tape::polar_sector`] shared by the
    /// whole box `a x b` (up to a whole turn of `phi`), with a margin for
    /// rounding from its faces and its centre line; none where the box may
    /// reach two (or the origin).
    pub fn polar_sector(a: Interval, b: Interval, n: u8) -> Option<(f64, f64)> {
        let t = Interval::polar_angle(a, b)?;
        let w = std::f64::consts::TAU / f64::from(n);
        let (lo, hi) = (t.lo / w, t.hi / w);
        let k = lo.round();
        let margin = 1e-9;
        if hi.round() != k || (lo - k).abs() > 0.5 - margin || (hi - k).abs() > 0.5 - margin {
            return None;
        }
        let phi = w * k;
        if lo > k + margin {
            Some((phi, 1.0))
        } else if hi < k - margin {
            Some((phi, -1.0))
        } else {
            None
        }
    }

    /// `cos(phi)` and `sin(phi)` of a sector's angle from
    /// [`polar_sector`](Self::polar_sector), widened to hold those of the
    /// same turn computed at a point (its `phi` may differ by a whole turn,
    /// and so by rounding).
    pub fn polar_turn(phi: f64) -> (Interval, Interval) {
        let p = Interval::point(phi);
        let slack = Interval::new(-1e-14, 1e-14);
        (p.cos().add(slack), p.sin().add(slack))
    }

    /// [`crate::tape::polar_fold`] over the box `a x b`: within one sector
    /// its turn (and mirror); else the wedge `0 <= angle <= pi/n` at the
    /// box's radii. Each widened by the rounding of the point's turn (a few
    /// ulps of `|a| + |b|`).
    pub fn polar_fold(a: Interval, b: Interval, n: u8) -> (Interval, Interval) {
        if a.is_nan() || b.is_nan() {
            let nan = Interval::new(f64::NAN, f64::NAN);
            return (nan, nan);
        }
        let slack = 1e-14 * (a.mag() + b.mag());
        let slack = Interval::new(-slack, slack);
        if let Some((phi, s)) = Interval::polar_sector(a, b, n) {
            let (cos, sin) = Interval::polar_turn(phi);
            let x = a.mul(cos).add(b.mul(sin));
            let z = b.mul(cos).sub(a.mul(sin));
            let z = if s > 0.0 { z } else { z.neg() };
            return (x.add(slack), z.add(slack));
        }
        let r = a.square().add(b.square()).sqrt();
        let wedge = Interval::new(0.0, std::f64::consts::PI / f64::from(n));
        (r.mul(wedge.cos()).add(slack), r.mul(wedge.sin()).add(slack))
    }

    /// `and(a, b)` (`self` is `a`): `a` where it is 0, else `b`; undefined
    /// where `a` is.
    pub fn and(self, b: Interval) -> Interval {
        if self.is_nan() {
            return self;
        }
        match (self.lo == 0.0 && self.hi == 0.0, self.contains(0.0)) {
            (true, _) => self,
            (false, true) => b.hull(Interval::point(0.0)),
            (false, false) => b,
        }
    }

    /// `or(a, b)` (`self` is `a`): `a` where it is not 0, else `b`.
    pub fn or(self, b: Interval) -> Interval {
        if self.is_nan() {
            return self;
        }
        match (self.lo == 0.0 && self.hi == 0.0, self.contains(0.0)) {
            (true, _) => b,
            (false, true) => self.hull(b),
            (false, false) => self,
        }
    }

    /// Natural logarithm: NaN where all of it is below 0; over the rest,
    /// from minus infinity where it reaches 0 (the part below 0 has no
    /// value, which [`crate::eval::SoundInterval`] tracks).
    pub fn ln(self) -> Interval {
        if self.is_nan() || self.hi < 0.0 {
            return Interval::new(f64::NAN, f64::NAN);
        }
        let lo = if self.lo <= 0.0 {
            f64::NEG_INFINITY
        } else {
            down(self.lo.ln(), LIBM_ULPS)
        };
        let hi = if self.hi == 0.0 {
            f64::NEG_INFINITY
        } else {
            up(self.hi.ln(), LIBM_ULPS)
        };
        Interval::new(lo, hi)
    }

    /// Exponential.
    pub fn exp(self) -> Interval {
        Interval::new(down(self.lo.exp(), LIBM_ULPS).max(0.0), up(self.hi.exp(), LIBM_ULPS))
    }

    /// Sine.
    pub fn sin(self) -> Interval {
        // sin(x) = cos(x - pi/2); shift with outward rounding.
        self.sub(Interval::point(std::f64::consts::FRAC_PI_2))
            .cos_shifted_exact()
    }

    /// Cosine.
    pub fn cos(self) -> Interval {
        self.cos_shifted_exact()
    }

    fn cos_shifted_exact(self) -> Interval {
        if !self.is_finite() || self.width() >= 2.0 * std::f64::consts::PI {
            return Interval::new(-1.0, 1.0);
        }
        let tau = std::f64::consts::TAU;
        let pi = std::f64::consts::PI;
        let (a, b) = (self.lo.cos(), self.hi.cos());
        let mut lo = down(a.min(b), LIBM_ULPS).max(-1.0);
        let mut hi = up(a.max(b), LIBM_ULPS).min(1.0);
        // Maxima of cos at 2k*pi, minima at (2k+1)*pi. Test with a little slack
        // so that rounding in the division never hides an extremum.
        let k_lo = (self.lo / tau - 1e-9).ceil();
        let k_hi = (self.hi / tau + 1e-9).floor();
        if k_lo <= k_hi {
            hi = 1.0;
        }
        let m_lo = ((self.lo - pi) / tau - 1e-9).ceil();
        let m_hi = ((self.hi - pi) / tau + 1e-9).floor();
        if m_lo <= m_hi {
            lo = -1.0;
        }
        Interval::new(lo, hi)
    }

    /// Minimum of two intervals; NaN (undefined all over) if either is, as
    /// [`crate::tape::min_nan`] is at a point: `f64::min` would give the
    /// other operand, which f at those points is not.
    pub fn min(self, o: Interval) -> Interval {
        if self.is_nan() || o.is_nan() {
            return Interval::new(f64::NAN, f64::NAN);
        }
        Interval::new(self.lo.min(o.lo), self.hi.min(o.hi))
    }

    /// Maximum of two intervals; NaN if either is (see [`min`](Self::min)).
    pub fn max(self, o: Interval) -> Interval {
        if self.is_nan() || o.is_nan() {
            return Interval::new(f64::NAN, f64::NAN);
        }
        Interval::new(self.lo.max(o.lo), self.hi.max(o.hi))
    }
}

impl fmt::Display for Interval {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "[{}, {}]", self.lo, self.hi)
    }
}

#[cfg(test)]
mod tests {

    #[test]
    fn logarithms_hold_every_point_and_know_their_domain() {
        for (lo, hi) in [
            (0.5, 2.0),
            (1e-300, 1e300),
            (0.0, 1.0),
            (-1.0, 3.0),
            (-2.0, 0.0),
            (-3.0, -1.0),
            (1.0, 1.0),
        ] {
            let i = Interval::new(lo, hi).ln();
            if hi < 0.0 {
                assert!(i.is_nan(), "{lo}..{hi}: {i:?}");
                continue;
            }
            for k in 0..=100 {
                let x = lo.max(0.0) + (hi - lo.max(0.0)) * f64::from(k) / 100.0;
                let v = x.ln();
                assert!(i.lo <= v && v <= i.hi, "ln {x} = {v} outside {i:?}");
            }
            assert_eq!(i.lo == f64::NEG_INFINITY, lo <= 0.0, "{lo}..{hi}: {i:?}");
        }
    }
    use super::*;
    use proptest::prelude::*;

    fn iv() -> impl Strategy<Value = Interval> {
        (-100.0f64..100.0, 0.0f64..20.0).prop_map(|(a, w)| Interval::new(a, a + w))
    }

    fn pick(i: Interval, t: f64) -> f64 {
        (i.lo + (i.hi - i.lo) * t).clamp(i.lo, i.hi)
    }

    proptest! {
        #[test]
        fn binary_ops_contain_pointwise(a in iv(), b in iv(), s in 0.0f64..1.0, t in 0.0f64..1.0) {
            let (x, y) = (pick(a, s), pick(b, t));
            prop_assert!(a.add(b).contains(x + y));
            prop_assert!(a.sub(b).contains(x - y));
            prop_assert!(a.mul(b).contains(x * y));
            prop_assert!(a.min(b).contains(x.min(y)));
            prop_assert!(a.max(b).contains(x.max(y)));
            if !b.contains(0.0) {
                prop_assert!(a.div(b).contains(x / y));
            }
        }

        #[test]
        fn unary_ops_contain_pointwise(a in iv(), s in 0.0f64..1.0, n in 0u32..7) {
            let x = pick(a, s);
            prop_assert!(a.square().contains(x * x));
            prop_assert!(a.abs().contains(x.abs()));
            prop_assert!(a.sin().contains(x.sin()), "sin {a} {x}");
            prop_assert!(a.cos().contains(x.cos()), "cos {a} {x}");
            prop_assert!(a.scale(0.01).exp().contains((x * 0.01).exp()));
            prop_assert!(a.powi(n).contains(x.powi(n as i32)));
            if x >= 0.0 {
                prop_assert!(a.sqrt().contains(x.sqrt()));
            }
        }
    }

    /// Interval ends that exercise exact zeros and underflow: 0, tiny
    /// (products and quotients underflow) and ordinary magnitudes.
    fn edgy() -> impl Strategy<Value = Interval> {
        let end = prop_oneof![
            Just(0.0),
            (-1.0f64..1.0).prop_map(|v| v * 1e-170),
            (-1.0f64..1.0).prop_map(|v| v * 1e-300),
            -10.0f64..10.0,
        ];
        (end.clone(), end).prop_map(|(a, b)| Interval::new(a.min(b), a.max(b)))
    }

    /// Whether `i` holds a real number of the sign of `v` (not only 0 when `v`
    /// is not 0): a product or quotient that underflows to 0 in `f64` is
    /// still a nonzero real.
    fn holds_sign_of(i: Interval, v: f64) -> bool {
        (v == 0.0 && i.contains(0.0)) || (v > 0.0 && i.hi > 0.0) || (v < 0.0 && i.lo < 0.0)
    }

    proptest! {
        #[test]
        fn exact_zeros_and_underflow_are_sound(a in edgy(), b in edgy(), s in 0.0f64..1.0, t in 0.0f64..1.0) {
            let (x, y) = (pick(a, s), pick(b, t));
            prop_assert!(a.add(b).contains(x + y));
            prop_assert!(a.sub(b).contains(x - y));
            let sign = |v: f64| if v == 0.0 { 0.0 } else { v.signum() };
            prop_assert!(a.mul(b).contains(x * y) && holds_sign_of(a.mul(b), sign(x) * sign(y)), "{a} * {b}");
            if !b.contains(0.0) {
                prop_assert!(a.div(b).contains(x / y) && holds_sign_of(a.div(b), sign(x) * sign(y)), "{a} / {b}");
            }
            for n in 2..6 {
                let p = a.powi(n);
                prop_assert!(p.contains(x.powi(n as i32)) && holds_sign_of(p, sign(x).powi(n as i32)), "{a}^{n}");
            }
            prop_assert!(holds_sign_of(a.square(), sign(x)* sign(x)));
        }
    }

    #[test]
    fn exact_zero_ends_stay_zero() {
        // Widening an exact 0 would give a subnormal end (slow arithmetic).
        let (unit, pos) = (Interval::new(0.0, 1.0), Interval::new(2.0, 3.0));
        assert_eq!(unit.mul(pos).lo, 0.0);
        assert_eq!(unit.div(pos).lo, 0.0);
        assert_eq!(Interval::new(1.0, 2.0).sub(Interval::new(0.5, 1.0)).lo, 0.0);
        assert_eq!(Interval::new(-1.0, -0.5).add(Interval::new(0.25, 0.5)).hi, 0.0);
        assert_eq!(Interval::new(-1.0, 0.0).square().lo, 0.0);
        assert_eq!(Interval::point(0.0).square().hi, 0.0);
        assert_eq!(Interval::point(0.0).sqrt().hi, 0.0);
        assert_eq!(Interval::new(0.0, 1.0).powi(3).lo, 0.0);
        // An underflowed product is a positive real: its end is widened.
        let tiny = Interval::point(1e-200);
        assert!(tiny.mul(tiny).hi > 0.0);
        assert!(tiny.div(Interval::point(1e200)).hi > 0.0);
    }

    #[test]
    fn trig_extrema_are_found() {
        let i = Interval::new(-0.1, 0.1);
        assert_eq!(i.cos().hi, 1.0);
        assert!(i.cos().lo > 0.99);
        let j = Interval::new(1.0, 2.0);
        assert_eq!(j.sin().hi, 1.0);
        assert!(Interval::new(3.0, 3.3).cos().lo == -1.0);
    }

    #[test]
    fn division_by_zero_interval_is_entire() {
        let r = Interval::new(1.0, 2.0).div(Interval::new(-1.0, 1.0));
        assert_eq!(r, Interval::entire());
    }

    #[test]
    fn bitwise_next_up_and_down_match_the_standard_ones_on_finite_nonzeros() {
        let tiny = f64::from_bits(1);
        let mut values = vec![tiny, f64::MIN_POSITIVE, 1.0, 1.5, f64::MAX, 0.1, 1e300, 3e-310];
        let mut s = 0x9e37_79b9_7f4a_7c15_u64;
        for _ in 0..10_000 {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            let v = f64::from_bits(s >> 1);
            if v.is_finite() && v != 0.0 {
                values.push(v);
            }
        }
        for v in values.iter().flat_map(|&v| [v, -v]) {
            assert_eq!(next_up_finite(v).to_bits(), v.next_up().to_bits(), "up {v:e}");
            assert_eq!(next_down_finite(v).to_bits(), v.next_down().to_bits(), "down {v:e}");
        }
    }
}
