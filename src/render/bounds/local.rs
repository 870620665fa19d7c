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
//! below |grad f|, step much further ([`LocalBounds::ray_free`]). A cone
//! steps the same way along its axis, less its width times the bound of
//! |grad f| ([`LocalBounds::cone_free`]).
//!
//! The radius is the best over the neighbourhoods, a handful of lookups
//! (neighbourhoods nest, so of those where f keeps one sign only the widest
//! is looked at). Every cell bound is capped by the global bound, so no
//! radius is ever below `v / L`. What a cell knows is a [`CellFacts`]; how fine
//! the grid is, [`super::plan`] decides.

use crate::cache::{Reader, Writer};
use crate::render::bounds::cell::{facts_of_boxes, widen, Build, CellFacts};
use crate::render::bounds::fine::{Coarse, Fine, FINE_LEVELS};
use crate::render::bounds::grid::{grid_cell_box, reaches, Place};
use crate::render::bounds::store::{read_facts, write_facts};
use crate::render::field::Field;
use crate::render::rounds::gradients;
use glam::DVec3;
use rayon::prelude::*;

/// Cells per axis of the finest level at most, where the render leaves the
/// grid's size to the cost model (`bounds::plan`).
pub const DEFAULT_CELLS: u32 = 32;
/// Cells per side of a brick of the build ([`brick_order`]).
const BRICK: usize = 4;
/// Cell boxes per `local_jets` call while building (one parallel work item):
/// one brick.
const BUILD_CHUNK: usize = BRICK * BRICK * BRICK;
/// The cells of a grid where f may vanish, as the choice of fine cells sees them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Active {
    /// How many cells may hold the surface.
    pub count: usize,
    /// The median over them of their gradient bound over |grad f| at their
    /// centre (infinite where that is 0): how far finer cells could tighten
    /// the bounds where the rays end.
    pub looseness: f64,
}

impl Active {
    /// Of the `cells` (cell `i`'s box `box_of(i)`) of `field`: f and its
    /// gradient at the centre of each cell where f may vanish. A cell's
    /// looseness is its bound over what f needs there: `|grad f|` at the
    /// centre, or `|f| / r` (`r` the half diagonal) if that is more, since
    /// where f is flat but far from 0 steps are long anyway (between small
    /// blobs: such cells made fine cells look worth their build).
    fn of(field: &dyn Field, cells: &[CellFacts], box_of: impl Fn(usize) -> [DVec3; 2]) -> Active {
        let active: Vec<usize> = (0..cells.len()).filter(|&c| cells[c].may_vanish).collect();
        let boxes: Vec<[DVec3; 2]> = active.iter().map(|&c| box_of(c)).collect();
        let centres: Vec<DVec3> = boxes.iter().map(|[lo, hi]| (*lo + *hi) * 0.5).collect();
        let grads = gradients(field, &centres);
        let (xs, ys, zs): (Vec<f64>, Vec<f64>, Vec<f64>) = centres.iter().map(|c| (c.x, c.y, c.z)).collect();
        let mut values = vec![0.0; centres.len()];
        field.eval_batch(&xs, &ys, &zs, &mut values);
        let mut ratios: Vec<f64> = active
            .iter()
            .zip(&grads)
            .zip(values.iter().zip(&boxes))
            .map(|((&c, g), (f, [lo, hi]))| {
                let need = g.length().max(f.abs() / (0.5 * (*hi - *lo).length()));
                if need > 0.0 {
                    f64::from(cells[c].k) / need
                } else {
                    f64::INFINITY
                }
            })
            .collect();
        ratios.sort_unstable_by(f64::total_cmp);
        Active {
            count: ratios.len(),
            looseness: ratios.get(ratios.len() / 2).copied().unwrap_or(0.0),
        }
    }
}

/// Per-cell facts ([`CellFacts`]) on a grid over the bounds box, and for every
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
    /// The global bound, which caps every cell's.
    lipschitz: f64,
    /// Neighbourhood reaches, in cells per side, ascending; the last is at least `n`.
    reach: Vec<usize>,
    /// `facts[cell * reach.len() + j]`: the facts over the cells within
    /// `reach[j]` of `cell` along every axis.
    facts: Vec<CellFacts>,
    /// Per cell, how many of its neighbourhoods, narrowest first, surely hold
    /// no zero of f (they nest, so the widest of these is the one to use).
    quiet: Vec<u8>,
    /// Fine cells in the cells where f may vanish, if asked for.
    fine: Option<Fine>,
}

