//! Whether a mesh is closed and manifold, its Euler characteristic, its
//! volume: what the statistics report and the tests check.

use super::Mesh;

/// The edge structure of a mesh.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Topology {
    /// Distinct edges.
    pub edges: usize,
    /// Edges in one triangle only (holes).
    pub open_edges: usize,
    /// Edges in more than two triangles.
    pub shared_edges: usize,
    /// Edges whose two triangles run along them the same way (a flip).
    pub flipped_edges: usize,
    /// Vertices used by a triangle.
    pub vertices: usize,
    /// Vertices - edges + triangles.
    pub euler: i64,
}

impl Topology {
    /// Every edge in exactly two triangles, which run along it in
    /// opposite directions: a closed, consistently oriented manifold
    /// (as far as edges tell).
    pub fn is_closed_manifold(&self) -> bool {
        self.open_edges == 0 && self.shared_edges == 0 && self.flipped_edges == 0
    }
}

impl Mesh {
    /// The mesh's [`Topology`].
    pub fn topology(&self) -> Topology {
        // Each directed edge as (low, high, forward?), grouped by sorting.
        let mut directed: Vec<(u32, u32, bool)> = self
            .triangles
            .iter()
            .flat_map(|t| (0..3).map(move |k| (t[k], t[(k + 1) % 3])))
            .map(|(a, b)| (a.min(b), a.max(b), a < b))
            .collect();
        directed.sort_unstable();
        let mut t = Topology {
            edges: 0,
            open_edges: 0,
            shared_edges: 0,
            flipped_edges: 0,
            vertices: 0,
            euler: 0,
        };
        for group in directed.chunk_by(|x, y| (x.0, x.1) == (y.0, y.1)) {
            t.edges += 1;
            match group {
                [_] => t.open_edges += 1,
                [x, y] => t.flipped_edges += usize::from(x.2 == y.2),
                _ => t.shared_edges += 1,
            }
        }
        let mut used = vec![false; self.positions.len()];
        for &v in self.triangles.iter().flatten() {
            used[v as usize] = true;
        }
        t.vertices = used.iter().filter(|&&u| u).count();
        t.euler = t.vertices as i64 - t.edges as i64 + self.triangles.len() as i64;
        t
    }

    /// The enclosed volume (by the divergence theorem; meaningful for a
    /// closed mesh).
    pub fn volume(&self) -> f64 {
        let p = |v: u32| self.positions[v as usize];
        self.triangles
            .iter()
            .map(|t| {
                let (a, b, c) = (p(t[0]), p(t[1]), p(t[2]));
                let cross = [
                    b[1] * c[2] - b[2] * c[1],
                    b[2] * c[0] - b[0] * c[2],
                    b[0] * c[1] - b[1] * c[0],
                ];
                (0..3).map(|k| a[k] * cross[k]).sum::<f64>() / 6.0
            })
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tetrahedron() -> Mesh {
        Mesh {
            positions: vec![[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            normals: vec![[0.0; 3]; 4],
            triangles: vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
        }
    }

    #[test]
    fn a_tetrahedron_is_a_closed_sphere_and_defects_are_counted() {
        let mut m = tetrahedron();
        let t = m.topology();
        assert!(t.is_closed_manifold(), "{t:?}");
        assert_eq!((t.edges, t.euler), (6, 2));
        assert!((m.volume() - 1.0 / 6.0).abs() < 1e-15);
        m.triangles[3] = [1, 3, 2];
        assert_eq!(m.topology().flipped_edges, 3);
        m.triangles.pop();
        assert_eq!(m.topology().open_edges, 3);
        m.triangles.extend([[0, 1, 2], [0, 1, 2]]);
        assert!(m.topology().shared_edges > 0);
    }
}
