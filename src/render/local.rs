//! Local bounds: a grid over the bounds box whose cells each know, from one
//! interval-jet evaluation, whether f may vanish there, a bound of |grad f|
//! and an enclosure of each partial derivative; the same facts merged over
//! growing neighbourhoods of each cell; and the empty distances they give.
//!
//! For a point `p` of the box where `|f(p)| = v`, let `N` be a neighbourhood
//! of `p`'s cell (the cells within `r` of it along each axis), `K` its bound
//! and `rho` the distance from `p` to the walls of `N` that are inside the
//! box. Every point `x` of the box within `rho` of `p` is joined to `p` by a
//! segment inside the box and inside `N`, so `|f(x) - f(p)| <= K |x - p|`: the
//! ball of radius `min(rho, v / K)` holds no surface of the box, and the
//! whole ball of radius `rho` holds none when f vanishes nowhere in `N`.
//!
//! Along a ray of unit direction `u` the slope of f is `u . grad f`, which the
//! partials' enclosures bound from below and above over `N` (mean value
//! theorem for the Clarke gradient, which the enclosures hold): stepping
//! toward a zero needs the slope's sign, and grazing rays, whose slope is far
//! below |grad f|, step much further ([`LocalBounds::ray_free`]).
//!
//! The radius is the best over the neighbourhoods, a handful of lookups.
//! Every cell bound is capped by the global bound, so no radius is ever below
//! `v / L`.

use super::field::Field;
use crate::lipschitz::Jet;
use glam::DVec3;
use rayon::prelude::*;

/// Cells per axis of the finest level, by default.
pub const DEFAULT_CELLS: u32 = 32;
/// Cell boxes per `local_jets` call while building (one parallel work item).
const BUILD_CHUNK: usize = 64;
/// Relative slack, in cells, taken off every distance to a neighbourhood's wall
/// (covers the rounding of the point's cell coordinates).
const WALL_SLACK: f64 = 1e-9;
/// Relative slack added to every slope bound (covers the rounding of the
/// dot product of the direction with the partials' enclosures).
const SLOPE_SLACK: f64 = 1e-12;

/// Where a point lies in its cell along one axis ([`LocalBounds::offsets`]).
struct Offsets {
    down: f64,
    up: f64,
    below: usize,
    above: usize,
}

/// What the grid knows of f over one cell, or a neighbourhood of cells.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hood {
    /// Upper bound of |grad f| (at most the global bound).
    pub k: f64,
    /// Lower ends of the enclosures of the partials (at least `-k`).
    pub g_lo: [f64; 3],
    /// Upper ends of the enclosures of the partials (at most `k`).
    pub g_hi: [f64; 3],
    /// False when f surely keeps one sign (never 0) all over it.
    pub may_vanish: bool,
}

impl Hood {
    /// A cell's facts from its jet, capped by the global bound `lipschitz`.
    /// Unknown or unbounded parts fall back to the cap; f counts as
    /// non-vanishing only where its enclosure is finite, excludes 0, and every
    /// op had a finite slope (so no square root reached a negative argument).
    fn of_jet(jet: &Jet, lipschitz: f64) -> Hood {
        let k = if jet.k.is_nan() {
            lipschitz
        } else {
            jet.k.min(lipschitz)
        };
        let sure = |lo: f64, hi: f64| !(lo.is_nan() || hi.is_nan());
        let g_lo = jet.g.map(|g| if sure(g.lo, g.hi) { g.lo.max(-k) } else { -k });
        let g_hi = jet.g.map(|g| if sure(g.lo, g.hi) { g.hi.min(k) } else { k });
        let one_sign = jet.v.lo.is_finite() && jet.v.hi.is_finite() && (jet.v.lo > 0.0 || jet.v.hi < 0.0);
        Hood {
            k,
            g_lo,
            g_hi,
            may_vanish: !(one_sign && jet.k.is_finite()),
        }
    }

    /// What holds over both `self` and `o`.
    fn merge(self, o: Hood) -> Hood {
        Hood {
            k: self.k.max(o.k),
            g_lo: [0, 1, 2].map(|a| self.g_lo[a].min(o.g_lo[a])),
            g_hi: [0, 1, 2].map(|a| self.g_hi[a].max(o.g_hi[a])),
            may_vanish: self.may_vanish || o.may_vanish,
        }
    }

