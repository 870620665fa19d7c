//! Shading normals of the hits: the gradient's direction, or the surface
//! through the neighbouring hits where the gradient is too small.

use crate::render::field::Field;
use crate::render::rounds::gradients;
use crate::render::setup::context::Ctx;
use crate::render::shading::lighting::{facing_normal, is_front};
use crate::render::shading::pixels::{Pixels, SHADE_CHUNK};
use glam::DVec3;
use rayon::prelude::*;

/// Below this fraction of the bound of |grad f| near a hit, the gradient
/// there is too small to give the normal: f vanishes to a higher order
/// (`g^3`, or the heart's equator, where its gradient is 0 all along the
/// surface) and its gradient's direction is rounding and higher-order terms.
const FLAT_GRADIENT: f64 = 1e-5;

/// Computes the normals of finished hits that lack one: the gradient's
/// direction, or where the gradient is too small ([`FLAT_GRADIENT`]), the
/// normal of the surface through the neighbouring pixels' hits. In chunks of
/// [`SHADE_CHUNK`] pixels.
pub(crate) fn ensure_normals(ctx: &Ctx, px: &mut Pixels) {
    let mut flat = Vec::new();
    for start in (0..ctx.len()).step_by(SHADE_CHUNK) {
        let end = (start + SHADE_CHUNK).min(ctx.len());
        let todo: Vec<usize> = (start..end)
            .into_par_iter()
            .filter(|&i| px.is_hit(i) && px.normals[i].is_nan())
            .collect();
        let (dirs, points): (Vec<DVec3>, Vec<DVec3>) = todo
            .par_iter()
            .map(|&i| {
                let d = ctx.camera_ray(i, 0.0, 0).dir;
                (d, ctx.view.eye + d * px.hit_t[i])
            })
            .unzip();
        let grads = tile_gradients(ctx, &todo, &points);
        let normals: Vec<(DVec3, bool)> = (0..todo.len())
            .into_par_iter()
            .map(|k| (facing_normal(grads[k], dirs[k]), is_flat(ctx, grads[k], points[k])))
            .collect();
        for ((k, &i), (n, is_flat)) in todo.iter().enumerate().zip(normals) {
            px.normals[i] = n.as_vec3();
            px.back[i] = !is_front(grads[k], dirs[k]);
            if let Some(slope) = px.slopes.get_mut(i) {
                *slope = grads[k].length() as f32;
            }
            if is_flat {
                flat.push(i);
            }
        }
    }
    for i in flat {
        if let Some(n) = neighbours_normal(ctx, px, i) {
            px.normals[i] = n.as_vec3();
        }
    }
}

/// Hits share a pruned tape for their gradients by image tiles of this many
/// pixels a side: neighbouring hits lie on the same few parts of a model.
const TILE: u32 = 16;
// A tile of a render (`--tile`) must start on a block's corner.
const _: () = assert!(crate::render::tiles::TILE_ALIGN.is_multiple_of(TILE));

/// Fields of fewer ops evaluate at hits on their own tape: pruning it
/// costs more than the ops it could drop.
const MIN_PRUNE_OPS: usize = 64;

/// Whether hits are evaluated by tapes pruned to the boxes around groups
/// of them: pruning is on and the field is a tape of [`MIN_PRUNE_OPS`] or
/// more.
pub(crate) fn prunes_at_hits(ctx: &Ctx) -> bool {
    ctx.opts.prune && ctx.field.tape_len().is_some_and(|n| n >= MIN_PRUNE_OPS)
}

/// The gradients of f at `points`, the hit points of the pixels `pixels`:
/// each image tile's hits by the tape pruned to the box around them (equal
/// to f there), in parallel; all by f itself where the field is short,
/// cannot prune, or pruning is off.
fn tile_gradients(ctx: &Ctx, pixels: &[usize], points: &[DVec3]) -> Vec<DVec3> {
    let field = &ctx.field;
    if !prunes_at_hits(ctx) {
        return gradients(field, points);
    }
    let tile_of = |k: usize| {
        let (x, y) = ctx.pixel(pixels[k]);
        (y / TILE, x / TILE)
    };
    let mut order: Vec<usize> = (0..points.len()).collect();
    order.sort_by_key(|&k| tile_of(k));
    let groups: Vec<&[usize]> = order.chunk_by(|&a, &b| tile_of(a) == tile_of(b)).collect();
    let grads: Vec<Vec<DVec3>> = groups
        .par_iter()
        .map(|group| {
            let pts: Vec<DVec3> = group.iter().map(|&k| points[k]).collect();
            let (lo, hi) = pts.iter().fold((pts[0], pts[0]), |(lo, hi), &p| (lo.min(p), hi.max(p)));
            let mut out = vec![DVec3::ZERO; pts.len()];
            match field.prune(None, lo, hi).and_then(|p| p.tape) {
                Some(tape) => field.grads_tape(&tape, &pts, &mut out),
                None => field.eval_grads(&pts, &mut out),
            }
            out
        })
        .collect();
    let mut out = vec![DVec3::ZERO; points.len()];
    for (group, g) in groups.iter().zip(grads) {
        for (&k, g) in group.iter().zip(g) {
            out[k] = g;
        }
    }
    out
}

/// Whether the gradient `g` at the hit point `p` is too small to give the normal.
pub(crate) fn is_flat(ctx: &Ctx, g: DVec3, p: DVec3) -> bool {
    g.length() < FLAT_GRADIENT * ctx.mp.bound_near(ctx.mp.clamp(p))
}

