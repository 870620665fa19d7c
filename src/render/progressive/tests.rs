//! The pass loop's queues and caps give the same render as without them.

use super::*;
use crate::render::setup::options::Rect;
use glam::DVec3;

#[test]
fn take_where_splits_by_the_predicate() {
    let mut v: Vec<u32> = (0..20).collect();
    let mut taken = vec![100];
    take_where(&mut v, |x| x % 3 == 0, &mut taken);
    taken.sort_unstable();
    v.sort_unstable();
    assert_eq!(taken, vec![0, 3, 6, 9, 12, 15, 18, 100]);
    assert_eq!(v, (0..20).filter(|x| x % 3 != 0).collect::<Vec<_>>());
}
use crate::render::setup::camera::Camera;
use crate::render::testutil::sdf_sphere;

#[test]
fn a_render_can_move_to_a_worker_thread() {
    fn send<T: Send>(_: &T) {}
    let field = sdf_sphere(DVec3::ZERO, 1.0);
    let scene = Scene::new(Camera::new(DVec3::new(0.0, 0.3, 3.5), DVec3::ZERO, 40.0));
    let pr = ProgressiveRender::new(&field, &scene, &RenderOptions::new(16, 16, 1.0)).unwrap();
    send(&pr);
    let out = std::thread::scope(|s| {
        s.spawn(move || {
            let mut pr = pr;
            while pr.step() {}
            pr.into_output()
        })
        .join()
        .unwrap()
    });
    assert!(out.stats.complete && out.hit.iter().any(|&h| h));
}

/// The unit sphere at 96x72 under the bound `lipschitz`, one round a pass.
fn sphere_96x72(lipschitz: f64) -> (crate::render::testutil::FnField, Scene, RenderOptions) {
    let field = sdf_sphere(DVec3::ZERO, 1.0);
    let scene = Scene::new(Camera::new(DVec3::new(0.0, 0.3, 3.5), DVec3::ZERO, 40.0));
    let mut opts = RenderOptions::new(96, 72, lipschitz);
    opts.steps_per_pass = 1;
    (field, scene, opts)
}

#[test]
fn capped_live_rays_give_the_same_render() {
    let (field, scene, opts) = sphere_96x72(1.0);
    let plain = crate::render::render(&field, &scene, &opts, None).unwrap();
    let mut pr = ProgressiveRender::new(&field, &scene, &opts).unwrap();
    pr.queues.ray_cap = 40;
    let mut waited = false;
    while pr.step() {
        // A split adds at most 4 rays, so the cap holds to within 3.
        assert!(
            pr.marching_rays() < pr.queues.ray_cap + 4,
            "{} rays",
            pr.marching_rays()
        );
        waited |= !pr.queues.waiting.is_empty();
    }
    assert!(waited, "the cap never held a cone back");
    let capped = pr.into_output();
    assert!(capped.stats.complete);
    assert_eq!(capped.hit, plain.hit);
    assert_eq!(capped.image, plain.image);
    assert_eq!(capped.stats.evaluations, plain.stats.evaluations);
}

#[test]
fn capped_rays_with_active_regions_still_finish() {
    // Rays held outside a region do not count toward the cap (its cones
    // would wait for rays that only march once the region is done).
    let (field, scene, opts) = sphere_96x72(1.0);
    let plain = crate::render::render(&field, &scene, &opts, None).unwrap();
    let mut pr = ProgressiveRender::new(&field, &scene, &opts).unwrap();
    pr.queues.ray_cap = 8;
    while !pr.preview_ready() {
        pr.step();
    }
    pr.set_regions(vec![Rect::new(40, 30, 16, 12)]);
    let mut passes = 0;
    while pr.step() {
        passes += 1;
        assert!(passes < 100_000, "the render does not finish");
    }
    let out = pr.into_output();
    assert!(out.stats.complete);
    assert_eq!(out.hit, plain.hit);
    assert_eq!(out.image, plain.image);
}