    /// Bounds `[lo, hi]` of the slope `u . grad f` along the unit vector `u`.
    fn slope(&self, u: DVec3) -> (f64, f64) {
        let (mut lo, mut hi, mut mag) = (0.0, 0.0, 0.0);
        for a in 0..3 {
            let (p, q) = (u[a] * self.g_lo[a], u[a] * self.g_hi[a]);
            lo += p.min(q);
            hi += p.max(q);
            mag += p.abs().max(q.abs());
        }
        let slack = SLOPE_SLACK * mag;
        ((lo - slack).max(-self.k), (hi + slack).min(self.k))
    }
}

/// The merge of `levels` over `[i - r, i + r]` along `axis`, given the merge
/// over `[i - r/2, i + r/2]` (`step = r/2`, or 1 from single cells): three
/// taps per cell, clipped to the grid.
fn widen(prev: &[Hood], n: usize, step: usize, axis: usize) -> Vec<Hood> {
    let stride = [1, n, n * n][axis];
    (0..prev.len())
        .map(|c| {
            let i = (c / stride) % n;
            let mut h = prev[c];
            if i >= step {
                h = h.merge(prev[c - step * stride]);
            } else if i > 0 {
                h = h.merge(prev[c - i * stride]);
            }
            if i + step < n {
                h = h.merge(prev[c + step * stride]);
            } else if i + 1 < n {
                h = h.merge(prev[c + (n - 1 - i) * stride]);
            }
            h
        })
        .collect()
}

/// Jet cost units (see [`Field::local_cost`]) each pixel of the image may
/// spend on building local bounds (a unit took 0.06 to 0.3 us on the
/// examples, 0.15 typically). Measured at 512x384: Barth's sextic renders in
/// 0.45 s with 32^3 cells and 0.63 s with 16^3 (its cells cost 36 units: 6
/// per pixel), the tangle cube about as fast with either; the Kummer quartic
/// (37 units) needs 32^3 too; Clebsch's cubic (63 units) needs 15.7
/// evaluations per pixel with 32^3 and 23.4 with 16^3 in the same time, and
/// 10 000 small blobs (58 units) render in 0.56 s with 32^3 and 0.81 s with
/// 16^3; noise fields (over 1 500 units) get 8^3.
const UNITS_PER_PIXEL: f64 = 12.0;

/// The finest grid for an image of `pixels`: `max` cells per axis, halved
/// as often as needed (down to 4) until `cells^3` times the field's cost per
/// cell fits [`UNITS_PER_PIXEL`] per pixel, scaled down where the bound
/// `lipschitz` is hardly above |grad f| near the surface
/// ([`looseness`] below 2: finer cells could not bound f much better; a
/// coarse grid still gives the one-signed regions and the slopes along
/// rays). Depends on the field and the image only, so a render evaluates
/// the same points on every machine.
pub fn affordable_cells(field: &dyn Field, max: u32, pixels: usize, lipschitz: f64) -> u32 {
    let cost = field.local_cost();
    let fits = |budget: f64| {
        let mut n = max.max(1);
        while n > 4 && f64::from(n).powi(3) * cost > budget {
            n /= 2;
        }
        n
    };
    let full = UNITS_PER_PIXEL * pixels as f64;
    let n = fits(full);
    if n <= 8 || !field.local_jets(&[], &mut []) {
        // Coarse anyway, or no local bounds at all: no need to look closer.
        return n;
    }
    let loose = looseness(field, lipschitz);
    fits(full * (loose - 1.0).clamp(1.0 / 16.0, 1.0))
}

/// How far the bound `lipschitz` is above |grad f| near the surface: its
/// ratio to the 90th percentile of |grad f| sampled where f changes sign
/// between neighbours of a 17^3 lattice over the box (infinite when the
/// lattice sees no sign change). Near 1 for distance-like fields, where a
/// finer grid of local bounds buys little.
pub fn looseness(field: &dyn Field, lipschitz: f64) -> f64 {
    const N: usize = 17;
    let (lo, hi) = field.bounds();
    let at = |i: usize| {
        let c = DVec3::new((i % N) as f64, ((i / N) % N) as f64, (i / (N * N)) as f64);
        lo + (hi - lo) * c / (N - 1) as f64
    };
    let points: Vec<DVec3> = (0..N * N * N).map(at).collect();
    let [xs, ys, zs] = [0, 1, 2].map(|a| points.iter().map(|p| p[a]).collect::<Vec<f64>>());
    let mut f = vec![0.0; points.len()];
    field.eval_batch(&xs, &ys, &zs, &mut f);
    let mut near: Vec<DVec3> = Vec::new();
    for i in 0..points.len() {
        for stride in [1, N, N * N] {
            let j = i + stride;
            let inside = (stride == 1 && i % N + 1 < N)
                || (stride == N && (i / N) % N + 1 < N)
                || (stride == N * N && j < points.len());
            if inside && (f[i] > 0.0) != (f[j] > 0.0) && f[i].is_finite() && f[j].is_finite() {
                near.push(if f[i].abs() < f[j].abs() { points[i] } else { points[j] });
            }
        }
    }
    let mut g: Vec<f64> = near
        .iter()
        .map(|&p| field.eval_grad(p).1.length())
        .filter(|g| g.is_finite())
        .collect();
    if g.is_empty() {
        return f64::INFINITY;
    }
    g.sort_by(f64::total_cmp);
    lipschitz / g[(g.len() * 9 / 10).min(g.len() - 1)].max(f64::MIN_POSITIVE)
}

