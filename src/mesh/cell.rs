//! One cell of the grid: its corners, edges and faces, and the pieces of
//! surface crossing it.
//!
//! Corner `c` has bit `a` set at the cell's high side along axis `a`. Edge
//! `a * 4 + bu + 2 * bv` runs along axis `a`, at corner bit `bu` of axis
//! `u = (a + 1) % 3` and `bv` of axis `v = (a + 2) % 3`; `(u, v, a)` is
//! right-handed, which fixes the winding of the quads.

/// No vertex (an edge without a crossing).
pub const NONE: u32 = u32::MAX;

/// The two axes across axis `a`, `(u, v)`, right-handed with `a`.
pub fn across(a: usize) -> (usize, usize) {
    ((a + 1) % 3, (a + 2) % 3)
}

/// The corners at the ends of edge `e`, low end first.
pub fn edge_corners(e: usize) -> (usize, usize) {
    let a = e / 4;
    let (u, v) = across(a);
    let low = ((e & 1) << u) | (((e >> 1) & 1) << v);
    (low, low | (1 << a))
}

/// Face `(a, s)` (axis `a`, side `s`): its corners in cyclic order, and
/// the edge from each corner to the next.
fn face(a: usize, s: usize) -> ([usize; 4], [usize; 4]) {
    let (u, v) = across(a);
    let corner = |bu: usize, bv: usize| (s << a) | (bu << u) | (bv << v);
    let corners = [corner(0, 0), corner(1, 0), corner(1, 1), corner(0, 1)];
    let edges = [u * 4 + 2 * s, v * 4 + s + 2, u * 4 + 1 + 2 * s, v * 4 + s];
    (corners, edges)
}

/// Whether a corner value is inside the solid (NaN is not).
pub fn inside(v: f64) -> bool {
    v < 0.0
}

/// Links the crossed edges of face `(a, s)` in pairs, the segments of the
/// surface on the face. A face with four crossings is ambiguous: the
/// bilinear interpolant's value at its saddle decides whether the inside
/// corners are joined across the face. The rule reads the face's four
/// values only, so both cells sharing the face pair its edges alike, which
/// keeps the mesh closed.
fn link_face(values: &[f64; 8], a: usize, s: usize, partner: &mut [[u8; 2]; 12]) {
    let (corners, edges) = face(a, s);
    let v = corners.map(|c| values[c]);
    let crossed: Vec<usize> = (0..4).filter(|&i| inside(v[i]) != inside(v[(i + 1) % 4])).collect();
    let mut link = |e1: usize, e2: usize| {
        for (e, other) in [(e1, e2), (e2, e1)] {
            let slot = usize::from(partner[e][0] != u8::MAX);
            partner[e][slot] = other as u8;
        }
    };
    match crossed[..] {
        [i, j] => link(edges[i], edges[j]),
        [_, _, _, _] => {
            let saddle = (v[0] * v[2] - v[1] * v[3]) / (v[0] + v[2] - v[1] - v[3]);
            // Cut off the corners that stay apart: the outside ones where
            // the inside is joined through the saddle, else the inside ones.
            let cut_inside = !inside(saddle);
            for i in (0..4).filter(|&i| inside(v[i]) == cut_inside) {
                link(edges[(i + 3) % 4], edges[i]);
            }
        }
        _ => {}
    }
}

/// The two faces edge `e` lies on, as `(axis, side)`.
fn faces_of(e: usize) -> [(usize, usize); 2] {
    let (u, v) = across(e / 4);
    [(u, e & 1), (v, (e >> 1) & 1)]
}

/// The face two edges of a segment share.
fn common_face(e1: usize, e2: usize) -> Option<(usize, usize)> {
    let f2 = faces_of(e2);
    faces_of(e1).into_iter().find(|f| f2.contains(f))
}

