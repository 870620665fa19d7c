//! Local Lipschitz bounds: a grid of per-cell bounds of |grad f| over the
//! bounds box, the maxima of those bounds over growing neighbourhoods of each
//! cell, and the empty radius they give.
//!
//! For a point `p` of the box where `|f(p)| = v`, let `N` be a neighbourhood
//! of `p`'s cell (the cells within `r` of it along each axis), `K` its bound
//! and `rho` the distance from `p` to the walls of `N` that are inside the
//! box. Every point `x` of the box within `rho` of `p` is joined to `p` by a
//! segment inside the box and inside `N`, so `|f(x) - f(p)| <= K |x - p|`: the
//! ball of radius `min(rho, v / K)` holds no surface of the box. The empty
//! radius is the best over the neighbourhoods, a handful of lookups. Every
//! cell bound is also capped by the global bound, so the radius is never
//! below `v / L`.

use super::field::Field;
use glam::DVec3;
use rayon::prelude::*;

/// Cells per axis of the finest level, by default.
pub const DEFAULT_CELLS: u32 = 32;
/// Cell boxes per `local_lipschitz` call while building.
const BUILD_CHUNK: usize = 64;
/// Wall-clock budget for building the grid: the first preview waits for it,
/// so a field whose cells are expensive (noise) gets a coarser grid.
const BUILD_BUDGET: std::time::Duration = std::time::Duration::from_millis(100);
/// Relative slack, in cells, taken off every distance to a neighbourhood's wall
/// (covers the rounding of the point's cell coordinates).
const WALL_SLACK: f64 = 1e-9;

/// The max over `[i - r, i + r]` along `axis` of a field of `n^3` values, x fastest.
fn max_filter(k: &[f64], n: usize, r: usize, axis: usize) -> Vec<f64> {
    let stride = [1, n, n * n][axis];
    (0..k.len())
        .map(|c| {
            let i = (c / stride) % n;
            let (a, b) = (i.saturating_sub(r), (i + r).min(n - 1));
            (a..=b).map(|j| k[c - i * stride + j * stride]).fold(0.0, f64::max)
        })
        .collect()
}

/// The largest grid resolution, `cells` halved as often as needed (down to
/// 4), whose estimated build time fits [`BUILD_BUDGET`], estimated by timing
/// one chunk of cells; `None` if the field offers no local bounds.
fn affordable_cells(field: &dyn Field, cells: usize) -> Option<usize> {
    let (lo, hi) = field.bounds();
    let size = (hi - lo) / cells as f64;
    let probe: Vec<[DVec3; 2]> = (0..BUILD_CHUNK.min(cells * cells * cells))
        .map(|i| {
            let c = DVec3::new(
                (i % cells) as f64,
                ((i / cells) % cells) as f64,
                (i / (cells * cells)) as f64,
            );
            [lo + size * c, lo + size * (c + DVec3::ONE)]
        })
        .collect();
    let mut out = vec![0.0; probe.len()];
    if !field.local_lipschitz(&probe, &mut out) {
        return None;
    }
    // Timed a second time, warm (allocations and caches of the first call).
    let start = std::time::Instant::now();
    field.local_lipschitz(&probe, &mut out);
    let per_cell = start.elapsed().as_secs_f64() / probe.len() as f64;
    let threads = rayon::current_num_threads().max(1) as f64;
    let mut n = cells;
    while n > 4 && per_cell * (n * n * n) as f64 / threads > BUILD_BUDGET.as_secs_f64() {
        n /= 2;
    }
    Some(n)
}

/// Per-cell bounds of |grad f| over a grid on the bounds box, and for every
/// cell the bounds over its neighbourhoods of `0, 1, 2, 4, ...` cells on each
/// side (the last covering the whole grid), for the tracers.
#[derive(Clone, Debug)]
pub struct LocalBounds {
    lo: DVec3,
    hi: DVec3,
    /// Cells per axis.
    n: usize,
    /// Cells per unit length along each axis.
    scale: DVec3,
    /// Cell size along each axis.
    size: DVec3,
    /// Neighbourhood reaches, in cells per side, ascending; the last is at least `n`.
    reach: Vec<usize>,
    /// `k[cell * reach.len() + j]`: the bound over the cells within `reach[j]`
    /// of `cell` along every axis.
    k: Vec<f64>,
}