/// The normal at pixel `i`'s hit of the surface through its neighbours'
/// hits (within a few footprints in depth; on each axis both, or one side),
/// facing the viewer; `None` without such neighbours.
fn neighbours_normal(ctx: &Ctx, px: &Pixels, i: usize) -> Option<DVec3> {
    let (w, h) = (ctx.opts.width, ctx.opts.height);
    let (x, y) = ctx.pixel(i);
    let t = px.hit_t[i];
    let reach = 8.0 * ctx.footprint.at(t);
    let near = |j: Option<usize>| j.filter(|&j| px.is_hit(j) && (px.hit_t[j] - t).abs() <= reach);
    let at = |j: usize| ctx.view.eye + ctx.camera_ray(j, 0.0, 0).dir * px.hit_t[j];
    // The surface's tangent along one axis of the image: a central
    // difference where both neighbours are near, else a one-sided one.
    let tangent = |before: Option<usize>, after: Option<usize>| match (near(before), near(after)) {
        (Some(b), Some(a)) => Some(at(a) - at(b)),
        (None, Some(a)) => Some(at(a) - at(i)),
        (Some(b), None) => Some(at(i) - at(b)),
        (None, None) => None,
    };
    let index = |x: u32, y: u32| y as usize * w as usize + x as usize;
    let across = tangent((x > 0).then(|| index(x - 1, y)), (x + 1 < w).then(|| index(x + 1, y)))?;
    let down = tangent((y > 0).then(|| index(x, y - 1)), (y + 1 < h).then(|| index(x, y + 1)))?;
    let dir = ctx.camera_ray(i, 0.0, 0).dir;
    let n = across.cross(down).try_normalize()?;
    Some(if n.dot(dir) > 0.0 { -n } else { n })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::setup::context::Grids;
    use crate::render::shading::pixels::sphere_hits;
    use crate::render::testutil::sdf_sphere;
    use crate::render::{Camera, Field, RenderOptions, Scene, TapeField};

    /// The unit sphere, whose gradient the field gives as a tiny vector along z.
    struct FlatGradient(crate::render::testutil::FnField);

    impl Field for FlatGradient {
        fn bounds(&self) -> (DVec3, DVec3) {
            self.0.bounds()
        }
        fn eval_batch(&self, xs: &[f64], ys: &[f64], zs: &[f64], out: &mut [f64]) {
            self.0.eval_batch(xs, ys, zs, out);
        }
        fn eval_grad(&self, p: DVec3) -> (f64, DVec3) {
            (self.0.eval_grad(p).0, DVec3::new(0.0, 0.0, 1e-9))
        }
    }

    #[test]
    fn flat_gradients_take_the_normal_of_the_neighbouring_hits() {
        let (w, h) = (120, 90);
        let eye = DVec3::new(0.4, 0.7, 4.0);
        let scene = Scene::new(Camera::new(eye, DVec3::ZERO, 40.0));
        let field = FlatGradient(sdf_sphere(DVec3::ZERO, 1.0));
        let ctx = Ctx::new(&field, &scene, &RenderOptions::new(w, h, 1.0), Grids::Planned).expect("context");
        let mut px = sphere_hits(&ctx, eye);
        ensure_normals(&ctx, &mut px);
        let mut checked = 0;
        for i in (0..ctx.len()).filter(|&i| px.is_hit(i)) {
            let p = eye + ctx.camera_ray(i, 0.0, 0).dir * px.hit_t[i];
            // Off the silhouette, where neighbours are on the sphere too.
            if p.normalize().dot((eye - p).normalize()) > 0.5 {
                let angle = px.normals[i].as_dvec3().dot(p.normalize()).clamp(-1.0, 1.0).acos();
                assert!(
                    angle < 0.05,
                    "pixel {i}: normal {} against {}",
                    px.normals[i],
                    p.normalize()
                );
                checked += 1;
            }
        }
        assert!(checked > 2000, "{checked}");
    }

    #[test]
    fn tile_gradients_are_the_gradients_of_f() {
        // A union of 40 balls (well over MIN_PRUNE_OPS), its hits seen
        // from the default camera: each tile's pruned tape gives f's
        // gradient to the bit.
        let balls: Vec<String> = (0..40)
            .map(|i| {
                let a = f64::from(i) * 0.7;
                format!(
                    "sphere(p - [{:.3}, {:.3}, {:.3}], 0.3)",
                    a.cos(),
                    (0.37 * a).sin(),
                    a.sin()
                )
            })
            .collect();
        let src = format!("bounds [-2, -2, -2] .. [2, 2, 2]; surface min({});", balls.join(", "));
        let surface = crate::compile::compile_source(&src).expect("compiles");
        assert!(surface.tape.len() >= MIN_PRUNE_OPS, "{} ops", surface.tape.len());
        let field = TapeField::new(&surface);
        let scene = crate::render::scene_of(&surface, 96, 72);
        let out = crate::render::render(&field, &scene, &RenderOptions::new(96, 72, 1.0), None).expect("renders");
        let ctx = Ctx::new(&field, &scene, &RenderOptions::new(96, 72, 1.0), Grids::Planned).expect("context");
        let pixels: Vec<usize> = (0..ctx.len()).filter(|&i| out.hit[i]).collect();
        let points: Vec<DVec3> = pixels
            .iter()
            .map(|&i| ctx.view.eye + ctx.camera_ray(i, 0.0, 0).dir * out.depth[i])
            .collect();
        assert!(points.len() > 500, "{} hits", points.len());
        let prunes = ctx.field.prunes();
        let by_tile = tile_gradients(&ctx, &pixels, &points);
        assert!(ctx.field.prunes() > prunes, "the tiles pruned");
        for ((p, a), b) in points.iter().zip(&by_tile).zip(gradients(&field, &points)) {
            assert_eq!(
                a.to_array().map(f64::to_bits),
                b.to_array().map(f64::to_bits),
                "at {p}: {a} against {b}"
            );
        }
    }
}