impl LocalBounds {
    /// The bounds of `field` on `cells^3` cells of its box, each capped by
    /// the global bound `lipschitz`, with `m^3` fine cells in each cell where
    /// f may vanish, `m = refine(those cells)` (none if `m < 2`); `None` if
    /// the field offers no local bounds (see [`Field::local_jets`]) or
    /// `cancelled()` turned true while building (the tracers then use the
    /// global bound). Cells are evaluated in parallel.
    pub fn build(
        field: &dyn Field,
        lipschitz: f64,
        cells: u32,
        refine: &dyn Fn(&Active) -> u32,
        cancelled: &(dyn Fn() -> bool + Sync),
    ) -> Option<LocalBounds> {
        let build = Build {
            cancelled,
            progress: &|_| {},
            prune: true,
        };
        Self::build_with(field, lipschitz, cells, refine, &build)
    }

    /// [`build`](Self::build) run as `build` says: its progress is the share
    /// of the grid's cells built (the fine cells after them are quick).
    pub fn build_with(
        field: &dyn Field,
        lipschitz: f64,
        cells: u32,
        refine: &dyn Fn(&Active) -> u32,
        build: &Build,
    ) -> Option<LocalBounds> {
        let (grid, cells) = Self::grid(field, lipschitz, cells, build)?;
        Some(grid.with_fine(field, &cells, refine, build))
    }

    /// [`Self::build_with`] without fine cells (nor the look at the cells
    /// where f may vanish that chooses them).
    pub fn build_without_fine(field: &dyn Field, lipschitz: f64, cells: u32, build: &Build) -> Option<LocalBounds> {
        Self::grid(field, lipschitz, cells, build).map(|(grid, _)| grid)
    }

    /// The grid without fine cells, and its cells' own facts.
    fn grid(field: &dyn Field, lipschitz: f64, cells: u32, build: &Build) -> Option<(LocalBounds, Vec<CellFacts>)> {
        let (lo, hi) = field.bounds();
        let n = cells.max(1) as usize;
        // Cells by bricks, so that each chunk of the build is a compact
        // region over which the tape prunes well.
        let order = brick_order(n);
        let count = order.len();
        let box_of = |i: usize| grid_cell_box(lo, hi, n, i);
        let by_brick = facts_of_boxes(field, lipschitz, count, BUILD_CHUNK, |k| box_of(order[k]), build)?;
        let mut cells = vec![by_brick[0]; count];
        for (&i, facts) in order.iter().zip(by_brick) {
            cells[i] = facts;
        }
        // Neighbourhoods by separable three-tap merges: reach 1, then doubling.
        let reach = reaches(n);
        let levels = reach.len();
        // Looked up cell after cell: a cell's levels side by side, each
        // level written in as soon as it is merged (first all the cell's
        // own, in parallel: touching fresh pages is a large part of the
        // build).
        let mut facts: Vec<CellFacts> = (0..levels * count).into_par_iter().map(|k| cells[k / levels]).collect();
        let set_level = |facts: &mut [CellFacts], j: usize, level: &[CellFacts]| {
            facts
                .par_chunks_mut(levels * BUILD_CHUNK)
                .zip(level.par_chunks(BUILD_CHUNK))
                .for_each(|(h, level)| {
                    for (h, l) in h.chunks_exact_mut(levels).zip(level) {
                        h[j] = *l;
                    }
                });
        };
        let (mut prev, mut a) = (cells.clone(), cells.clone());
        for j in 1..levels {
            let step = reach[j - 1].max(1);
            widen(&prev, &mut a, n, step, 0);
            widen(&a, &mut prev, n, step, 1);
            widen(&prev, &mut a, n, step, 2);
            std::mem::swap(&mut prev, &mut a);
            set_level(&mut facts, j, &prev);
        }
        let quiet = facts
            .par_chunks(levels)
            .map(|h| h.iter().take_while(|h| !h.may_vanish).count() as u8)
            .collect();
        let grid = LocalBounds::assemble((lo, hi), n, lipschitz, facts, quiet, None);
        Some((grid, cells))
    }

