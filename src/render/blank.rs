//! Why a render drew nothing: cheap checks of the field and the view that
//! name the likely cause of an image without a single hit.

use crate::render::field::Field;
use crate::render::setup::camera::{Camera, View};
use crate::render::setup::framing::surface_cells;
use glam::DVec3;

/// The likely reason a render hit no pixel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum BlankCause {
    /// Sound intervals over an octree of cells show that f keeps one sign
    /// all over the bounds box, positive (`outside`) or negative: the box holds
    /// no surface.
    NoSurfaceInBox {
        /// True where f > 0: the box lies outside the solid.
        outside: bool,
    },
    /// The bounds box lies behind the camera or outside its view.
    BoxOutOfView,
    /// Neither: the surface may be thinner than a pixel, or lie where no
    /// ray of the image goes.
    Unknown,
}

impl BlankCause {
    /// The cause of a render of `field` seen by `camera` on a `width` x
    /// `height` image that hit nothing.
    pub fn of(field: &dyn Field, camera: &Camera, width: u32, height: u32) -> BlankCause {
        let (lo, hi) = field.bounds();
        let view = View::new(camera, width, height);
        if !sees_box(&view, lo, hi) {
            return BlankCause::BoxOutOfView;
        }
        match one_sign(field, lo, hi) {
            Some(outside) => BlankCause::NoSurfaceInBox { outside },
            None => BlankCause::Unknown,
        }
    }

    /// A warning for stderr that names the cause and what to try.
    pub fn warning(&self) -> String {
        let why = match self {
            BlankCause::NoSurfaceInBox { outside: true } => {
                "f > 0 all over the bounds box, so the box holds no surface: enlarge `bounds` or move the surface into it"
            }
            BlankCause::NoSurfaceInBox { outside: false } => {
                "f < 0 all over the bounds box, so the box lies inside the solid: enlarge `bounds` to reach the surface"
            }
            BlankCause::BoxOutOfView => {
                "the bounds box is behind the camera or outside its view: check `camera` (or --eye, --target, --fov)"
            }
            BlankCause::Unknown => {
                "the surface may be thinner than a pixel, or lie where no ray of the image goes"
            }
        };
        format!("warning: the render hit nothing: {why}")
    }
}

/// Whether the box `lo..hi` may show in the image: the eye is inside it, or
/// the part of it in front of the eye projects onto the image (that part's
/// corners are the box's corners in front and the points where its edges
/// cross the plane just in front of the eye; their hull's bounding
/// rectangle is tested, which may only err toward "seen").
fn sees_box(view: &View, lo: DVec3, hi: DVec3) -> bool {
    if view.eye.cmpge(lo).all() && view.eye.cmple(hi).all() {
        return true;
    }
    let corner = |c: usize| DVec3::new([lo.x, hi.x][c & 1], [lo.y, hi.y][c >> 1 & 1], [lo.z, hi.z][c >> 2 & 1]);
    let near = 1e-9 * (hi - lo).length().max(view.eye.distance(lo));
    let depth = |p: DVec3| view.depth(p) - near;
    let mut front: Vec<DVec3> = (0..8).map(corner).filter(|&p| depth(p) >= 0.0).collect();
    for a in 0..8 {
        for axis in 0..3 {
            let b = a | 1 << axis;
            if b == a {
                continue;
            }
            let (pa, pb) = (corner(a), corner(b));
            let (da, db) = (depth(pa), depth(pb));
            if (da < 0.0) != (db < 0.0) {
                front.push(pa + (pb - pa) * (da / (da - db)));
            }
        }
    }
    let projected: Vec<(f64, f64)> = front.iter().filter_map(|&p| view.project(p)).collect();
    if projected.is_empty() {
        return false;
    }
    let (w, h) = view.size();
    let (x0, x1) = projected
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(p.0), b.max(p.0)));
    let (y0, y1) = projected
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(p.1), b.max(p.1)));
    x1 >= 0.0 && x0 <= w && y1 >= 0.0 && y0 <= h
}

/// `Some(true)` when sound intervals prove f > 0 all over the box (no
/// cell of the framing's octree may hold the surface, [`surface_cells`]),
/// `Some(false)` when they prove f < 0, `None` otherwise.
fn one_sign(field: &dyn Field, lo: DVec3, hi: DVec3) -> Option<bool> {
    if !surface_cells(field).is_empty() {
        return None;
    }
    // No cell may vanish, and the cells tile the box: one sign over it.
    let c = (lo + hi) * 0.5;
    let mut f = [0.0];
    field.eval_batch(&[c.x], &[c.y], &[c.z], &mut f);
    f[0].is_finite().then_some(f[0] > 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::compile::compile_source;
    use crate::render::TapeField;

    fn cause(src: &str, camera: Camera) -> BlankCause {
        let surface = compile_source(src).expect("compiles");
        BlankCause::of(&TapeField::new(&surface), &camera, 64, 48)
    }

    const BOX: &str = "bounds [-1, -1, -1] .. [1, 1, 1];";

    #[test]
    fn the_cause_is_named() {
        let front = Camera::new(DVec3::new(0.0, 0.0, 5.0), DVec3::ZERO, 40.0);
        let outside = format!("{BOX} surface length(p - [5, 0, 0]) - 1;");
        assert_eq!(cause(&outside, front), BlankCause::NoSurfaceInBox { outside: true });
        let inside = format!("{BOX} surface length(p) - 9;");
        assert_eq!(cause(&inside, front), BlankCause::NoSurfaceInBox { outside: false });
        let sphere = format!("{BOX} surface length(p) - 0.5;");
        let away = Camera::new(DVec3::new(0.0, 0.0, 5.0), DVec3::new(0.0, 0.0, 10.0), 40.0);
        assert_eq!(cause(&sphere, away), BlankCause::BoxOutOfView);
        let aside = Camera::new(DVec3::new(0.0, 0.0, 5.0), DVec3::new(30.0, 0.0, 5.0), 40.0);
        assert_eq!(cause(&sphere, aside), BlankCause::BoxOutOfView);
        // Seen, with a surface in the box: no cause found.
        assert_eq!(cause(&sphere, front), BlankCause::Unknown);
        // From inside the box, it is in view.
        let within = Camera::new(DVec3::new(0.0, 0.0, 0.9), DVec3::ZERO, 40.0);
        assert_eq!(cause(&outside, within), BlankCause::NoSurfaceInBox { outside: true });
        for c in [
            BlankCause::NoSurfaceInBox { outside: true },
            BlankCause::BoxOutOfView,
            BlankCause::Unknown,
        ] {
            assert!(c.warning().starts_with("warning: the render hit nothing: "));
        }
    }

    #[test]
    fn a_projected_point_goes_back_through_its_pixel() {
        let camera = Camera::new(DVec3::new(1.0, 2.0, 5.0), DVec3::new(0.2, 0.0, -0.3), 35.0);
        let view = View::new(&camera, 64, 48);
        for (sx, sy) in [(0.0, 0.0), (10.5, 20.25), (63.0, 47.0), (32.0, 24.0)] {
            let p = view.eye + view.dir(sx, sy) * 3.7;
            let (x, y) = view.project(p).expect("in front");
            assert!((x - sx).abs() < 1e-9 && (y - sy).abs() < 1e-9, "{sx},{sy} -> {x},{y}");
        }
        assert_eq!(view.project(view.eye - view.dir(10.0, 10.0)), None, "behind the eye");
    }
}