/// The pieces of surface in a cell with corner values `values`: for each
/// edge, the piece its crossing belongs to (`NONE` if not crossed), the
/// number of pieces, and for each cycle split into arcs (see [`arcs`]) the
/// segments cut, in the cycle's order.
/// A piece is a cycle of crossed edges linked face by face; each gets a
/// vertex of its own, so two sheets through one cell never share a vertex
/// (manifold dual contouring's split).
pub fn pieces(values: &[f64; 8]) -> ([u32; 12], u32, Vec<Vec<[u8; 2]>>) {
    let mut partner = [[u8::MAX; 2]; 12];
    for a in 0..3 {
        for s in 0..2 {
            link_face(values, a, s, &mut partner);
        }
    }
    let mut piece = [NONE; 12];
    let mut count = 0;
    let mut splits = Vec::new();
    for start in 0..12 {
        if partner[start][0] == u8::MAX || piece[start] != NONE {
            continue;
        }
        // Each crossed edge lies on two faces, so has two partners: walk
        // the cycle until it closes.
        let mut cycle = Vec::with_capacity(12);
        let (mut prev, mut at) = (usize::MAX, start);
        loop {
            piece[at] = count;
            cycle.push(at);
            let [p, q] = partner[at].map(usize::from);
            let next = if p != prev { p } else { q };
            (prev, at) = (at, next);
            if at == start || piece[at] != NONE {
                break;
            }
        }
        let (runs, cuts) = arcs(&cycle);
        for run in &runs {
            for &e in run {
                piece[e] = count;
            }
            count += 1;
        }
        if !cuts.is_empty() {
            splits.push(cuts);
        }
    }
    (piece, count, splits)
}

/// A cycle that crosses one face twice (both segments of an ambiguous
/// face) would make its vertex and the neighbour's across that face share
/// two quads' edges: four triangles on one edge. Such a cycle is cut into
/// arcs, each a vertex of its own, so that the two segments of each such
/// face fall in different arcs. Cuts are made only at segments alone on
/// their face (a cut's seam joins the arcs to the neighbour across it, whose
/// edge must not come from another segment); where no lone segment lies
/// between a face's two, [`halves`] cuts next to them instead, which can
/// still leave a shared edge where the cycle crosses several ambiguous
/// faces. Returns the arcs (the whole cycle if none is needed) and the
/// segments cut, each from one arc to the next. Each cut leaves a hole
/// that `connect::seam` closes, and three arcs or more leave one between
/// their vertices (`connect::hub`).
fn arcs(cycle: &[usize]) -> (Vec<Vec<usize>>, Vec<[u8; 2]>) {
    let k = cycle.len();
    let faces: Vec<_> = (0..k).map(|j| common_face(cycle[j], cycle[(j + 1) % k])).collect();
    let doubled = |j: usize| faces.iter().filter(|&&f| f == faces[j]).count() > 1;
    let whole = || (vec![cycle.to_vec()], Vec::new());
    let Some(single) = (0..k).find(|&j| !doubled(j)) else {
        return halves(cycle, &faces);
    };
    if (0..k).all(|j| !doubled(j)) {
        return whole();
    }
    // Walk the segments from the one after a single segment, which closes
    // the walk and is a cut. Segment t (in walk order) runs from crossing
    // t to t + 1 of the walk.
    let seg = |t: usize| (single + 1 + t) % k;
    let mut cuts_at = Vec::new();
    let mut arc_start = 0;
    for t in 0..k - 1 {
        if !doubled(seg(t)) {
            continue;
        }
        let Some(p) = (arc_start..t).rev().find(|&q| faces[seg(q)] == faces[seg(t)]) else {
            continue;
        };
        let Some(s) = (p + 1..t).rev().find(|&q| !doubled(seg(q))) else {
            return halves(cycle, &faces);
        };
        cuts_at.push(s);
        arc_start = s + 1;
    }
    cuts_at.push(k - 1);
    let crossing = |t: usize| cycle[(single + 1 + t) % k];
    let mut runs = Vec::new();
    let mut from = 0;
    for &s in &cuts_at {
        runs.push((from..=s).map(crossing).collect());
        from = s + 1;
    }
    let cuts = cuts_at
        .iter()
        .map(|&s| [crossing(s) as u8, crossing(s + 1) as u8])
        .collect();
    (runs, cuts)
}

