//! The mesher on shapes whose answers are known: closed, manifold, of the
//! expected Euler characteristic, near the surface, of the right volume,
//! with sharp corners where the shape has them.

use super::*;
use crate::compile::{compile_source, Surface};
use crate::eval::GradEval;

fn surface(src: &str) -> Surface {
    compile_source(src).unwrap()
}

/// The mesh of `s` with `cells` cells along the longest side of its box,
/// and the cell size.
fn mesh_of(s: &Surface, cells: f64) -> (Mesh, f64) {
    let ext = (0..3).map(|a| s.bounds.hi[a] - s.bounds.lo[a]).fold(0.0, f64::max);
    let h = ext / cells;
    let (m, _) = mesh(&s.tape, &s.bounds, h, None, &|_| {}).unwrap();
    (m, h)
}

fn example(name: &str) -> Surface {
    let path = format!("{}/examples/{name}", env!("CARGO_MANIFEST_DIR"));
    surface(&std::fs::read_to_string(path).unwrap())
}

/// Closed, manifold, consistently wound, not empty; returns its topology.
fn closed(m: &Mesh) -> Topology {
    let t = m.topology();
    assert!(!m.triangles.is_empty());
    assert!(t.is_closed_manifold(), "{t:?}");
    assert!(m.volume() > 0.0, "outward winding gives a positive volume");
    t
}

/// Every vertex within one cell diagonal of the surface, by the distance
/// estimate |f| / |grad f|.
fn near(s: &Surface, m: &Mesh, h: f64) {
    let mut g = GradEval::new(&s.tape);
    let diagonal = h * 3f64.sqrt();
    for p in &m.positions {
        let v = g.eval(*p);
        let d = v.v.abs() / v.norm();
        assert!(d <= diagonal, "vertex {p:?} is {d} from the surface, cell {h}");
    }
}

#[test]
fn a_sphere_is_a_closed_sphere_near_its_surface() {
    let s = surface("bounds [-1.5, -1.5, -1.5] .. [1.5, 1.5, 1.5]; surface length(p) - 1;");
    for cells in [8.0, 21.0, 32.0] {
        let (m, h) = mesh_of(&s, cells);
        assert_eq!(closed(&m).euler, 2, "{cells} cells");
        near(&s, &m, h);
    }
}

fn components(m: &Mesh) -> usize {
    let mut parent: Vec<usize> = (0..m.positions.len()).collect();
    fn root(p: &mut [usize], mut i: usize) -> usize {
        while p[i] != i {
            i = p[i];
        }
        i
    }
    for t in &m.triangles {
        for k in 0..3 {
            let (a, b) = (
                root(&mut parent, t[k] as usize),
                root(&mut parent, t[(k + 1) % 3] as usize),
            );
            parent[a] = b;
        }
    }
    let mut roots: Vec<usize> = m.triangles.iter().map(|t| root(&mut parent, t[0] as usize)).collect();
    roots.sort();
    roots.dedup();
    roots.len()
}

#[test]
fn a_torus_has_euler_characteristic_zero() {
    // torus() lies in the x-z plane, about the y axis.
    let s = surface("bounds [-1.5, -0.5, -1.5] .. [1.5, 0.5, 1.5]; surface torus(p, 1, 0.3);");
    let (m, h) = mesh_of(&s, 40.0);
    assert_eq!(components(&m), 1);
    assert_eq!(closed(&m).euler, 0);
    near(&s, &m, h);
}

#[test]
fn a_box_keeps_its_corners_sharp() {
    let (c, half) = ([0.1, 0.05, -0.07], [0.5, 0.6, 0.7]);
    let src = format!(
        "bounds [-1, -1, -1] .. [1, 1, 1]; surface box(p - [{}, {}, {}], [{}, {}, {}]);",
        c[0], c[1], c[2], half[0], half[1], half[2]
    );
    let s = surface(&src);
    let (m, h) = mesh_of(&s, 24.0);
    assert_eq!(closed(&m).euler, 2);
    near(&s, &m, h);
    for k in 0..8 {
        let corner: [f64; 3] = std::array::from_fn(|a| c[a] + if k >> a & 1 == 1 { half[a] } else { -half[a] });
        let nearest = m
            .positions
            .iter()
            .map(|p| (0..3).map(|a| (p[a] - corner[a]).powi(2)).sum::<f64>().sqrt())
            .fold(f64::INFINITY, f64::min);
        assert!(
            nearest <= 0.01 * h,
            "corner {corner:?}: nearest vertex {nearest}, cell {h}"
        );
    }
    let volume = 8.0 * half[0] * half[1] * half[2];
    assert!((m.volume() - volume).abs() < 1e-3 * volume, "{}", m.volume());
}

#[test]
fn the_csg_example_and_a_blob_set_are_closed_manifolds() {
    for name in ["csg.imp", "blobs_few.imp", "blobs_many.imp"] {
        let s = example(name);
        let (m, h) = mesh_of(&s, 48.0);
        let t = closed(&m);
        assert_eq!(t.euler % 2, 0, "{name}: {t:?}");
        near(&s, &m, h);
    }
}

