//! Meshing: a watertight triangle mesh of the surface inside the bounds
//! box, by dual contouring on an adaptive octree.
//!
//! The field meshed is f capped by the box (`max(f, box distance)`), so
//! where the solid meets the box the mesh closes with caps on its faces.
//! [`octree`] skips the boxes proven free of the surface and splits the
//! rest into bricks of cells at the requested size; [`contour`] finds the
//! crossings on the bricks' edges and places a vertex per piece of surface
//! in each cell (one per [`cell`] cycle, which keeps the mesh manifold) by
//! the quadratic error of the tangent planes ([`qef`]), which keeps sharp
//! edges and corners. Each crossed edge then gives a quad of the four
//! cells around it. [`write`] saves the mesh as STL, OBJ or PLY.

mod cell;
mod contour;
mod grid;
mod octree;
mod qef;
mod topology;
mod write;

pub use grid::{Grid, MAX_CELLS};
pub use topology::Topology;
pub use write::{write_mesh, Format};

use crate::compile::Bounds;
use crate::eval::BATCH;
use crate::tape::Tape;
use cell::{across, NONE};
use contour::{gradients, normal_at, Brick, SurfaceCell};
use rayon::prelude::*;
use std::sync::atomic::Ordering;

/// A triangle mesh: positions, unit normals (of the field, per vertex) and
/// triangles wound counter-clockwise seen from outside.
#[derive(Clone, Debug, Default)]
pub struct Mesh {
    /// Vertex positions.
    pub positions: Vec<[f64; 3]>,
    /// Vertex normals.
    pub normals: Vec<[f64; 3]>,
    /// Triangles, as vertex numbers.
    pub triangles: Vec<[u32; 3]>,
}

/// What a meshing did.
#[derive(Clone, Debug, Default)]
pub struct MeshStats {
    /// The cell size.
    pub cell: f64,
    /// Cells along each axis of the grid.
    pub grid: [usize; 3],
    /// Octree boxes visited.
    pub boxes: u64,
    /// Boxes skipped because the interval of f excludes 0.
    pub interval_skips: u64,
    /// Boxes skipped by the Lipschitz bound.
    pub lipschitz_skips: u64,
    /// Bricks contoured.
    pub bricks: u64,
    /// The mean length of the bricks' specialised tapes.
    pub mean_tape_len: Option<f64>,
    /// Cells the surface crosses.
    pub surface_cells: usize,
}

/// Meshes the surface of `tape` in `bounds` with cubic cells of side
/// `cell`; `lipschitz` (a sound bound of |grad f| over the box, if known)
/// skips more boxes. `progress` is called with the share done, from any
/// thread.
pub fn mesh(
    tape: &Tape,
    bounds: &Bounds,
    cell: f64,
    lipschitz: Option<f64>,
    progress: &(dyn Fn(f64) + Sync),
) -> Result<(Mesh, MeshStats), String> {
    let grid = Grid::new(bounds, cell)?;
    let walk = octree::Walk {
        grid: &grid,
        lipschitz,
        counts: octree::Counts::default(),
        progress,
    };
    let size = grid
        .n
        .iter()
        .max()
        .map_or(1, |&n| n.next_power_of_two())
        .max(octree::BRICK);
    let bricks = walk.descend(tape, [0; 3], size);
    let (cells, positions) = gather(bricks);
    let triangles = connect(&cells, &positions);
    let normals = normals(&grid, tape, &positions);
    let c = &walk.counts;
    let bricks = c.bricks.load(Ordering::Relaxed);
    let stats = MeshStats {
        cell,
        grid: grid.n,
        boxes: c.boxes.load(Ordering::Relaxed),
        interval_skips: c.interval_skips.load(Ordering::Relaxed),
        lipschitz_skips: c.lipschitz_skips.load(Ordering::Relaxed),
        bricks,
        mean_tape_len: (bricks > 0).then(|| c.brick_tape_ops.load(Ordering::Relaxed) as f64 / bricks as f64),
        surface_cells: cells.len(),
    };
    let mesh = Mesh {
        positions,
        normals,
        triangles,
    };
    Ok((mesh, stats))
}

/// The bricks' cells with vertex numbers into one list of positions,
/// sorted by key (for lookups, and an output that does not depend on the
/// order the threads finished in).
fn gather(bricks: Vec<Brick>) -> (Vec<SurfaceCell>, Vec<[f64; 3]>) {
    let mut cells = Vec::new();
    let mut positions = Vec::new();
    for b in bricks {
        let base = positions.len() as u32;
        positions.extend_from_slice(&b.vertices);
        cells.extend(b.cells.into_iter().map(|mut c| {
            for v in c.vertex.iter_mut().filter(|v| **v != NONE) {
                *v += base;
            }
            c
        }));
    }
    cells.par_sort_unstable_by_key(|c| c.key);
    (cells, positions)
}

/// Two triangles per crossed edge, from the vertices of the four cells
/// around it, wound so that they face the edge's outside end. Each cell
/// owns the three edges at its low corner.
fn connect(cells: &[SurfaceCell], positions: &[[f64; 3]]) -> Vec<[u32; 3]> {
    let find = |i: [usize; 3], e: usize| -> Option<u32> {
        let at = cells.binary_search_by_key(&Grid::key(i), |c| c.key).ok()?;
        Some(cells[at].vertex[e]).filter(|&v| v != NONE)
    };
    cells
        .par_iter()
        .flat_map_iter(|c| {
            let i = Grid::unkey(c.key);
            (0..3)
                .filter_map(move |a| {
                    let e = a * 4;
                    if c.vertex[e] == NONE {
                        return None;
                    }
                    let (u, v) = across(a);
                    let step = |i: [usize; 3], axis: usize| {
                        let mut j = i;
                        j[axis] = j[axis].checked_sub(1)?;
                        Some(j)
                    };
                    let iu = step(i, u)?;
                    let iv = step(i, v)?;
                    let iuv = step(iu, v)?;
                    // Counter-clockwise about +a: (u-, v-), (u+, v-), (u+, v+), (u-, v+).
                    let quad = [find(iuv, e + 3)?, find(iv, e + 2)?, c.vertex[e], find(iu, e + 1)?];
                    let outward_plus = c.inside & 1 == 1;
                    Some(split(quad, outward_plus, positions))
                })
                .flatten()
        })
        .collect()
}

/// The quad `q` (counter-clockwise about the edge's axis) as two triangles
/// facing `+axis` if `plus`, else `-axis`, split along its shorter diagonal.
fn split(q: [u32; 4], plus: bool, positions: &[[f64; 3]]) -> [[u32; 3]; 2] {
    let q = if plus { q } else { [q[3], q[2], q[1], q[0]] };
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

/// The unit normal of the capped field at each vertex (`[0, 0, 0]` where
/// it is undefined).
fn normals(grid: &Grid, tape: &Tape, positions: &[[f64; 3]]) -> Vec<[f64; 3]> {
    positions
        .par_chunks(BATCH)
        .flat_map_iter(|chunk| {
            let grads = gradients(tape, chunk);
            let out: Vec<[f64; 3]> = chunk
                .iter()
                .zip(&grads)
                .map(|(p, g)| normal_at(grid, *p, g).unwrap_or([0.0; 3]))
                .collect();
            out
        })
        .collect()
}

#[cfg(test)]
mod tests;
