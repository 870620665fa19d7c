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
//! [`Interval`](crate::interval::Interval) arithmetic, so the enclosures are rigorous.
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

mod bounds;
mod eval;
mod index;
mod kernel;
#[cfg(test)]
mod tests;

pub use kernel::Kernel;

use index::{Exact, Level, Packed, CELL_FACTOR, REACH_MARGIN};
use kernel::iv;
use std::fmt;

/// Smallest cutoff of the Blinn kernel, in units of `R` (see the module docs).
pub const BLINN_MIN_CUTOFF: f64 = 4.0;

/// Bound on the total truncation error of the Blinn cutoff, for values and
/// for each gradient's magnitude (see the module docs).
pub const BLINN_TRUNCATION: f64 = 1e-18;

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
    /// Everything the set's values depend on, as text that holds every
    /// number exactly (for [`crate::tape::Tape::content_hash`]).
    pub(crate) fn content(&self) -> String {
        format!(
            "{:?} {:?} {:?} {:?} {:?} {:?}",
            self.kernel, self.blobs, self.cutoff, self.s_cut, self.value_tail, self.grad_tail
        )
    }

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
}
