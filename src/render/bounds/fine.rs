//! Fine cells for the local bounds where the surface may be: each coarse
//! cell of the grid in which f may vanish is split into `m^3` fine cells,
//! each with its own interval jet, and the facts over the fine cells within
//! 0, 1 and 2 fine cells of each ([`FINE_LEVELS`]).
//!
//! Near a bumpy surface (small blobs, a thin sheet) the coarse cells' bounds
//! are close to the global one; a uniformly finer grid fixes that but costs
//! `m^3` times more everywhere, while the surface meets only a few coarse
//! cells. Away from the surface the coarse cells keep one sign and are
//! crossed whole, so fine cells are needed only there.
//!
//! A fine neighbourhood reaching into a coarse cell that has no fine cells
//! uses that coarse cell's facts for its part (they hold over the whole
//! coarse cell, so over each of its fine cells): every fine facts is sound.

use crate::cache::{Reader, Writer};
use crate::render::bounds::cell::{facts_of_boxes, Build, CellFacts};
use crate::render::bounds::grid::grid_cell_box;
use crate::render::bounds::store::{read_facts, write_facts};
use crate::render::field::Field;
use glam::DVec3;
use rayon::prelude::*;

/// Neighbourhoods kept per fine cell: level `j` holds the fine cells within
/// `j` of it along every axis.
pub(crate) const FINE_LEVELS: usize = 3;
/// Padding of a block while merging: the widest reach.
const PAD: usize = FINE_LEVELS - 1;
/// No block (a coarse cell without fine cells).
const NONE: u32 = u32::MAX;
/// Fine cells per `local_jets` call while building.
const CHUNK: usize = 64;
/// Most fine cells in all (about 100 bytes each): `m` is halved until they fit.
const MAX_FINE_CELLS: usize = 1 << 23;

/// Fine cells in the coarse cells where f may vanish.
#[derive(Clone, Debug)]
pub(crate) struct Fine {
    /// Fine cells per coarse cell along each axis.
    pub m: usize,
    /// Per coarse cell, the index of its block of fine cells, or [`NONE`].
    block_of: Vec<u32>,
    /// `facts[((block * m^3) + local) * FINE_LEVELS + j]`: the facts over the
    /// fine cells within `j` of fine cell `local` (x fastest) of `block`.
    facts: Vec<CellFacts>,
}

/// What [`Fine::build`] needs of the coarse grid.
pub(crate) struct Coarse<'a> {
    /// The box's lower corner.
    pub lo: DVec3,
    /// The box's upper corner.
    pub hi: DVec3,
    /// Coarse cells per axis.
    pub n: usize,
    /// Each coarse cell's own facts (x fastest).
    pub cells: &'a [CellFacts],
}

impl Fine {
    /// Fine cells, `m` per axis, in every coarse cell where f may vanish;
    /// `None` if there are none, the field offers no local bounds, or
    /// `cancelled()` turned true while building.
    pub fn build(field: &dyn Field, lipschitz: f64, coarse: &Coarse, m: usize, build: &Build) -> Option<Fine> {
        let n = coarse.n;
        let active: Vec<usize> = (0..n * n * n).filter(|&c| coarse.cells[c].may_vanish).collect();
        let mut m = m;
        while m >= 2 && active.len() * m * m * m > MAX_FINE_CELLS {
            m /= 2;
        }
        if active.is_empty() || m < 2 {
            return None;
        }
        let mut block_of = vec![NONE; n * n * n];
        for (b, &c) in active.iter().enumerate() {
            block_of[c] = b as u32;
        }
        let per = m * m * m;
        let box_of = |i: usize| {
            let (c, l) = (active[i / per], i % per);
            let [c0, c1] = grid_cell_box(coarse.lo, coarse.hi, n, c);
            let lc = [l % m, (l / m) % m, l / (m * m)];
            let corner = |k: usize| {
                DVec3::from_array(std::array::from_fn(|a| match lc[a] + k {
                    0 => c0[a],
                    j if j == m => c1[a],
                    j => c0[a] + (c1[a] - c0[a]) * j as f64 / m as f64,
                }))
            };
            [corner(0), corner(1)]
        };
        let own = facts_of_boxes(
            field,
            lipschitz,
            active.len() * per,
            CHUNK,
            box_of,
            &Build {
                progress: &|_| {},
                ..*build
            },
        )?;
        let nf = n * m;
        // The level-0 facts of the fine cell at fine coordinates `g`, from the
        // fine cells of its coarse cell, or that coarse cell's own.
        let fetch = |g: [usize; 3]| {
            let c = (g[2] / m * n + g[1] / m) * n + g[0] / m;
            match block_of[c] {
                NONE => coarse.cells[c],
                b => own[b as usize * per + ((g[2] % m) * m + g[1] % m) * m + g[0] % m],
            }
        };
        let w = m + 2 * PAD;
        let mut facts = vec![own[0]; own.len() * FINE_LEVELS];
        facts.par_chunks_mut(per * FINE_LEVELS).zip(&active).for_each_init(
            || (vec![None; w * w * w], vec![None; w * w * w]),
            |(pad, spare), (out, &c)| {
                let base = [c % n, (c / n) % n, c / (n * n)].map(|x| (x * m) as isize - PAD as isize);
                // The padded block; `None` outside the box.
                for (i, h) in pad.iter_mut().enumerate() {
                    let q = [i % w, (i / w) % w, i / (w * w)];
                    let g: [isize; 3] = std::array::from_fn(|a| base[a] + q[a] as isize);
                    *h = g
                        .iter()
                        .all(|&x| x >= 0 && (x as usize) < nf)
                        .then(|| fetch(g.map(|x| x as usize)));
                }
                let inner = |i: usize| {
                    let q = [i % m + PAD, (i / m) % m + PAD, i / (m * m) + PAD];
                    (q[2] * w + q[1]) * w + q[0]
                };
                for j in 0..FINE_LEVELS {
                    if j > 0 {
                        for axis in 0..3 {
                            widen_padded(pad, spare, w, axis);
                            std::mem::swap(pad, spare);
                        }
                    }
                    for l in 0..per {
                        out[l * FINE_LEVELS + j] = pad[inner(l)].expect("inner cells are in the box");
                    }
                }
            },
        );
        Some(Fine { m, block_of, facts })
    }