    /// The grid of `n^3` cells over the box `lo..hi` with these facts, its
    /// scales worked out from the box (by the build and by a load alike, so
    /// a loaded grid looks cells up as the built one does).
    fn assemble(
        (lo, hi): (DVec3, DVec3),
        n: usize,
        lipschitz: f64,
        facts: Vec<CellFacts>,
        quiet: Vec<u8>,
        fine: Option<Fine>,
    ) -> LocalBounds {
        let extent = hi - lo;
        LocalBounds {
            lo,
            hi,
            n,
            scale: DVec3::select(extent.cmpgt(DVec3::ZERO), n as f64 / extent, DVec3::ZERO),
            size: extent / n as f64,
            diag: extent.length(),
            lipschitz,
            reach: reaches(n),
            facts,
            quiet,
            fine,
        }
    }

    /// The grid with `m^3` fine cells in each cell where f may vanish, `m =
    /// refine(those cells)` (none if `m < 2`); `cells` are its cells' own
    /// facts (each cell's narrowest neighbourhood's), in cell order.
    fn with_fine(
        mut self,
        field: &dyn Field,
        cells: &[CellFacts],
        refine: &dyn Fn(&Active) -> u32,
        build: &Build,
    ) -> Self {
        let (lo, hi, n) = (self.lo, self.hi, self.n);
        let coarse = Coarse { lo, hi, n, cells };
        let active = Active::of(field, cells, |i| grid_cell_box(lo, hi, n, i));
        self.fine = Fine::build(field, self.lipschitz, &coarse, refine(&active) as usize, build);
        self
    }

    /// Writes the grid ([`LocalBounds::read`] reads it back).
    pub(crate) fn write(&self, w: &mut Writer) {
        w.vec3(self.lo);
        w.vec3(self.hi);
        w.u64(self.n as u64);
        w.f64(self.lipschitz);
        write_facts(w, &self.facts);
        w.bytes(&self.quiet);
        w.u64(u64::from(self.fine.is_some()));
        if let Some(fine) = &self.fine {
            fine.write(w);
        }
    }

    /// A grid that [`LocalBounds::write`] wrote, if it reads back whole and
    /// consistent (its sizes fit its cells; its scales are worked out again
    /// as a build does).
    pub(crate) fn read(r: &mut Reader) -> Option<LocalBounds> {
        let (lo, hi) = (r.vec3()?, r.vec3()?);
        let n = usize::try_from(r.u64()?).ok().filter(|&n| (1..=1 << 12).contains(&n))?;
        let lipschitz = r.f64()?;
        let facts = read_facts(r)?;
        let quiet = r.bytes()?;
        let levels = reaches(n).len();
        let cells = n * n * n;
        let fits =
            facts.len() == cells * levels && quiet.len() == cells && quiet.iter().all(|&q| usize::from(q) <= levels);
        let fine = match r.u64()? {
            0 => None,
            1 => Some(Fine::read(r, n)?),
            _ => return None,
        };
        let ok = fits && lo.is_finite() && hi.is_finite() && lo.cmple(hi).all();
        ok.then(|| LocalBounds::assemble((lo, hi), n, lipschitz, facts, quiet, fine))
    }

    /// Bytes a grid of `cells^3` cells takes while being built (its
    /// neighbourhoods, their per-cell index and the merges' scratch), fine
    /// cells aside.
    pub fn build_bytes(cells: u32) -> u64 {
        let n = cells.max(1) as usize;
        let levels = reaches(n).len() as u64;
        let facts = std::mem::size_of::<CellFacts>() as u64;
        (n as u64).pow(3) * ((levels + 3) * facts + 1)
    }

    /// How many neighbourhoods each cell has (for tests of [`Self::build_bytes`]).
    #[cfg(test)]
    pub(crate) fn levels(&self) -> usize {
        self.reach.len()
    }

    /// The bound of |grad f| over the cell of `p` (a point of the box).
    pub fn cell_bound(&self, p: DVec3) -> f64 {
        let (_, c) = self.locate(p);
        self.cell(c[0], c[1], c[2]).bound(self.lipschitz)
    }

    /// Fine cells per cell along each axis in the cells that have them (1: none).
    pub fn refine(&self) -> usize {
        self.fine.as_ref().map_or(1, |f| f.m)
    }

    /// How many cells have fine cells.
    pub fn refined_cells(&self) -> usize {
        self.fine.as_ref().map_or(0, Fine::blocks)
    }

