//! The last split of manifold dual contouring: where two sheets still meet
//! at a mesh edge (an edge of four triangles or more, which the cells' cuts
//! can leave where a cycle crosses several ambiguous faces), each vertex of
//! that edge gets a copy per sheet, so that every edge lies in two
//! triangles. The copies sit at the same place; the surfaces touch there,
//! as the field's do.

use super::Mesh;
use std::collections::HashMap;

/// An undirected edge, low vertex first.
fn key(a: u32, b: u32) -> (u32, u32) {
    (a.min(b), a.max(b))
}

/// The edges held by more than two triangles, sorted: every edge listed
/// under its lower vertex (a counting sort), each vertex's few sorted.
/// Cheap enough to run on every mesh.
fn shared_edges(triangles: &[[u32; 3]]) -> Vec<(u32, u32)> {
    let all = || edges_of(triangles);
    let vertices = triangles.iter().flatten().max().map_or(0, |&v| v as usize + 1);
    let mut start = vec![0u32; vertices + 1];
    for (a, _) in all() {
        start[a as usize + 1] += 1;
    }
    for i in 1..start.len() {
        start[i] += start[i - 1];
    }
    let mut fill = start.clone();
    let mut high = vec![0u32; 3 * triangles.len()];
    for (a, b) in all() {
        high[fill[a as usize] as usize] = b;
        fill[a as usize] += 1;
    }
    let mut shared = Vec::new();
    for a in 0..vertices {
        let list = &mut high[start[a] as usize..start[a + 1] as usize];
        list.sort_unstable();
        shared.extend(
            list.chunk_by(|x, y| x == y)
                .filter(|g| g.len() > 2)
                .map(|g| (a as u32, g[0])),
        );
    }
    shared
}

/// How many triangles hold each edge of `of`.
fn edge_counts(triangles: &[[u32; 3]], of: &[[u32; 3]]) -> HashMap<(u32, u32), u32> {
    let mut counts: HashMap<(u32, u32), u32> = edges_of(of).map(|e| (e, 0)).collect();
    for e in edges_of(triangles) {
        if let Some(c) = counts.get_mut(&e) {
            *c += 1;
        }
    }
    counts
}

/// The fans of triangles around vertex `x` (of those numbered `around`):
/// the groups that edges `(x, w)` of exactly two triangles join. Returns
/// each triangle's fan number, in `around`'s order, and the number of fans.
fn fans(x: u32, around: &[usize], triangles: &[[u32; 3]], counts: &HashMap<(u32, u32), u32>) -> (Vec<usize>, usize) {
    let mut fan = vec![usize::MAX; around.len()];
    let mut n = 0;
    for start in 0..around.len() {
        if fan[start] != usize::MAX {
            continue;
        }
        fan[start] = n;
        let mut stack = vec![start];
        while let Some(i) = stack.pop() {
            for &w in triangles[around[i]].iter().filter(|&&w| w != x) {
                if counts.get(&key(x, w)) != Some(&2) {
                    continue;
                }
                for (j, &t) in around.iter().enumerate() {
                    if fan[j] == usize::MAX && triangles[t].contains(&w) {
                        fan[j] = n;
                        stack.push(j);
                    }
                }
            }
        }
        n += 1;
    }
    (fan, n)
}

/// Splits the vertices of edges held by more than two triangles, one copy
/// per fan of triangles around them. The vertices that such edges join are
/// split together ([`split_cluster`]); returns the number of vertices added.
pub fn split_shared_edges(mesh: &mut Mesh) -> usize {
    let shared = shared_edges(&mesh.triangles);
    if shared.is_empty() {
        return 0;
    }
    let mut around: HashMap<u32, Vec<usize>> = HashMap::new();
    for &(a, b) in &shared {
        around.entry(a).or_default();
        around.entry(b).or_default();
    }
    for (i, t) in mesh.triangles.iter().enumerate() {
        for v in t {
            if let Some(list) = around.get_mut(v) {
                list.push(i);
            }
        }
    }
    let touched: Vec<[u32; 3]> = around.values().flatten().map(|&t| mesh.triangles[t]).collect();
    let mut counts = edge_counts(&mesh.triangles, &touched);
    let before = mesh.positions.len();
    for cluster in clusters(&shared) {
        split_cluster(mesh, &cluster, &around, &mut counts);
    }
    mesh.positions.len() - before
}

/// The vertices of the shared edges, grouped by the shared edges joining
/// them, each group sorted.
fn clusters(shared: &[(u32, u32)]) -> Vec<Vec<u32>> {
    let mut parent: HashMap<u32, u32> = HashMap::new();
    fn root(parent: &mut HashMap<u32, u32>, v: u32) -> u32 {
        let mut r = v;
        while let Some(&p) = parent.get(&r).filter(|&&p| p != r) {
            r = p;
        }
        parent.insert(v, r);
        r
    }
    for &(a, b) in shared {
        parent.entry(a).or_insert(a);
        parent.entry(b).or_insert(b);
        let (ra, rb) = (root(&mut parent, a), root(&mut parent, b));
        if ra != rb {
            parent.insert(ra.max(rb), ra.min(rb));
        }
    }
    let mut groups: HashMap<u32, Vec<u32>> = HashMap::new();
    let mut vertices: Vec<u32> = parent.keys().copied().collect();
    vertices.sort_unstable();
    for v in vertices {
        let r = root(&mut parent, v);
        groups.entry(r).or_default().push(v);
    }
    let mut out: Vec<Vec<u32>> = groups.into_values().collect();
    out.sort_unstable();
    out
}