#[test]
fn where_the_solid_meets_the_box_the_mesh_is_capped() {
    // A ball larger than its box: the mesh is the box itself.
    let s = surface("bounds [-1, -1, -1] .. [1, 1, 1]; surface length(p) - 2;");
    let (m, _) = mesh_of(&s, 10.0);
    assert_eq!(closed(&m).euler, 2);
    assert!((m.volume() - 8.0).abs() < 1e-9, "{}", m.volume());
    for p in &m.positions {
        assert!(p.iter().all(|c| c.abs() <= 1.0), "{p:?} outside the box");
    }
    // A ball cut by the box's top face.
    let s = surface("bounds [-1.5, -1.5, -1.5] .. [1.5, 1.5, 0.5]; surface length(p) - 1;");
    let (m, _) = mesh_of(&s, 30.0);
    assert_eq!(closed(&m).euler, 2);
    let cap = std::f64::consts::PI * 0.5 * 0.5 * (3.0 - 0.5) / 3.0;
    let expected = 4.0 / 3.0 * std::f64::consts::PI - cap;
    assert!(
        (m.volume() - expected).abs() < 0.01 * expected,
        "{} vs {expected}",
        m.volume()
    );
}

#[test]
fn a_sphere_at_resolution_128_has_its_volume_within_one_percent() {
    let r = 0.8;
    let s = surface(&format!("bounds [-1, -1, -1] .. [1, 1, 1]; surface length(p) - {r};"));
    let (m, _) = mesh_of(&s, 128.0);
    assert_eq!(closed(&m).euler, 2);
    let exact = 4.0 / 3.0 * std::f64::consts::PI * r * r * r;
    assert!((m.volume() - exact).abs() < 0.01 * exact, "{} vs {exact}", m.volume());
}

#[test]
fn no_surface_or_no_definition_gives_an_empty_mesh() {
    for src in [
        "bounds [-1, -1, -1] .. [1, 1, 1]; surface length(p) + 1;",
        "bounds [-1, -1, -1] .. [1, 1, 1]; surface sqrt(-1 - x * x);",
    ] {
        let (m, _) = mesh_of(&surface(src), 16.0);
        assert!(m.triangles.is_empty() && m.positions.is_empty(), "{src}");
    }
}

#[test]
fn the_octree_skips_empty_boxes_by_intervals_and_by_the_bound() {
    // sin(x) cos(x) - sin(2 x) / 2 is 0, but not its interval: loose intervals
    // leave boxes for the bound (1, as the sphere's) to clear.
    let s = surface("bounds [-1.5, -1.5, -1.5] .. [1.5, 1.5, 1.5]; surface length(p) - 1 + 0.1 * sin(x) * cos(x) - 0.05 * sin(2 * x);");
    let run = |l| mesh(&s.tape, &s.bounds, 3.0 / 64.0, l, &|_| {}).unwrap();
    let (plain, a) = run(None);
    let (bounded, b) = run(Some(1.0));
    assert!(a.interval_skips > 0 && a.lipschitz_skips == 0, "{a:?}");
    assert!(b.lipschitz_skips > 0, "{b:?}");
    // The bricks are few beside the grid: the surface's cells only.
    assert!(a.bricks * 64 < (64 * 64 * 64) / 4, "{a:?}");
    // The same surface either way.
    assert_eq!(plain.triangles.len(), bounded.triangles.len());
    assert_eq!(a.surface_cells, b.surface_cells);
}

#[test]
fn cycles_cut_at_ambiguous_faces_are_sealed() {
    // Noise makes many ambiguous faces; some cells' cycles run through
    // both segments of one, and are cut in two.
    let s = example("noisy_sphere.imp");
    let h = 3.2 / 64.0;
    let (m, stats) = mesh(&s.tape, &s.bounds, h, None, &|_| {}).unwrap();
    assert!(stats.splits > 0, "{stats:?}");
    // (Not `near`: |f| / |grad f| misjudges the distance where noise bends.)
    closed(&m);
}

#[test]
fn sheets_that_meet_at_an_edge_are_split_apart() {
    // At these resolutions the cells' cuts left edges of four triangles
    // (Clebsch: 1, 1 and 70; the gyroid at 64: 94), which the last split
    // gives a vertex per sheet.
    for (name, cells) in [
        ("clebsch_cubic.imp", 48.0),
        ("clebsch_cubic.imp", 96.0),
        ("gyroid.imp", 64.0),
    ] {
        let s = example(name);
        // (Not `near`: the box cuts both, and cap vertices lie on the box.)
        let (m, _) = mesh_of(&s, cells);
        let t = m.topology();
        assert!(t.is_closed_manifold(), "{name} at {cells}: {t:?}");
        assert!(m.volume() > 0.0);
    }
}
