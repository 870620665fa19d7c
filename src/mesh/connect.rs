//! The triangles: two per crossed edge, from the vertices of the four
//! cells around it, and the seams where a cell's cycle was cut in two.

use super::cell::{across, segment_face, NONE};
use super::contour::{Cut, SurfaceCell};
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

/// The triangles closing the hole a cut leaves. The segment `[e1, e2]` of
/// cell `A` lies on a face shared with cell `N`; its ends have the vertices
/// `A(e1) != A(e2)` on this side and `N(e1), N(e2)` on the other (equal
/// unless `N` cut its cycle at this segment too, in which case the cell
/// with the smaller key closes it). The quads of `e1` and `e2` each hold
/// one side of the hole; the polygon `A(e1), A(e2), N(e2), N(e1)` fills it,
/// wound against the quad of `e1` along their shared edge.
pub fn seam(cells: &Cells, cut: &Cut) -> Vec<[u32; 3]> {
    let i = Grid::unkey(cut.key);
    let [e1, e2] = cut.edges.map(usize::from);
    let (g, side) = segment_face(e1, e2);
    let Some(n) = step(i, g, if side == 1 { 1 } else { -1 }) else {
        return Vec::new();
    };
    // The same edge seen from N: the bit of axis g flips.
    let mirror = |e: usize| e ^ if g == (e / 4 + 1) % 3 { 1 } else { 2 };
    let (Some(a1), Some(a2), Some(n1), Some(n2)) = (
        cells.vertex(i, e1),
        cells.vertex(i, e2),
        cells.vertex(n, mirror(e1)),
        cells.vertex(n, mirror(e2)),
    ) else {
        return Vec::new();
    };
    if n1 != n2 && Grid::key(n) < cut.key {
        return Vec::new();
    }
    // The quad of e1 is owned by the cell at whose low corner e1 is.
    let a = e1 / 4;
    let (u, v) = across(a);
    let owner = [(u, e1 & 1), (v, e1 >> 1 & 1)]
        .into_iter()
        .try_fold(i, |at, (axis, bit)| step(at, axis, bit as isize));
    let Some(q) = owner.and_then(|o| cells.quad(o, a)) else {
        return Vec::new();
    };
    let at = q.iter().position(|&x| x == a1).unwrap_or(0);
    let forward = q[(at + 1) % 4] == n1;
    let mut ring = if forward {
        vec![n1, a1, a2, n2]
    } else {
        vec![a1, n1, n2, a2]
    };
    ring.dedup();
    if ring.first() == ring.last() {
        ring.pop();
    }
    (1..ring.len().saturating_sub(1))
        .map(|d| [ring[0], ring[d], ring[d + 1]])
        .collect()
}