/// The cycle in two arcs at its first doubled face, cut next to that
/// face's two segments: the fallback where no cut at a lone segment
/// separates them.
fn halves(cycle: &[usize], faces: &[Option<(usize, usize)>]) -> (Vec<Vec<usize>>, Vec<[u8; 2]>) {
    let k = cycle.len();
    let Some((j1, j2)) = (0..k).find_map(|j1| (j1 + 1..k).find(|&j2| faces[j1] == faces[j2]).map(|j2| (j1, j2))) else {
        return (vec![cycle.to_vec()], Vec::new());
    };
    // Segment j runs from crossing j to j + 1: the first arc holds segment
    // j1, up to (not including) the start of segment j2.
    let first = (j1..j2).map(|j| cycle[j]).collect();
    let second = (j2..k).chain(0..j1).map(|j| cycle[j]).collect();
    let e = |j: usize| cycle[j % k] as u8;
    (
        vec![first, second],
        vec![[e(j2 + k - 1), e(j2)], [e(j1 + k - 1), e(j1)]],
    )
}

/// The face two crossed edges of a segment share, as `(axis, side)`.
pub fn segment_face(e1: usize, e2: usize) -> (usize, usize) {
    common_face(e1, e2).expect("a segment's edges share a face")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn values(inside_mask: u8) -> [f64; 8] {
        std::array::from_fn(|c| if inside_mask >> c & 1 == 1 { -1.0 } else { 1.0 })
    }

    #[test]
    fn edges_join_corners_along_their_axis() {
        for e in 0..12 {
            let (lo, hi) = edge_corners(e);
            assert_eq!(hi ^ lo, 1 << (e / 4), "edge {e}");
            assert_eq!(lo & (1 << (e / 4)), 0);
        }
    }

    #[test]
    fn face_edges_join_consecutive_corners() {
        for a in 0..3 {
            for s in 0..2 {
                let (c, e) = face(a, s);
                for i in 0..4 {
                    let (lo, hi) = edge_corners(e[i]);
                    let ends = [c[i].min(c[(i + 1) % 4]), c[i].max(c[(i + 1) % 4])];
                    assert_eq!([lo, hi], ends, "face {a} {s} edge {i}");
                }
            }
        }
    }

    #[test]
    fn every_configuration_splits_into_cycles_covering_the_crossed_edges() {
        for mask in 0..=255u8 {
            let v = values(mask);
            let (piece, count, _) = pieces(&v);
            for (e, p) in piece.iter().enumerate() {
                let (lo, hi) = edge_corners(e);
                assert_eq!(*p != NONE, inside(v[lo]) != inside(v[hi]), "mask {mask} edge {e}");
            }
            // A whole cycle has three edges at least; an arc, two.
            for p in 0..count {
                let size = piece.iter().filter(|&&q| q == p).count();
                assert!(size >= 2, "mask {mask}: piece {p} has {size} edges");
            }
        }
        // One inside corner: one triangle; two opposite corners: two.
        assert_eq!(pieces(&values(0b1)).1, 1);
        assert_eq!(pieces(&values(0b1000_0001)).1, 2);
        // Half the cube inside: one quad.
        assert_eq!(pieces(&values(0b0101_0101)).1, 1);
    }

    #[test]
    fn a_cycle_through_both_segments_of_a_face_is_split() {
        // Inside 000, 001, 011, 111, 110: face z = 0 is ambiguous (000 and
        // 110 inside) and, with the inside corners apart there, one cycle
        // runs through both of its segments.
        let mask = 0b1101_1001;
        let mut v = values(mask);
        // The saddle of face z = 0 (corners 0, 1, 3, 2) outside.
        v[1] = 2.0;
        v[2] = 2.0;
        let (piece, count, splits) = pieces(&v);
        assert!(splits.len() == 1 && splits[0].len() == 2 && count == 2, "{piece:?}");
        for [a, b] in splits[0].iter().map(|c| c.map(usize::from)) {
            assert!(piece[a] != piece[b] && common_face(a, b).is_some(), "{piece:?} {a} {b}");
        }
        for a in 0..3 {
            for s in 0..2 {
                let (c, e) = face(a, s);
                let crossed: Vec<usize> = (0..4)
                    .filter(|&i| inside(v[c[i]]) != inside(v[c[(i + 1) % 4]]))
                    .collect();
                if crossed.len() == 4 {
                    let owners: Vec<u32> = crossed.iter().map(|&i| piece[e[i]]).collect();
                    assert!(owners.iter().any(|&o| o != owners[0]), "face {a} {s}: {owners:?}");
                }
            }
        }
    }
}