    /// What the grid knows of fine cell `(x, y, z)` (each below
    /// `cells() * refine()`) on its own, if its cell has fine cells.
    pub fn fine_cell(&self, x: usize, y: usize, z: usize) -> Option<CellFacts> {
        let (fine, n) = (self.fine.as_ref()?, self.n);
        let m = fine.m;
        let index = (z / m * n + y / m) * n + x / m;
        fine.facts(index, [x % m, y % m, z % m]).map(|h| h[0])
    }

    /// The box of fine cell `(x, y, z)` (as evaluated, up to rounding of its corners).
    pub fn fine_cell_box(&self, x: usize, y: usize, z: usize) -> (DVec3, DVec3) {
        let size = self.size / self.refine() as f64;
        let lo = self.lo + size * DVec3::new(x as f64, y as f64, z as f64);
        (lo, (lo + size).min(self.hi))
    }

    /// Bounds `[lo, hi]` of the slope of f along the unit direction `dir`
    /// over the segment from `a` to `b` (points of the box): from the
    /// narrowest neighbourhood of `a`'s cell that holds `b`'s, and of its
    /// fine cell where both lie in fine cells of one cell (the tighter ends).
    pub fn slope_along(&self, a: DVec3, b: DVec3, dir: DVec3) -> (f64, f64) {
        let ((ua, ca), (ub, cb)) = (self.locate(a), self.locate(b));
        let apart = (0..3).map(|i| ca[i].abs_diff(cb[i])).max().unwrap_or(0);
        let index = (ca[2] * self.n + ca[1]) * self.n + ca[0];
        let levels = self.reach.len();
        let j = self.reach.iter().position(|&r| r >= apart).unwrap_or(levels - 1);
        let facts = &self.facts[index * levels + j];
        let l = self.lipschitz;
        let (mut lo, mut hi) = (-facts.max_slope(-dir, l), facts.max_slope(dir, l));
        if apart == 0 {
            if let (Some((pa, ha)), Some((pb, _))) = (self.fine_place(ua, ca), self.fine_place(ub, cb)) {
                let fine_apart = (0..3).map(|i| pa.below[i].abs_diff(pb.below[i])).max().unwrap_or(0);
                if let Some(h) = ha.get(fine_apart) {
                    lo = lo.max(-h.max_slope(-dir, l));
                    hi = hi.min(h.max_slope(dir, l));
                }
            }
        }
        (lo, hi)
    }

    /// The side of a cell along each axis.
    pub fn cell_size(&self) -> DVec3 {
        self.size
    }

    /// Cells per axis.
    pub fn cells(&self) -> usize {
        self.n
    }

    /// What the grid knows of cell `(x, y, z)`, each index below [`cells`](Self::cells).
    pub fn cell(&self, x: usize, y: usize, z: usize) -> CellFacts {
        self.facts[((z * self.n + y) * self.n + x) * self.reach.len()]
    }

    /// The box of cell `(x, y, z)`, as evaluated.
    pub fn cell_box(&self, x: usize, y: usize, z: usize) -> (DVec3, DVec3) {
        let [lo, hi] = grid_cell_box(self.lo, self.hi, self.n, (z * self.n + y) * self.n + x);
        (lo, hi)
    }

    /// `p`'s coordinates in cells, and its cell.
    #[inline]
    fn locate(&self, p: DVec3) -> (DVec3, [usize; 3]) {
        let last = self.n - 1;
        let u = (p - self.lo) * self.scale;
        let cell = |x: f64| (x.max(0.0) as usize).min(last);
        (u, [cell(u.x), cell(u.y), cell(u.z)])
    }

    /// The reaches and the facts of the neighbourhoods of `cell` worth a
    /// look: the widest of those that surely hold no zero, then all that may.
    #[inline]
    fn hoods_of(&self, cell: [usize; 3]) -> (&[usize], &[CellFacts]) {
        let index = (cell[2] * self.n + cell[1]) * self.n + cell[0];
        let levels = self.reach.len();
        let skip = usize::from(self.quiet[index]).saturating_sub(1);
        let base = index * levels;
        (&self.reach[skip..], &self.facts[base + skip..base + levels])
    }

