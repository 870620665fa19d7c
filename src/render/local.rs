//! Local Lipschitz bounds: a grid of per-cell bounds of |grad f| over the
//! bounds box, with a max-pyramid over it, and the empty radius they give.
//!
//! For a point `c` of the box where `|f(c)| = v`, and any radius `rho`, let
//! `K(rho)` bound |grad f| over every cell meeting the cube `c +- rho`. Each
//! point `x` of the box within `rho` of `c` is joined to `c` by a segment
//! inside the box and inside that cube, so `|f(x) - f(c)| <= K(rho) |x - c|`:
//! the ball of radius `min(rho, v / K(rho))` holds no surface of the box. The
//! empty radius is the best of a few trial radii. Every cell bound is also
//! capped by the global bound, so the radius is never below `v / L`.

use super::field::Field;
use glam::DVec3;
use rayon::prelude::*;

/// Cells per axis of the finest level, by default.
pub const DEFAULT_CELLS: u32 = 32;
/// Cell boxes per `local_lipschitz` call while building.
const BUILD_CHUNK: usize = 64;
/// Trial radii per query.
const TRIALS: u32 = 6;
/// Trials stop once the best radius is within this factor of one that fell short.
const CLOSE: f64 = 1.125;
/// A query reads a pyramid level where the cube spans at most this many
/// cells per axis, minus one.
const MAX_SPAN: usize = 2;
/// Slack, in cells, around a cube's index range (covers rounding of the index).
const INDEX_SLACK: f64 = 1e-7;

/// One level of the pyramid: `n^3` cell bounds, x fastest.
#[derive(Clone, Debug)]
struct Level {
    n: usize,
    k: Vec<f64>,
}

impl Level {
    fn at(&self, x: usize, y: usize, z: usize) -> f64 {
        self.k[(z * self.n + y) * self.n + x]
    }

    /// The level above: each cell the max of (up to) 2 x 2 x 2 cells of this one.
    fn coarser(&self) -> Level {
        let n = self.n.div_ceil(2);
        let mut k = vec![0.0f64; n * n * n];
        for z in 0..self.n {
            for y in 0..self.n {
                for x in 0..self.n {
                    let i = ((z / 2) * n + y / 2) * n + x / 2;
                    k[i] = k[i].max(self.at(x, y, z));
                }
            }
        }
        Level { n, k }
    }
}

/// Per-cell bounds of |grad f| over a grid on the bounds box, for the tracers.
#[derive(Clone, Debug)]
pub struct LocalBounds {
    lo: DVec3,
    hi: DVec3,
    /// Cells per unit length along each axis at the finest level.
    scale: DVec3,
    /// Finest level first, a single cell last.
    levels: Vec<Level>,
}

impl LocalBounds {
    /// The bounds of `field` on `cells^3` cells of its box, each capped by the
    /// global bound `lipschitz`; `None` if the field offers no local bounds
    /// (see [`Field::local_lipschitz`]). Cells are evaluated in parallel.
    pub fn build(field: &dyn Field, lipschitz: f64, cells: u32) -> Option<LocalBounds> {
        let (lo, hi) = field.bounds();
        let n = cells.max(1) as usize;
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
        let mut levels = vec![Level { n, k }];
        while levels[levels.len() - 1].n > 1 {
            let next = levels[levels.len() - 1].coarser();
            levels.push(next);
        }
        let extent = hi - lo;
        let scale = DVec3::select(extent.cmpgt(DVec3::ZERO), n as f64 / extent, DVec3::ZERO);
        Some(LocalBounds { lo, hi, scale, levels })
    }

    /// Cells per axis of the finest level.
    pub fn cells(&self) -> usize {
        self.levels[0].n
    }

    /// The bound of finest cell `(x, y, z)`, each index below [`cells`](Self::cells).
    pub fn cell_bound(&self, x: usize, y: usize, z: usize) -> f64 {
        self.levels[0].at(x, y, z)
    }

    /// The box of finest cell `(x, y, z)` (as evaluated, up to rounding of its corners).
    pub fn cell_box(&self, x: usize, y: usize, z: usize) -> (DVec3, DVec3) {
        let size = (self.hi - self.lo) / self.cells() as f64;
        let lo = self.lo + size * DVec3::new(x as f64, y as f64, z as f64);
        (lo, (lo + size).min(self.hi))
    }

    /// Finest-level index range `[a, b]` along `axis` of the cells meeting `[p - rho, p + rho]`.
    fn range(&self, p: DVec3, rho: f64, axis: usize) -> (usize, usize) {
        let last = (self.levels[0].n - 1) as f64;
        let u = |x: f64| ((x - self.lo[axis]) * self.scale[axis]).clamp(0.0, last);
        let a = u(p[axis] - rho) - INDEX_SLACK;
        let b = u(p[axis] + rho) + INDEX_SLACK;
        (a.max(0.0) as usize, b.min(last) as usize)
    }

    /// The largest bound of the cells meeting the cube `p +- rho`, read at the
    /// finest level where the cube spans at most `MAX_SPAN + 1` cells per axis.
    fn max_over(&self, p: DVec3, rho: f64) -> f64 {
        let (mut x, mut y, mut z) = (self.range(p, rho, 0), self.range(p, rho, 1), self.range(p, rho, 2));
        let mut level = 0;
        while x.1 - x.0 > MAX_SPAN || y.1 - y.0 > MAX_SPAN || z.1 - z.0 > MAX_SPAN {
            level += 1;
            (x, y, z) = ((x.0 / 2, x.1 / 2), (y.0 / 2, y.1 / 2), (z.0 / 2, z.1 / 2));
        }
        let l = &self.levels[level];
        let mut k = 0.0f64;
        for zi in z.0..=z.1 {
            for yi in y.0..=y.1 {
                for xi in x.0..=x.1 {
                    k = k.max(l.at(xi, yi, zi));
                }
            }
        }
        k
    }

    /// A radius about `p` (a point of the box) holding no surface of the box,
    /// given `value = |f(p)|`: the best of `min(rho, value / K(rho))` over a few
    /// trial radii `rho`, found by bisection in log scale between the best
    /// radius achieved and the smallest trial radius that fell short. Never
    /// below `value / L`, since every `K` is at most the global bound `L`.
    pub fn empty_radius(&self, p: DVec3, value: f64) -> f64 {
        if value.is_nan() || value <= 0.0 {
            return 0.0;
        }
        let radius = |rho: f64| {
            let k = self.max_over(p, rho);
            if k > 0.0 {
                rho.min(value / k)
            } else {
                rho
            }
        };
        // No ball is better than the one the cell of p alone allows.
        let own = self.max_over(p, 0.0);
        let mut short = if own > 0.0 { value / own } else { f64::INFINITY };
        let mut best = radius(short);
        for _ in 1..TRIALS {
            if best * CLOSE >= short {
                break;
            }
            let rho = if short.is_finite() {
                (best * short).sqrt()
            } else {
                2.0 * best
            };
            let r = radius(rho);
            if r >= rho {
                best = rho;
            } else {
                best = best.max(r);
                short = rho;
            }
        }
        best
    }
}