/// Splits the vertices of `cluster` by their fans, and undoes it unless
/// the triangles touched then have fewer edges of more than two triangles
/// and none of one. Tries the whole cluster, then each vertex alone.
fn split_cluster(
    mesh: &mut Mesh,
    cluster: &[u32],
    around: &HashMap<u32, Vec<usize>>,
    counts: &mut HashMap<(u32, u32), u32>,
) {
    if !try_split(mesh, cluster, around, counts) {
        for &x in cluster {
            try_split(mesh, &[x], around, counts);
        }
    }
}

/// The edges of `tris`, one per side of each triangle.
fn edges_of(tris: &[[u32; 3]]) -> impl Iterator<Item = (u32, u32)> + '_ {
    tris.iter().flat_map(|t| (0..3).map(move |k| key(t[k], t[(k + 1) % 3])))
}

/// Moves the edges of `tris` into (`add`) or out of `counts`.
fn shift(counts: &mut HashMap<(u32, u32), u32>, tris: &[[u32; 3]], add: bool) {
    for e in edges_of(tris) {
        let c = counts.entry(e).or_insert(0);
        *c = if add { *c + 1 } else { *c - 1 };
    }
}

/// The edges of `tris` in more than two triangles, and whether one is in
/// a single triangle.
fn faults(counts: &HashMap<(u32, u32), u32>, tris: &[[u32; 3]]) -> (usize, bool) {
    let mut e: Vec<(u32, u32)> = edges_of(tris).collect();
    e.sort_unstable();
    e.dedup();
    (
        e.iter().filter(|e| counts[*e] > 2).count(),
        e.iter().any(|e| counts[e] == 1),
    )
}

/// Splits the vertices `xs` by their fans; keeps the split if it helped.
fn try_split(
    mesh: &mut Mesh,
    xs: &[u32],
    around: &HashMap<u32, Vec<usize>>,
    counts: &mut HashMap<(u32, u32), u32>,
) -> bool {
    let mut touched: Vec<usize> = xs.iter().flat_map(|v| around[v].iter().copied()).collect();
    touched.sort_unstable();
    touched.dedup();
    let saved: Vec<[u32; 3]> = touched.iter().map(|&t| mesh.triangles[t]).collect();
    let (shared_before, _) = faults(counts, &saved);
    let first_new = mesh.positions.len();
    let mut renamed = Vec::new();
    for &x in xs {
        let list = &around[&x];
        let (fan, n) = fans(x, list, &mesh.triangles, counts);
        for f in 1..n {
            let copy = mesh.positions.len() as u32;
            mesh.positions.push(mesh.positions[x as usize]);
            mesh.normals.push(mesh.normals[x as usize]);
            for (&t, _) in list.iter().zip(&fan).filter(|(_, &g)| g == f) {
                renamed.push((t, x, copy));
            }
        }
    }
    if renamed.is_empty() {
        return false;
    }
    shift(counts, &saved, false);
    for &(t, x, copy) in &renamed {
        for v in mesh.triangles[t].iter_mut().filter(|v| **v == x) {
            *v = copy;
        }
    }
    let now: Vec<[u32; 3]> = touched.iter().map(|&t| mesh.triangles[t]).collect();
    shift(counts, &now, true);
    let (shared_after, open) = faults(counts, &now);
    if shared_after < shared_before && !open {
        return true;
    }
    shift(counts, &now, false);
    for (&t, &tri) in touched.iter().zip(&saved) {
        mesh.triangles[t] = tri;
    }
    shift(counts, &saved, true);
    mesh.positions.truncate(first_new);
    mesh.normals.truncate(first_new);
    false
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two tetrahedra sharing the edge 0-1, each closed: the edge lies in
    /// four triangles.
    fn bowtie() -> Mesh {
        let positions = vec![
            [0.0, 0.0, 0.0],
            [0.0, 0.0, 1.0],
            [1.0, 0.0, 0.5],
            [0.0, 1.0, 0.5],
            [-1.0, 0.0, 0.5],
            [0.0, -1.0, 0.5],
        ];
        // Each tetrahedron wound outward: (0, 1, a, b) for the pair (a, b).
        let tetra = |a: u32, b: u32| [[0, a, b], [1, b, a], [0, 1, a], [0, b, 1]];
        let mut triangles = tetra(2, 3).to_vec();
        triangles.extend(tetra(4, 5));
        Mesh {
            normals: vec![[0.0; 3]; positions.len()],
            positions,
            triangles,
        }
    }

    #[test]
    fn two_sheets_on_one_edge_get_a_vertex_each() {
        let mut m = bowtie();
        let before = m.topology();
        assert_eq!(
            (before.shared_edges, before.open_edges, before.flipped_edges),
            (1, 0, 0),
            "{before:?}"
        );
        assert_eq!(split_shared_edges(&mut m), 2, "a copy of each end of the edge");
        let after = m.topology();
        assert!(after.is_closed_manifold(), "{after:?}");
        // Two spheres now: Euler characteristic 4.
        assert_eq!(after.euler, 4);
        // The copies sit where their originals are.
        assert_eq!(m.positions[6], m.positions[0]);
        assert_eq!(m.positions[7], m.positions[1]);
    }

    #[test]
    fn a_manifold_mesh_is_left_alone() {
        let mut m = bowtie();
        m.triangles.truncate(4);
        let t = m.triangles.clone();
        assert_eq!(split_shared_edges(&mut m), 0);
        assert_eq!(m.triangles, t);
    }
}
