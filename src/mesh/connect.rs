//! The triangles: two per crossed edge, from the vertices of the four
//! cells around it, and the seams where a cell's cycle was cut in two.

use super::cell::{across, segment_face, NONE};
use super::contour::{Split, SurfaceCell};
use super::grid::Grid;
use rayon::prelude::*;

/// The surface cells, sorted by key, for lookups.
pub struct Cells<'a>(pub &'a [SurfaceCell]);

impl Cells<'_> {
    fn get(&self, i: [usize; 3]) -> Option<&SurfaceCell> {
        let at = self.0.binary_search_by_key(&Grid::key(i), |c| c.key).ok()?;
        Some(&self.0[at])
    }

    /// The vertex of cell `i` for its edge `e`.
    fn vertex(&self, i: [usize; 3], e: usize) -> Option<u32> {
        Some(self.get(i)?.vertex[e]).filter(|&v| v != NONE)
    }

    /// The quad of the crossed edge along axis `a` at the low corner of
    /// cell `i`, counter-clockwise seen from the edge's outside end.
    fn quad(&self, i: [usize; 3], a: usize) -> Option<[u32; 4]> {
        let e = a * 4;
        let cell = self.get(i)?;
        let here = Some(cell.vertex[e]).filter(|&v| v != NONE)?;
        let (u, v) = across(a);
        let iu = step(i, u, -1)?;
        let iv = step(i, v, -1)?;
        let iuv = step(iu, v, -1)?;
        // Counter-clockwise about +a: (u-, v-), (u+, v-), (u+, v+), (u-, v+).
        let q = [
            self.vertex(iuv, e + 3)?,
            self.vertex(iv, e + 2)?,
            here,
            self.vertex(iu, e + 1)?,
        ];
        // Corner 0 inside: the outside is towards +a.
        Some(if cell.inside & 1 == 1 {
            q
        } else {
            [q[3], q[2], q[1], q[0]]
        })
    }
}

/// Cell `i` moved by `by` (-1 or 1) along `axis` (none below 0).
fn step(i: [usize; 3], axis: usize, by: isize) -> Option<[usize; 3]> {
    let mut j = i;
    j[axis] = j[axis].checked_add_signed(by)?;
    Some(j)
}

/// The triangles of every crossed edge, each owned by the cell at whose
/// low corner it is.
pub fn triangles(cells: &Cells, positions: &[[f64; 3]]) -> Vec<[u32; 3]> {
    cells
        .0
        .par_iter()
        .flat_map_iter(|c| {
            let i = Grid::unkey(c.key);
            (0..3)
                .filter_map(move |a| Some(split(cells.quad(i, a)?, positions)))
                .flatten()
        })
        .collect()
}

/// A quad as two triangles, split along its shorter diagonal.
fn split(q: [u32; 4], positions: &[[f64; 3]]) -> [[u32; 3]; 2] {
    let dist = |a: u32, b: u32| {
        let (p, r) = (positions[a as usize], positions[b as usize]);
        (0..3).map(|k| (p[k] - r[k]).powi(2)).sum::<f64>()
    };
    if dist(q[0], q[2]) <= dist(q[1], q[3]) {
        [[q[0], q[1], q[2]], [q[0], q[2], q[3]]]
    } else {
        [[q[0], q[1], q[3]], [q[1], q[2], q[3]]]
    }
}

/// The vertices at a cut segment `[e1, e2]` of cell `i`, which lies on a
/// face shared with cell `N`: `A(e1) != A(e2)` on this side and `N(e1),
/// N(e2)` on the other, `N`'s key, and whether the quad of `e1` runs from
/// `A(e1)` to `N(e1)`.
struct Sides {
    a: [u32; 2],
    n: [u32; 2],
    n_key: u64,
    forward: bool,
}

fn sides(cells: &Cells, i: [usize; 3], cut: [u8; 2]) -> Option<Sides> {
    let [e1, e2] = cut.map(usize::from);
    let (g, side) = segment_face(e1, e2);
    let n = step(i, g, if side == 1 { 1 } else { -1 })?;
    // The same edge seen from N: the bit of axis g flips.
    let mirror = |e: usize| e ^ if g == (e / 4 + 1) % 3 { 1 } else { 2 };
    let a = [cells.vertex(i, e1)?, cells.vertex(i, e2)?];
    let nv = [cells.vertex(n, mirror(e1))?, cells.vertex(n, mirror(e2))?];
    // The quad of e1 is owned by the cell at whose low corner e1 is.
    let axis = e1 / 4;
    let (u, v) = across(axis);
    let owner = step(step(i, u, (e1 & 1) as isize)?, v, (e1 >> 1 & 1) as isize)?;
    let q = cells.quad(owner, axis)?;
    let at = q.iter().position(|&x| x == a[0])?;
    Some(Sides {
        a,
        n: nv,
        n_key: Grid::key(n),
        forward: q[(at + 1) % 4] == nv[0],
    })
}

/// The triangles closing the hole a cut leaves: the polygon `A(e1), A(e2),
/// N(e2), N(e1)` (see [`Sides`]; `N(e1) = N(e2)` unless `N` cut its cycle
/// at this segment too, in which case the cell with the smaller key closes
/// it), wound against the quad of `e1` along their shared edge.
pub fn seam(cells: &Cells, key: u64, cut: [u8; 2]) -> Vec<[u32; 3]> {
    let Some(s) = sides(cells, Grid::unkey(key), cut) else {
        return Vec::new();
    };
    if s.n[0] != s.n[1] && s.n_key < key {
        return Vec::new();
    }
    let ([a1, a2], [n1, n2]) = (s.a, s.n);
    let mut ring = if s.forward {
        vec![n1, a1, a2, n2]
    } else {
        vec![a1, n1, n2, a2]
    };
    ring.dedup();
    if ring.first() == ring.last() {
        ring.pop();
    }
    fan(&ring)
}

/// The triangles between the arcs' vertices of a cycle cut three times or
/// more: each seam holds one edge between consecutive arcs' vertices, and
/// the polygon of those vertices, wound against the seams, closes the rest.
pub fn hub(cells: &Cells, split: &Split) -> Vec<[u32; 3]> {
    let i = Grid::unkey(split.key);
    if split.cuts.len() < 3 {
        return Vec::new();
    }
    let ring: Option<Vec<u32>> = split.cuts.iter().map(|c| cells.vertex(i, usize::from(c[0]))).collect();
    let (Some(mut ring), Some(first)) = (ring, sides(cells, i, split.cuts[0])) else {
        return Vec::new();
    };
    // A forward seam runs from arc r's vertex to arc r + 1's.
    if first.forward {
        ring.reverse();
    }
    fan(&ring)
}

/// A polygon as a fan of triangles from its first vertex.
fn fan(ring: &[u32]) -> Vec<[u32; 3]> {
    (1..ring.len().saturating_sub(1))
        .map(|d| [ring[0], ring[d], ring[d + 1]])
        .collect()
}