    /// Where `p` lies among the fine cells of its coarse cell, and their
    /// neighbourhoods' facts, if that cell has fine cells.
    #[inline]
    fn fine_place(&self, u: DVec3, cell: [usize; 3]) -> Option<(Place, &[CellFacts])> {
        let fine = self.fine.as_ref()?;
        let index = (cell[2] * self.n + cell[1]) * self.n + cell[0];
        let m = fine.m;
        let uf = u * m as f64;
        let mut fc = [0; 3];
        let mut local = [0; 3];
        for a in 0..3 {
            fc[a] = (uf[a].max(0.0) as usize).clamp(cell[a] * m, cell[a] * m + m - 1);
            local[a] = fc[a] - cell[a] * m;
        }
        let facts = fine.facts(index, local)?;
        Some((Place::new(uf, fc, self.n * m, self.size / m as f64), facts))
    }

    /// A radius about `p` (a point of the box) holding no surface of the box,
    /// given `value = |f(p)|`. For each neighbourhood of `p`'s cell (and of
    /// its fine cell, if any), the ball of radius `rho` (the distance from
    /// `p` to the neighbourhood's walls inside the box) meets the box only
    /// inside it, so `min(rho, value / K)` with `K` its bound is empty, and
    /// all of `rho` where f does not vanish in it; the best of these. Never
    /// below `value / L`, since the last coarse neighbourhood is the whole
    /// grid and every `K` is at most `L`.
    pub fn empty_radius(&self, p: DVec3, value: f64) -> f64 {
        if value.is_nan() || value <= 0.0 {
            return 0.0;
        }
        let (u, cell) = self.locate(p);
        let coarse = Place::new(u, cell, self.n, self.size);
        let (reach, facts) = self.hoods_of(cell);
        let mut best = self.radius_over(&coarse, reach, facts, value);
        if let Some((place, facts)) = self.fine_place(u, cell) {
            best = best.max(self.radius_over(&place, &FINE_REACH, facts, value));
        }
        best
    }