/// Per-cell facts ([`Hood`]) on a grid over the bounds box, and for every
/// cell the same over its neighbourhoods of `0, 1, 2, 4, ...` cells on each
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
    /// The box's diagonal: no empty distance needs to be longer.
    diag: f64,
    /// Neighbourhood reaches, in cells per side, ascending; the last is at least `n`.
    reach: Vec<usize>,
    /// `hoods[cell * reach.len() + j]`: the facts over the cells within
    /// `reach[j]` of `cell` along every axis.
    hoods: Vec<Hood>,
    /// Per cell, how many of its neighbourhoods, narrowest first, surely hold
    /// no zero of f (they nest, so the widest of these is the one to use).
    quiet: Vec<u8>,
}

impl LocalBounds {
    /// The bounds of `field` on `cells^3` cells of its box, each capped by
    /// the global bound `lipschitz`; `None` if the field offers no local
    /// bounds (see [`Field::local_jets`]). Cells are evaluated in parallel.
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
        let mut jets = vec![Jet::default(); boxes.len()];
        let supported = boxes
            .par_chunks(BUILD_CHUNK)
            .zip(jets.par_chunks_mut(BUILD_CHUNK))
            .map(|(b, out)| field.local_jets(b, out))
            .reduce(|| true, |a, b| a && b);
        if !supported {
            return None;
        }
        let cells: Vec<Hood> = jets.iter().map(|j| Hood::of_jet(j, lipschitz)).collect();
        // Neighbourhoods by separable three-tap merges: reach 1, then doubling.
        let mut reach = vec![0];
        let mut levels = vec![cells];
        while reach[reach.len() - 1] < n {
            let (r, prev) = (reach[reach.len() - 1], &levels[levels.len() - 1]);
            let step = r.max(1);
            let next = (0..3).fold(prev.clone(), |acc, axis| widen(&acc, n, step, axis));
            reach.push(r + step);
            levels.push(next);
        }
        let hoods: Vec<Hood> = (0..n * n * n).flat_map(|c| levels.iter().map(move |l| l[c])).collect();
        let quiet = hoods
            .chunks(reach.len())
            .map(|h| h.iter().take_while(|h| !h.may_vanish).count() as u8)
            .collect();
        let extent = hi - lo;
        let scale = DVec3::select(extent.cmpgt(DVec3::ZERO), n as f64 / extent, DVec3::ZERO);
        Some(LocalBounds {
            lo,
            hi,
            n,
            scale,
            size,
            diag: extent.length(),
            reach,
            hoods,
            quiet,
        })
    }

    /// Cells per axis.
    pub fn cells(&self) -> usize {
        self.n
    }

    /// What the grid knows of cell `(x, y, z)`, each index below [`cells`](Self::cells).
    pub fn cell(&self, x: usize, y: usize, z: usize) -> Hood {
        self.hoods[((z * self.n + y) * self.n + x) * self.reach.len()]
    }

    /// The box of cell `(x, y, z)` (as evaluated, up to rounding of its corners).
    pub fn cell_box(&self, x: usize, y: usize, z: usize) -> (DVec3, DVec3) {
        let lo = self.lo + self.size * DVec3::new(x as f64, y as f64, z as f64);
        (lo, (lo + self.size).min(self.hi))
    }

    /// `p`'s coordinates in cells, and its cell.
    fn locate(&self, p: DVec3) -> (DVec3, [usize; 3]) {
        let last = self.n - 1;
        let u = (p - self.lo) * self.scale;
        (u, [0, 1, 2].map(|a| (u[a].max(0.0) as usize).min(last)))
    }

    /// The facts over the neighbourhoods of `cell` worth a look, with their
    /// reaches: the widest of those that surely hold no zero, then all that
    /// may.
    fn hoods_of(&self, cell: [usize; 3]) -> impl Iterator<Item = (usize, &Hood)> {
        let index = (cell[2] * self.n + cell[1]) * self.n + cell[0];
        let base = index * self.reach.len();
        let skip = usize::from(self.quiet[index]).saturating_sub(1);
        self.reach
            .iter()
            .copied()
            .zip(&self.hoods[base..base + self.reach.len()])
            .skip(skip)
    }

    /// For each axis, where `p` lies in its cell: the distances, in cells, to
    /// the cell's lower and upper walls (less the slack), and how many cells
    /// lie beyond it below and above before the box's walls.
    fn offsets(&self, u: DVec3, cell: [usize; 3]) -> [Offsets; 3] {
        [0, 1, 2].map(|a| Offsets {
            down: u[a] - cell[a] as f64 - WALL_SLACK,
            up: (cell[a] + 1) as f64 - u[a] - WALL_SLACK,
            below: cell[a],
            above: self.n - 1 - cell[a],
        })
    }

    /// A radius about `p` (a point of the box) holding no surface of the box,
    /// given `value = |f(p)|`. For each neighbourhood of `p`'s cell, the ball of
    /// radius `rho` (the distance from `p` to the neighbourhood's walls inside
    /// the box) meets the box only inside it, so `min(rho, value / K)` with `K`
    /// its bound is empty, and all of `rho` where f does not vanish in it; the
    /// best of these. Never below `value / L`, since the last neighbourhood is
    /// the whole grid and every `K` is at most `L`.
    pub fn empty_radius(&self, p: DVec3, value: f64) -> f64 {
        if value.is_nan() || value <= 0.0 {
            return 0.0;
        }
        let (u, cell) = self.locate(p);
        let offsets = self.offsets(u, cell);
        let mut best = 0.0f64;
        for (reach, hood) in self.hoods_of(cell) {
            let mut rho = self.diag;
            for (o, s) in offsets.iter().zip(self.size.to_array()) {
                if reach < o.below {
                    rho = rho.min((o.down + reach as f64).max(0.0) * s);
                }
                if reach < o.above {
                    rho = rho.min((o.up + reach as f64).max(0.0) * s);
                }
            }
            if !hood.may_vanish {
                best = best.max(rho);
                continue;
            }
            let free = if hood.k > 0.0 { value / hood.k } else { f64::INFINITY };
            best = best.max(rho.min(free));
            if free <= rho {
                // Wider neighbourhoods have larger bounds: no better radius.
                break;
            }
        }
        best
    }

    /// A distance `s` such that f, which is `value` at `p` (a point of the
    /// box), has no zero on the segment from `p` along the unit direction
    /// `dir` up to `s` or to where it leaves the box. For each neighbourhood
    /// of `p`'s cell, up to the wall the ray leaves it by: all the way where f
    /// does not vanish in it or its slope along `dir` cannot head toward 0,
    /// else `|value|` over the steepest slope toward 0; the best of these.
    /// Never below `|value| / L`.
    pub fn ray_free(&self, p: DVec3, dir: DVec3, value: f64) -> f64 {
        if value.is_nan() || value == 0.0 {
            return 0.0;
        }
        let (u, cell) = self.locate(p);
        let offsets = self.offsets(u, cell);
        // Per axis: the offset to the first wall ahead (in cells), the cells
        // beyond it before the box's wall, and the ray length per cell.
        let ahead = [0, 1, 2].map(|a| {
            let o = &offsets[a];
            match dir[a] {
                d if d > 0.0 => (o.up, o.above, self.size[a] / d),
                d if d < 0.0 => (o.down, o.below, self.size[a] / -d),
                _ => (0.0, 0, f64::INFINITY),
            }
        });
        let mut best = 0.0f64;
        for (reach, hood) in self.hoods_of(cell) {
            let mut exit = self.diag;
            for &(offset, beyond, per_cell) in &ahead {
                if reach < beyond {
                    exit = exit.min((offset + reach as f64).max(0.0) * per_cell);
                }
            }
            // The slope that would bring f to 0: negative where f > 0.
            let toward = if value > 0.0 {
                -hood.slope(dir).0
            } else {
                hood.slope(dir).1
            };
            if !hood.may_vanish || toward <= 0.0 {
                best = best.max(exit);
                continue;
            }
            let free = value.abs() / toward;
            best = best.max(exit.min(free));
            if free <= exit {
                // Wider neighbourhoods have steeper slopes: no better distance.
                break;
            }
        }
        best
    }
}
