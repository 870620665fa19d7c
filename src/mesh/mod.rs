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
//! cells around it ([`connect`]); where two sheets still meet at an edge,
//! [`repair`] gives each its own copies of the edge's vertices. [`write`]
//! saves the mesh as STL, OBJ or PLY.

mod cell;
mod connect;
mod contour;
mod grid;
mod octree;
mod qef;
mod repair;
mod topology;
mod write;

pub use grid::{Grid, MAX_CELLS};
pub use topology::Topology;
pub use write::{write_mesh, Format};

use crate::compile::Bounds;
use crate::tape::Tape;
use cell::NONE;
use contour::{Brick, Split, SurfaceCell};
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
    /// Cycles of crossed edges cut into arcs (at ambiguous faces).
    pub splits: u64,
    /// Vertices copied where sheets still met at an edge ([`repair`]).
    pub sheet_splits: u64,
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
    let splits: Vec<Split> = bricks.iter().flat_map(|b| b.splits.iter().cloned()).collect();
    let (cells, positions, normals) = gather(bricks);
    let cells = connect::Cells(&cells);
    let mut triangles = connect::triangles(&cells, &positions);
    for split in &splits {
        triangles.extend(split.cuts.iter().flat_map(|&c| connect::seam(&cells, split.key, c)));
        triangles.extend(connect::hub(&cells, split));
    }
    let mut mesh = Mesh {
        positions,
        normals,
        triangles,
    };
    let sheet_splits = repair::split_shared_edges(&mut mesh) as u64;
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
        surface_cells: cells.0.len(),
        splits: splits.len() as u64,
        sheet_splits,
    };
    Ok((mesh, stats))
}

/// The bricks' cells with vertex numbers into one list of vertices,
/// sorted by key (for lookups, and an output that does not depend on the
/// order the threads finished in).
fn gather(bricks: Vec<Brick>) -> (Vec<SurfaceCell>, Vec<[f64; 3]>, Vec<[f64; 3]>) {
    let mut cells = Vec::new();
    let mut positions = Vec::new();
    let mut normals = Vec::new();
    for b in bricks {
        let base = positions.len() as u32;
        positions.extend_from_slice(&b.vertices);
        normals.extend_from_slice(&b.normals);
        cells.extend(b.cells.into_iter().map(|mut c| {
            for v in c.vertex.iter_mut().filter(|v| **v != NONE) {
                *v += base;
            }
            c
        }));
    }
    cells.par_sort_unstable_by_key(|c| c.key);
    (cells, positions, normals)
}

#[cfg(test)]
mod tests;