    /// [`empty_radius`](Self::empty_radius) over the nested neighbourhoods
    /// (`reach[j]` cells on each side, facts `facts[j]`) of the cell `place`
    /// lies in.
    fn radius_over(&self, place: &Place, reach: &[usize], facts: &[CellFacts], value: f64) -> f64 {
        let mut best = 0.0f64;
        for (&reach, facts) in reach.iter().zip(facts) {
            let r = reach as f64;
            let mut rho = self.diag;
            for a in 0..3 {
                if reach < place.below[a] {
                    rho = rho.min((place.down[a] + r).max(0.0) * place.size[a]);
                }
                if reach < place.above[a] {
                    rho = rho.min((place.up[a] + r).max(0.0) * place.size[a]);
                }
            }
            if !facts.may_vanish {
                best = best.max(rho);
                continue;
            }
            let k = facts.bound(self.lipschitz);
            let free = if k > 0.0 { value / k } else { f64::INFINITY };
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
    /// of `p`'s cell (and fine cell, if any), up to the wall the ray leaves
    /// it by: all the way where f does not vanish in it or its slope along
    /// `dir` cannot head toward 0, else `|value|` over the steepest slope
    /// toward 0; the best of these. Never below `|value| / L`.
    pub fn ray_free(&self, p: DVec3, dir: DVec3, value: f64) -> f64 {
        if value.is_nan() || value == 0.0 {
            return 0.0;
        }
        let (u, cell) = self.locate(p);
        let coarse = Place::new(u, cell, self.n, self.size);
        let (reach, facts) = self.hoods_of(cell);
        let mut best = self.free_over(&coarse, reach, facts, dir, value);
        if let Some((place, facts)) = self.fine_place(u, cell) {
            best = best.max(self.free_over(&place, &FINE_REACH, facts, dir, value));
        }
        best
    }

    /// [`ray_free`](Self::ray_free) over the nested neighbourhoods
    /// (`reach[j]` cells on each side, facts `facts[j]`) of the cell `place`
    /// lies in.
    fn free_over(&self, place: &Place, reach: &[usize], facts: &[CellFacts], dir: DVec3, value: f64) -> f64 {
        // Per axis: the offset to the first wall ahead (in cells), the cells
        // beyond it before the box's wall, and the ray length per cell.
        let mut offset = [0.0; 3];
        let mut beyond = [0; 3];
        let mut per_cell = [f64::INFINITY; 3];
        for a in 0..3 {
            if dir[a] > 0.0 {
                (offset[a], beyond[a], per_cell[a]) = (place.up[a], place.above[a], place.size[a] / dir[a]);
            } else if dir[a] < 0.0 {
                (offset[a], beyond[a], per_cell[a]) = (place.down[a], place.below[a], place.size[a] / -dir[a]);
            }
        }
        // The direction along which a rise of f brings it to 0.
        let toward_zero = if value > 0.0 { -dir } else { dir };
        let v = value.abs();
        let mut best = 0.0f64;
        for (&reach, facts) in reach.iter().zip(facts) {
            let r = reach as f64;
            let mut exit = self.diag;
            for a in 0..3 {
                if reach < beyond[a] {
                    exit = exit.min((offset[a] + r).max(0.0) * per_cell[a]);
                }
            }
            if !facts.may_vanish {
                best = best.max(exit);
                continue;
            }
            let toward = facts.max_slope(toward_zero, self.lipschitz);
            if toward <= 0.0 {
                best = best.max(exit);
                continue;
            }
            let free = v / toward;
            best = best.max(exit.min(free));
            if free <= exit {
                // Wider neighbourhoods have steeper slopes: no better distance.
                break;
            }
        }
        best
    }

    /// A distance `s` such that no surface of the box lies in the cone of
    /// half-angle `a` (`sin_a`, `cos_a`) about the unit `axis` from its apex
    /// at distance `r` before `p` (a point of the box, where f is `value`)
    /// between distances `r` and `r + s` from the apex. Each point `x` there
    /// is `p + alpha axis + lambda` with `-r (1 - cos a) <= alpha <= s` and
    /// `lambda` across the axis, `|lambda| <= (r + s) sin a`; within a
    /// neighbourhood holding the segment from `p` to `x` (mean value theorem),
    /// `|f(x)| >= |value| - S alpha - B (-alpha) - K |lambda|` for `alpha` of
    /// either sign, with `S` (`B`) the steepest slope toward 0 along (against)
    /// the axis and `K` the bound of |grad f| there. So `s` may grow while
    /// `|value| - B r (1 - cos a) - K r sin a > (S + K sin a) s` and the
    /// frustum stays inside the neighbourhood; the best over the
    /// neighbourhoods of `p`'s cell (and fine cell), as in
    /// [`ray_free`](Self::ray_free). 0 where the front's cross-section itself
    /// is not covered. A grazing cone, whose axis is almost across the
    /// gradient, steps much further than the ball about `p` allows.
    pub fn cone_free(&self, p: DVec3, axis: DVec3, r: f64, (sin_a, cos_a): (f64, f64), value: f64) -> f64 {
        if value.is_nan() || value == 0.0 {
            return 0.0;
        }
        let cone = ConeFront::new(axis, r, (sin_a, cos_a));
        let (u, cell) = self.locate(p);
        let coarse = Place::new(u, cell, self.n, self.size);
        let (reach, facts) = self.hoods_of(cell);
        let mut best = self.cone_over(&coarse, reach, facts, &cone, value);
        if let Some((place, facts)) = self.fine_place(u, cell) {
            best = best.max(self.cone_over(&place, &FINE_REACH, facts, &cone, value));
        }
        best
    }

    /// [`cone_free`](Self::cone_free) over the nested neighbourhoods
    /// (`reach[j]` cells on each side, facts `facts[j]`) of the cell `place`
    /// lies in.
    fn cone_over(&self, place: &Place, reach: &[usize], facts: &[CellFacts], cone: &ConeFront, value: f64) -> f64 {
        let toward_zero = if value > 0.0 { -cone.axis } else { cone.axis };
        let v = value.abs();
        let mut best = 0.0f64;
        for (&reach, facts) in reach.iter().zip(facts) {
            let Some(exit) = cone.exit(place, reach, self.diag) else {
                continue;
            };
            if !facts.may_vanish {
                best = best.max(exit);
                continue;
            }
            let k = facts.bound(self.lipschitz);
            let ahead = facts.max_slope(toward_zero, self.lipschitz).max(0.0);
            let back = facts.max_slope(-toward_zero, self.lipschitz).max(0.0);
            let margin = v - back * cone.behind - k * cone.r * cone.sin_a;
            if margin <= 0.0 {
                // Wider neighbourhoods have larger bounds: no better distance.
                break;
            }
            let per = ahead + k * cone.sin_a;
            let free = if per > 0.0 { margin / per } else { f64::INFINITY };
            best = best.max(exit.min(free));
            if free <= exit {
                break;
            }
        }
        best
    }
}

/// The front of a cone as [`LocalBounds::cone_free`] sees it, with what
/// its walls' tests need worked out once for all the neighbourhoods.
struct ConeFront {
    /// Unit axis.
    axis: DVec3,
    /// How far the front's cap reaches back along the axis behind its
    /// point on the axis, `r (1 - cos a)`.
    behind: f64,
    /// Distance from the apex.
    r: f64,
    /// Sine of the half-angle.
    sin_a: f64,
    /// Per axis, toward the upper wall then the lower one: how far beyond
    /// the front's axis point the front itself reaches, and the reciprocal
    /// of how much further each unit of `s` takes the cone (0: no further).
    walls: [[(f64, f64); 2]; 3],
}

impl ConeFront {
    /// The front at distance `r` from the apex of the cone about the unit
    /// `axis` of half-angle `a`. Along axis `i` the cone between `r` and
    /// `r + s` reaches `s max(u_i, 0) + behind max(-u_i, 0) + (r + s) sin a
    /// sqrt(1 - u_i^2)` beyond the front's axis point (the part across the
    /// axis has `|lambda_i| <= |lambda| sqrt(1 - u_i^2)`), and as far the
    /// other way with `-u_i`.
    fn new(axis: DVec3, r: f64, (sin_a, cos_a): (f64, f64)) -> ConeFront {
        let behind = r * (1.0 - cos_a);
        let walls = std::array::from_fn(|a| {
            let across = sin_a * (1.0 - axis[a] * axis[a]).max(0.0).sqrt();
            [axis[a], -axis[a]].map(|along| {
                let per = along.max(0.0) + across;
                (
                    behind * (-along).max(0.0) + r * across,
                    if per > 0.0 { 1.0 / per } else { 0.0 },
                )
            })
        });
        ConeFront {
            axis,
            behind,
            r,
            sin_a,
            walls,
        }
    }

    /// The longest `s` for which the cone between `r` and `r + s` stays
    /// inside the neighbourhood of `reach` cells about `place`'s cell (walls
    /// on the box's faces aside: beyond them is no surface of the box), at
    /// most `diag`; `None` if the front itself sticks out.
    fn exit(&self, place: &Place, reach: usize, diag: f64) -> Option<f64> {
        let r = reach as f64;
        let mut exit = diag;
        for a in 0..3 {
            let sides = [
                (reach < place.above[a], place.up[a]),
                (reach < place.below[a], place.down[a]),
            ];
            for ((inside, offset), (front, inv_per)) in sides.into_iter().zip(self.walls[a]) {
                if !inside {
                    continue;
                }
                let wall = (offset + r).max(0.0) * place.size[a];
                if front > wall {
                    return None;
                }
                if inv_per > 0.0 {
                    exit = exit.min((wall - front) * inv_per);
                }
            }
        }
        Some(exit)
    }
}

/// The cells of an `n^3` grid (x fastest) brick by brick, each brick of
/// [`BUILD_CHUNK`] cells ([`BRICK`] per side; fewer at the grid's far walls) in
/// x-fastest order, bricks in x-fastest order too.
pub(crate) fn brick_order(n: usize) -> Vec<usize> {
    const SIDE: usize = BRICK;
    let bricks = n.div_ceil(SIDE);
    let mut order = Vec::with_capacity(n * n * n);
    for bz in 0..bricks {
        for by in 0..bricks {
            for bx in 0..bricks {
                for z in bz * SIDE..((bz + 1) * SIDE).min(n) {
                    for y in by * SIDE..((by + 1) * SIDE).min(n) {
                        for x in bx * SIDE..((bx + 1) * SIDE).min(n) {
                            order.push((z * n + y) * n + x);
                        }
                    }
                }
            }
        }
    }
    order
}

/// The reaches of the fine cells' neighbourhoods, in fine cells per side.
const FINE_REACH: [usize; FINE_LEVELS] = {
    let mut r = [0; FINE_LEVELS];
    let mut j = 0;
    while j < FINE_LEVELS {
        r[j] = j;
        j += 1;
    }
    r
};
