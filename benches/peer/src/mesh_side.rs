//! `peer mesh`: imp's mesher against fidget's (manifold dual contouring,
//! the `fidget::mesh` module) on the same `.vm` models over [-1, 1]^3, at
//! the same octree depth: 2^depth cells along each axis (imp's grid adds
//! a margin of half a cell on each side, so 2^depth + 1 cells).

use fidget::mesh::{Octree, Settings};
use fidget::render::ThreadPool;
use fidget::Context;
use std::time::Instant;

/// One meshing: seconds from the `.vm` text in memory to the mesh in
/// memory, and its size.
pub struct MeshRun {
    /// Seconds.
    pub seconds: f64,
    /// Triangles.
    pub triangles: usize,
}

/// fidget: parse, build the VM shape, build the octree to `depth` (its
/// cells proven empty by intervals are not split), walk its dual.
pub fn fidget(text: &str, depth: u8, pool: &ThreadPool) -> Result<MeshRun, String> {
    let start = Instant::now();
    let (ctx, node) = Context::from_text(text.as_bytes()).map_err(|e| format!("fidget: {e}"))?;
    let shape = fidget::vm::VmShape::new(&ctx, node).map_err(|e| format!("fidget: {e}"))?;
    let bound = shape.try_into().map_err(|e| format!("fidget: {e:?}"))?;
    let settings = Settings {
        depth,
        threads: Some(pool),
        ..Default::default()
    };
    let octree = Octree::build(&bound, &settings).ok_or("fidget: cancelled")?;
    let mesh = octree.walk_dual();
    Ok(MeshRun {
        seconds: start.elapsed().as_secs_f64(),
        triangles: mesh.triangles.len(),
    })
}

/// imp, as `imp mesh --cell` calls it: compile, the automatic bound's
/// search, mesh, on the calling rayon pool.
pub fn imp(name: &str, text: &str, depth: u8) -> Result<MeshRun, String> {
    let start = Instant::now();
    let mut s = imp::compile::compile_named(name, text).map_err(|d| format!("{name}: {d:?}"))?;
    s.bounds = imp::compile::Bounds::new([-1.0; 3], [1.0; 3])?;
    let opts = imp::render::bound_search_options(imp::render::BoundMode::Local, 0, None);
    let bound = imp::lipschitz::global_bound(&s.tape, s.bounds.lo, s.bounds.hi, opts);
    let cell = 2.0 / f64::from(1u32 << depth);
    let (mesh, _) = imp::mesh::mesh(&s.tape, &s.bounds, cell, bound.for_tracing(), &|_| {})?;
    Ok(MeshRun {
        seconds: start.elapsed().as_secs_f64(),
        triangles: mesh.triangles.len(),
    })
}