#[test]
fn regions_refine_first_and_the_rest_waits() {
    let (field, scene, opts) = sphere_96x72(2.0);
    let region = Rect::new(32, 16, 32, 32);
    let mut pr = ProgressiveRender::new(&field, &scene, &opts).unwrap();
    while !pr.preview_ready() {
        pr.step(); // the first full preview over the whole image, then steer
    }
    pr.set_regions(vec![region]);
    let outside_before: Vec<(Rect, f64, u32)> = pr
        .queues
        .cones
        .iter()
        .chain(&pr.queues.before_grid)
        .filter(|c| !c.rect.intersects(&region))
        .map(|c| (c.rect, c.r, c.steps))
        .collect();
    let inside = |pr: &ProgressiveRender| {
        (region.y..region.y + region.h).all(|y| (region.x..region.x + region.w).all(|x| pr.px.done[pr.index(x, y)]))
    };
    let mut passes = 0;
    while !inside(&pr) {
        assert!(pr.step());
        passes += 1;
        // Everything outside the region is still exactly as it was.
        let mut outside: Vec<(Rect, f64, u32)> = pr
            .queues
            .cones
            .iter()
            .chain(&pr.queues.held_cones)
            .filter(|c| !c.rect.intersects(&region))
            .map(|c| (c.rect, c.r, c.steps))
            .collect();
        outside.sort_by_key(|o| (o.0.y, o.0.x));
        let mut before = outside_before.clone();
        before.sort_by_key(|o| (o.0.y, o.0.x));
        assert_eq!(outside, before, "pass {passes}");
    }
    assert!(passes > 3 && !outside_before.is_empty());
    while pr.step() {}
    assert!(pr.is_complete());
    let steered = pr.into_output();
    let plain = crate::render::render(&field, &scene, &opts, None).unwrap();
    assert_eq!(steered.hit, plain.hit);
    assert_eq!(steered.image, plain.image);
}

#[test]
fn the_first_preview_comes_before_the_planned_grid_and_splits_wait_for_it() {
    let src = "bounds [-1.4, -1.4, -1.4] .. [1.4, 1.4, 1.4]; surface x^4 + y^4 + z^4 - (x^2 + y^2 + z^2) + 0.3;";
    let surface = crate::compile::compile_source(src).expect("compiles");
    let field = crate::render::TapeField::new(&surface);
    let scene = Scene::new(Camera::new(DVec3::new(0.3, 0.8, 4.0), DVec3::ZERO, 40.0));
    let mut opts = RenderOptions::new(96, 72, 10.0);
    opts.local_cells = Some(24);
    let mut pr = ProgressiveRender::new(&field, &scene, &opts).unwrap();
    assert!(pr.ctx.grid_pending(), "a coarse grid first");
    assert_eq!(pr.ctx.local_cells, 8);
    while !pr.preview_ready() {
        assert!(pr.step());
        // No sample split on the coarse grid's bounds: they wait. And none
        // marched on it past SETTLE_STEPS, whatever the others did.
        assert!(pr.queues.rays.is_empty() && pr.queues.cones.iter().all(|c| c.coarse));
        assert!(pr.queues.cones.iter().all(|c| c.steps < SETTLE_STEPS));
        assert!(pr.queues.before_grid.iter().all(|c| c.steps <= SETTLE_STEPS));
    }
    assert!(pr.ctx.grid_pending(), "the preview was ready before the planned grid");
    assert!(!pr.queues.before_grid.is_empty());
    let waited = pr.queues.before_grid.len();
    assert!(pr.step());
    assert!(!pr.ctx.grid_pending() && pr.queues.before_grid.is_empty());
    assert_eq!(pr.ctx.local_cells, 24);
    let steps_before = pr.ctx.field.count();
    while pr.step() {}
    let out = pr.into_output();
    assert!(out.stats.complete && out.stats.local_cells == 24 && out.stats.evaluations > steps_before);
    // The same hits as the ray caster, which builds the planned grid at once.
    opts.method = crate::render::Method::Raycast;
    let cast = crate::render::render(&field, &scene, &opts, None).unwrap();
    assert_eq!(out.hit, cast.hit, "{waited} samples waited");
}

#[test]
fn samples_away_from_the_needed_pixels_are_not_marched() {
    for method in [Method::Progressive, Method::Raycast] {
        let (field, scene, mut opts) = sphere_96x72(1.5);
        opts.method = method;
        let whole = crate::render::render(&field, &scene, &opts, None).unwrap();
        let needed = Rect::new(30, 20, 9, 7);
        opts.needed = Some(needed);
        let part = crate::render::render(&field, &scene, &opts, None).unwrap();
        assert!(
            part.stats.evaluations * 4 < whole.stats.evaluations,
            "{method:?}: {} of {} evaluations",
            part.stats.evaluations,
            whole.stats.evaluations
        );
        let mut hits = 0;
        for y in 0..72 {
            for x in 0..96 {
                let i = (y * 96 + x) as usize;
                if needed.contains(x, y) {
                    // Bit for bit what the whole render found there.
                    assert_eq!(part.depth[i].to_bits(), whole.depth[i].to_bits(), "{method:?}: {x},{y}");
                    hits += usize::from(part.hit[i]);
                } else {
                    assert!(!part.hit[i], "{method:?}: {x},{y} outside is a miss");
                }
            }
        }
        assert!(hits > 0, "the needed pixels see the sphere");
    }
}