    /// The facts over the neighbourhoods ([`FINE_LEVELS`]) of the fine cell
    /// `local` (per axis, below `m`) of coarse cell `coarse`, if it has fine cells.
    pub fn facts(&self, coarse: usize, local: [usize; 3]) -> Option<&[CellFacts]> {
        let b = self.block_of[coarse];
        if b == NONE {
            return None;
        }
        let m = self.m;
        let i = (b as usize * m * m * m + (local[2] * m + local[1]) * m + local[0]) * FINE_LEVELS;
        Some(&self.facts[i..i + FINE_LEVELS])
    }

    /// How many coarse cells have fine cells.
    pub fn blocks(&self) -> usize {
        self.facts.len() / (self.m * self.m * self.m * FINE_LEVELS)
    }

    /// Writes the fine cells ([`Fine::read`] reads them back).
    pub(crate) fn write(&self, w: &mut Writer) {
        w.u64(self.m as u64);
        w.words(self.block_of.iter().map(|&b| u64::from(b)));
        write_facts(w, &self.facts);
    }

    /// Fine cells that [`Fine::write`] wrote for a grid of `n^3` cells, if
    /// they fit one: every block index names a block, every block is there.
    pub(crate) fn read(r: &mut Reader, n: usize) -> Option<Fine> {
        let m = usize::try_from(r.u64()?).ok().filter(|&m| (2..=1 << 10).contains(&m))?;
        let block_of: Vec<u32> = r
            .words()?
            .into_iter()
            .map(u32::try_from)
            .collect::<Result<_, _>>()
            .ok()?;
        let facts = read_facts(r)?;
        let per = m * m * m * FINE_LEVELS;
        let blocks = facts.len() / per;
        let fits = block_of.len() == n * n * n
            && facts.len() == blocks * per
            && blocks > 0
            && block_of.iter().all(|&b| b == NONE || (b as usize) < blocks);
        fits.then_some(Fine { m, block_of, facts })
    }
}

/// One three-tap merge along `axis` of a padded `w^3` block into `out`
/// (reach grows by one); cells outside the box (`None`) stay outside and
/// add nothing.
fn widen_padded(p: &[Option<CellFacts>], out: &mut [Option<CellFacts>], w: usize, axis: usize) {
    let stride = [1, w, w * w][axis];
    for (c, o) in out.iter_mut().enumerate() {
        *o = p[c].map(|mut h| {
            let i = (c / stride) % w;
            if let Some(l) = p.get(c.wrapping_sub(stride)).filter(|_| i > 0).copied().flatten() {
                h = h.merge(l);
            }
            if let Some(r) = p.get(c + stride).filter(|_| i + 1 < w).copied().flatten() {
                h = h.merge(r);
            }
            h
        });
    }
}