impl LocalBounds {
    /// The bounds of `field` on at most `cells^3` cells of its box, each
    /// capped by the global bound `lipschitz`; `None` if the field offers no
    /// local bounds (see [`Field::local_lipschitz`]). Cells are evaluated in
    /// parallel; the grid is halved until its estimated build time fits
    /// [`BUILD_BUDGET`].
    pub fn build(field: &dyn Field, lipschitz: f64, cells: u32) -> Option<LocalBounds> {
        let (lo, hi) = field.bounds();
        let n = affordable_cells(field, cells.max(1) as usize)?;
        let size = (hi - lo) / n as f64;
        let edge = |axis: usize, i: usize| {
            if i == n {
                hi[axis]
            } else {
                lo[axis] + size[axis] * i as f64
            }
        };
        let boxes: Vec<[DVec3; 2]> = (0..n * n * n)
            .map(|i| {
                let c = [i % n, (i / n) % n, i / (n * n)];
                [
                    DVec3::new(edge(0, c[0]), edge(1, c[1]), edge(2, c[2])),
                    DVec3::new(edge(0, c[0] + 1), edge(1, c[1] + 1), edge(2, c[2] + 1)),
                ]
            })
            .collect();
        let mut k = vec![0.0; boxes.len()];
        let supported = boxes
            .par_chunks(BUILD_CHUNK)
            .zip(k.par_chunks_mut(BUILD_CHUNK))
            .map(|(b, out)| field.local_lipschitz(b, out))
            .reduce(|| true, |a, b| a && b);
        if !supported {
            return None;
        }
        for v in &mut k {
            // NaN or infinite (unknown) and anything above the global bound: the global bound.
            *v = if v.is_nan() { lipschitz } else { v.min(lipschitz) };
        }
        // Neighbourhood maxima by separable max filters: reach 1, then doubling.
        let mut reach = vec![0];
        let mut levels = vec![k];
        while reach[reach.len() - 1] < n {
            let (r, prev) = (reach[reach.len() - 1], &levels[levels.len() - 1]);
            let step = r.max(1);
            let next = (0..3).fold(prev.clone(), |acc, axis| max_filter(&acc, n, step, axis));
            reach.push(r + step);
            levels.push(next);
        }
        let k = (0..n * n * n).flat_map(|c| levels.iter().map(move |l| l[c])).collect();
        let extent = hi - lo;
        let scale = DVec3::select(extent.cmpgt(DVec3::ZERO), n as f64 / extent, DVec3::ZERO);
        Some(LocalBounds {
            lo,
            hi,
            n,
            scale,
            size,
            reach,
            k,
        })
    }

    /// Cells per axis.
    pub fn cells(&self) -> usize {
        self.n
    }

    /// The bound of cell `(x, y, z)`, each index below [`cells`](Self::cells).
    pub fn cell_bound(&self, x: usize, y: usize, z: usize) -> f64 {
        self.k[((z * self.n + y) * self.n + x) * self.reach.len()]
    }

    /// The box of cell `(x, y, z)` (as evaluated, up to rounding of its corners).
    pub fn cell_box(&self, x: usize, y: usize, z: usize) -> (DVec3, DVec3) {
        let lo = self.lo + self.size * DVec3::new(x as f64, y as f64, z as f64);
        (lo, (lo + self.size).min(self.hi))
    }

    /// A radius about `p` (a point of the box) holding no surface of the box,
    /// given `value = |f(p)|`. For each neighbourhood of `p`'s cell, the ball of
    /// radius `rho` (the distance from `p` to the neighbourhood's walls inside
    /// the box) meets the box only inside it, so `min(rho, value / K)` with `K`
    /// its bound is empty; the best of these. Never below `value / L`, since
    /// the last neighbourhood is the whole grid and every `K` is at most `L`.
    pub fn empty_radius(&self, p: DVec3, value: f64) -> f64 {
        if value.is_nan() || value <= 0.0 {
            return 0.0;
        }
        let last = self.n - 1;
        let u = (p - self.lo) * self.scale;
        let cell = [0, 1, 2].map(|a| (u[a].max(0.0) as usize).min(last));
        let base = ((cell[2] * self.n + cell[1]) * self.n + cell[0]) * self.reach.len();
        let mut best = 0.0f64;
        for (j, &reach) in self.reach.iter().enumerate() {
            let mut rho = f64::INFINITY;
            for a in 0..3 {
                let (i, s) = (cell[a], self.size[a]);
                if i > reach {
                    rho = rho.min((u[a] - (i - reach) as f64 - WALL_SLACK).max(0.0) * s);
                }
                if i + reach < last {
                    rho = rho.min(((i + reach + 1) as f64 - u[a] - WALL_SLACK).max(0.0) * s);
                }
            }
            let k = self.k[base + j];
            let free = if k > 0.0 { value / k } else { f64::INFINITY };
            best = best.max(rho.min(free));
            if free <= rho {
                // Wider neighbourhoods have larger bounds: no better radius.
                break;
            }
        }
        best
    }
}
