//! The spatial index of a blob set: levels of uniform grids with support
//! and centre lists (see the module docs of [`crate::blobs`]).

use crate::interval::Interval;

/// Cell size of a level, in units of its median support radius. With
/// `x = h / rho`, a cell's list holds the blobs whose centre lies in the cell
/// grown by `rho`, volume `h^3 + 6 h^2 rho + 3 pi h rho^2 + 4/3 pi rho^3`
/// (Steiner), i.e. `(x^3 + 6 x^2 + 3 pi x + 4.19) / 4.19` times the number
/// of supports holding a point (4.9 at `x = 1`, 3.5 at `0.75`, 2.5 at `0.5`),
/// at `(x^3 + 6 x^2 + 3 pi x + 4.19) / x^3` list entries per blob (21, 35,
/// 84): 0.75 balances evaluation time against memory and build time.
pub(super) const CELL_FACTOR: f64 = 0.75;

/// Relative enlargement of support radii in the index (against rounding).
pub(super) const REACH_MARGIN: f64 = 1e-9;
/// Per-blob data read by the evaluation hot loop (sorted order).
#[derive(Clone, Copy, Debug)]
pub(super) struct Packed {
    pub(super) c: [f64; 3],
    pub(super) inv_r2: f64,
    pub(super) st: f64,
}

/// Per-blob data read by the box queries (sorted order).
#[derive(Clone, Copy, Debug)]
pub(super) struct Exact {
    /// Enclosure of `1/R`.
    pub(super) inv_r: Interval,
    /// Enclosure of `1/R^2`.
    pub(super) inv_r2: Interval,
    /// Index into [`BlobSet::blobs`](super::BlobSet::blobs).
    pub(super) orig: u32,
}

/// One level of the index: a uniform grid with its support and centre CSR
/// structures (see the module docs).
#[derive(Clone, Debug)]
pub(super) struct Level {
    origin: [f64; 3],
    h: f64,
    inv_h: f64,
    pub(super) dims: [usize; 3],
    /// Enlargement of cell boxes in the support test, per axis.
    slack: [f64; 3],
    /// Largest support radius (with margin) of the level's blobs.
    pub(super) reach: f64,
    /// `center_start[cell]..center_start[cell + 1]`: the (sorted) blobs whose
    /// centre lies in the cell; absolute indices.
    pub(super) center_start: Vec<u32>,
    /// `sup_items[sup_start[cell]..sup_start[cell + 1]]`: the blobs whose
    /// support meets the cell.
    pub(super) sup_start: Vec<u32>,
    pub(super) sup_items: Vec<u32>,
}

impl Level {
    /// The grid over `[lo, hi]` with cell size about `h0`, grown so that there
    /// are at most `32 n + 32768` cells.
    pub(super) fn with_geometry(lo: [f64; 3], hi: [f64; 3], h0: f64, reach: f64, n: usize) -> Level {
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

    pub(super) fn cells(&self) -> usize {
        self.dims[0] * self.dims[1] * self.dims[2]
    }

    /// Unclamped cell coordinate of `x` along axis `a` (monotone in `x`).
    #[inline(always)]
    pub(super) fn coord(&self, x: f64, a: usize) -> f64 {
        ((x - self.origin[a]) * self.inv_h).floor()
    }

    #[inline(always)]
    pub(super) fn cell_id(&self, i: [usize; 3]) -> usize {
        (i[2] * self.dims[1] + i[1]) * self.dims[0] + i[0]
    }

    /// The cell holding `v`, or `None` outside the grid.
    #[inline(always)]
    pub(super) fn cell_of(&self, v: [f64; 3]) -> Option<usize> {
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
    pub(super) fn cell_range(&self, lo: [f64; 3], hi: [f64; 3]) -> Option<([usize; 3], [usize; 3])> {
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
    pub(super) fn for_each_cell_meeting(&self, c: [f64; 3], r: f64, mut f: impl FnMut(usize)) {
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
