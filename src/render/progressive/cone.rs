//! A progressive sample: the cone from the eye through a rectangle of pixels,
//! with the invariant that it holds no surface within distance `r` of the eye.

use crate::render::march::MarchParams;
use crate::render::rounds::Probe;
use crate::render::setup::camera::View;
use crate::render::setup::options::Rect;
use crate::render::tapes::{TapeChoice, TapeId};
use glam::DVec3;

/// Relative float safety margin on the empty radius and the split test.
const SAFETY: f64 = 1e-9;

/// What the cone does after its latest step.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum ConeState {
    /// Keeps marching.
    March,
    /// The surface may touch the cone near `r`: split (or start the pixel ray).
    Split,
    /// `r` passed the farthest box corner: the whole rectangle is background.
    Background,
}

/// One sample of the quadtree.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Cone {
    /// Pixels covered.
    pub rect: Rect,
    /// Unit axis through the rectangle's centre.
    pub axis: DVec3,
    cos_a: f64,
    sin_a: f64,
    /// `2 sin(a/2)`: split when the empty radius is at most this times `r`.
    split_k: f64,
    /// Distance from the eye up to which the cone is empty.
    pub r: f64,
    /// Beyond this distance the cone is outside the box: background.
    r_bg: f64,
    /// Empty radius found by the latest step (infinite before the first, 0 when f
    /// was not finite).
    pub d: f64,
    /// Evaluations spent on this cone and its ancestors.
    pub steps: u32,
    /// Whether it is one of the first, coarsest samples, still settling
    /// (not yet held back from a split by a pending grid).
    pub coarse: bool,
    /// State after the latest step.
    pub state: ConeState,
    /// The tapes it evaluates: its own, and one specialised to the part
    /// near its front (a cheaper one where the surface is).
    pub tapes: TapeChoice,
}

impl Cone {
    /// The cone through `rect`, empty up to `r`; its half-angle `a` is the largest
    /// angle between the axis and the rays through the rectangle's corners. It
    /// starts no nearer than where it can first meet the box, and is born
    /// [`ConeState::Background`] if it never meets the box beyond `r`.
    pub fn new(rect: Rect, r: f64, steps: u32, coarse: bool, view: &View, mp: &MarchParams) -> Self {
        let (x0, y0) = (f64::from(rect.x), f64::from(rect.y));
        let (x1, y1) = (x0 + f64::from(rect.w), y0 + f64::from(rect.h));
        let axis = view.dir(0.5 * (x0 + x1), 0.5 * (y0 + y1));
        let a = [(x0, y0), (x1, y0), (x0, y1), (x1, y1)]
            .into_iter()
            .map(|(x, y)| {
                let c = view.dir(x, y);
                axis.cross(c).length().atan2(axis.dot(c))
            })
            .fold(0.0, f64::max);
        let (r, r_bg, state) = match box_range(axis, a, mp) {
            Some((enter, leave)) if r.max(enter) <= leave => (r.max(enter), leave, ConeState::March),
            _ => (r, r, ConeState::Background),
        };
        Self {
            rect,
            axis,
            cos_a: a.cos(),
            sin_a: a.sin(),
            split_k: 2.0 * (0.5 * a).sin(),
            r,
            r_bg,
            d: f64::INFINITY,
            steps,
            coarse,
            state,
            tapes: TapeChoice::FULL,
        }
    }

    /// A box holding every point that the cone and its descendants may
    /// evaluate from now on up to the distance `end` from the eye: the part
    /// of the cone between `r` and `end` (at most where it leaves the bounds
    /// box), clamped to the box (query points are clamped to it too). Along
    /// axis `i` at angle `theta` to the cone's axis, a unit vector of the
    /// cone has a component in `[cos(min(theta + a, pi)), cos(max(theta - a, 0))]`.
    pub fn segment(&self, end: f64, mp: &MarchParams) -> (DVec3, DVec3) {
        let a = self.sin_a.atan2(self.cos_a);
        let (near, far) = (self.r, end.min(self.r_bg));
        let (mut lo, mut hi) = (DVec3::ZERO, DVec3::ZERO);
        for i in 0..3 {
            let theta = self.axis[i].clamp(-1.0, 1.0).acos();
            let v_hi = (theta - a).max(0.0).cos();
            let v_lo = (theta + a).min(std::f64::consts::PI).cos();
            let ends = [near * v_lo, far * v_lo, near * v_hi, far * v_hi];
            let (l, h) = ends
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &e| (l.min(e), h.max(e)));
            // Rounding of the trigonometry and of the marching points.
            let pad = 1e-9 * (far + mp.eye[i].abs()) + 1e-12;
            lo[i] = mp.eye[i] + l - pad;
            hi[i] = mp.eye[i] + h + pad;
        }
        (mp.clamp(lo), mp.clamp(hi))
    }

    /// Where the cone leaves the bounds box (beyond it, background).
    pub fn far(&self) -> f64 {
        self.r_bg
    }

    /// The cone with its exit from the box no farther than `far`, the exit
    /// of a cone that holds it (beyond which it holds no box point either),
    /// so that it stays in the region its ancestors pruned over.
    pub fn within(mut self, far: f64) -> Self {
        if self.state == ConeState::March {
            self.r_bg = self.r_bg.min(far);
            if self.r > self.r_bg {
                self.state = ConeState::Background;
            }
        }
        self
    }

    /// The empty radius at or below which the cone splits at its current `r`.
    pub fn split_radius(&self) -> f64 {
        self.split_k * self.r
    }

    /// The rectangles of its (up to 4) children: each side halved where longer than 1.
    pub fn children(&self) -> impl Iterator<Item = Rect> {
        let halves = |start: u32, len: u32| {
            let first = len.div_ceil(2);
            [(start, first), (start + first, len - first)]
        };
        let Rect { x, y, w, h } = self.rect;
        halves(y, h)
            .into_iter()
            .flat_map(move |(cy, ch)| halves(x, w).into_iter().map(move |(cx, cw)| Rect::new(cx, cy, cw, ch)))
            .filter(|r| r.w > 0 && r.h > 0)
    }

    /// The width of the cone at its front, `2 r sin a`.
    pub fn width(&self) -> f64 {
        2.0 * self.r * self.sin_a
    }

    /// The point on the axis at the front of the empty region.
    pub fn point(&self, eye: DVec3) -> DVec3 {
        eye + self.axis * self.r
    }
}

/// The distances `(enter, leave)` from the eye outside of which the cone (axis
/// `axis`, half-angle `a`) holds no point of the box, or `None` if it never meets
/// it. With `n` a face's outward normal: if the eye is outside that face (by
/// `gap`), a cone point `eye + s v` is still outside while `s < gap / max(-n.v)`,
/// with `max(-n.v) = cos(max(phi - a, 0))`, `phi` the angle between the axis and
/// `-n`; if the eye is inside it and every `v` has `n.v >= cos(theta + a) > 0`
/// (`theta` the angle to `n`), points are outside once `s > -gap / cos(theta + a)`.
/// `leave` is at most the distance to the farthest corner.
fn box_range(axis: DVec3, a: f64, mp: &MarchParams) -> Option<(f64, f64)> {
    use std::f64::consts::FRAC_PI_2;
    let (mut enter, mut leave) = (0.0f64, mp.r_far);
    for i in 0..3 {
        for (sign, plane) in [(-1.0, -mp.lo[i]), (1.0, mp.hi[i])] {
            let theta = (sign * axis[i]).clamp(-1.0, 1.0).acos();
            let gap = sign * mp.eye[i] - plane;
            if gap > 0.0 {
                let phi = std::f64::consts::PI - theta;
                if phi - a >= FRAC_PI_2 {
                    return None;
                }
                enter = enter.max(gap / (phi - a).max(0.0).cos() * (1.0 - SAFETY));
            } else if theta + a < FRAC_PI_2 - 1e-6 {
                leave = leave.min(-gap / (theta + a).cos() * (1.0 + SAFETY));
            }
        }
    }
    (enter <= leave).then_some((enter, leave))
}

impl Probe for Cone {
    type Shared = MarchParams;

    fn tape(&self) -> TapeId {
        self.tapes.at(self.r)
    }

    fn query(&self, mp: &MarchParams) -> DVec3 {
        mp.clamp(self.point(mp.eye))
    }

    /// With `c` the front point, `q` its nearest box point, `e = |c - q|` and `d_q`
    /// an empty radius about `q` (`|f(q)|/L` or a local one), the ball of radius
    /// `d = sqrt(e^2 + d_q^2)` about `c` holds no surface of the box; the shell up to
    /// `r' = r cos a + sqrt(d^2 - r^2 sin^2 a)` lies in it when `d > 2 r sin(a/2)`.
    /// Inside the box the local bounds may do better by the slope of f along
    /// the axis ([`MarchParams::cone_free`]): the front moves to the farther
    /// of the two, and the cone splits when the ball leaves its front
    /// uncovered and the slope does not move it by its split radius either.
    fn advance(&mut self, f: f64, mp: &MarchParams) {
        self.steps = self.steps.saturating_add(1);
        if !f.is_finite() {
            self.d = 0.0;
            self.state = ConeState::Split;
            return;
        }
        let c = self.point(mp.eye);
        let q = mp.clamp(c);
        let d = c.distance(q).hypot(mp.empty_radius(q, f)) * (1.0 - SAFETY);
        self.d = d;
        let split = self.split_radius() * (1.0 + SAFETY);
        // Inside the box, the local bounds may know the slope along the
        // axis; a step shorter than the split radius is not worth having
        // (the ball's rule then decides, as without local bounds).
        let along = if c == q {
            mp.cone_free(q, self.axis, self.r, (self.sin_a, self.cos_a), f) * (1.0 - SAFETY)
        } else {
            0.0
        };
        let along = if along > split { along } else { 0.0 };
        if d <= split && along == 0.0 {
            self.state = ConeState::Split;
            return;
        }
        let rs = self.r * self.sin_a;
        let ball = if d > split {
            self.r * self.cos_a + (d * d - rs * rs).max(0.0).sqrt()
        } else {
            self.r
        };
        self.r = ball.max(self.r + along);
        if self.r > self.r_bg {
            self.state = ConeState::Background;
        } else if self.steps >= mp.max_steps {
            self.state = ConeState::Split;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::field::Field;
    use crate::render::rounds::eval_round;
    use crate::render::setup::camera::Camera;
    use crate::render::testutil::sdf_sphere;

    fn view() -> View {
        View::new(&Camera::new(DVec3::new(0.0, 0.0, 5.0), DVec3::ZERO, 40.0), 64, 48)
    }

    #[test]
    fn children_tile_the_parent() {
        let v = view();
        let mp = MarchParams::new(1.0, (DVec3::splat(-2.0), DVec3::splat(2.0)), v.eye, 100);
        for rect in [Rect::new(0, 0, 16, 16), Rect::new(48, 32, 5, 3), Rect::new(3, 4, 1, 2)] {
            let cone = Cone::new(rect, 1.0, 0, true, &v, &mp);
            let kids: Vec<Rect> = cone.children().collect();
            let area: u32 = kids.iter().map(|k| k.w * k.h).sum();
            assert_eq!(area, rect.w * rect.h, "{rect:?}");
            for k in &kids {
                assert!(rect.contains(k.x, k.y) && rect.contains(k.x + k.w - 1, k.y + k.h - 1));
                let child = Cone::new(*k, 1.0, 0, false, &v, &mp);
                assert!(child.sin_a <= cone.sin_a + 1e-15);
            }
        }
    }

    #[test]
    fn cone_stays_empty_and_splits_before_the_surface() {
        // A sphere of radius 1 at the origin; the eye at z = 5. Every point of the
        // cone within distance r of the eye must stay outside the sphere.
        let v = view();
        let sphere = sdf_sphere(DVec3::ZERO, 1.0);
        let mp = MarchParams::new(1.0, sphere.bounds(), v.eye, 1000);
        let mut cones = vec![Cone::new(Rect::new(24, 16, 16, 16), 0.0, 0, true, &v, &mp)];
        assert!(
            (cones[0].r - 3.0).abs() < 1e-6,
            "starts at the box face, not at the eye"
        );
        while cones[0].state == ConeState::March {
            eval_round(&sphere, &mut cones, &mp);
        }
        let cone = cones[0];
        assert_eq!(cone.state, ConeState::Split);
        let corner = v.dir(24.0, 16.0);
        for dir in [cone.axis, corner] {
            let p = v.eye + dir * cone.r;
            assert!(p.length() > 1.0, "front point inside the sphere");
        }
        assert!(cone.r > 3.0, "the cone got close: r = {}", cone.r);
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]
        /// The invariant: when a cone stops, no ray through its rectangle meets
        /// the sphere before distance r, whatever the bound L >= 1.
        #[test]
        fn cones_never_swallow_the_surface(
            x in 0u32..56, y in 0u32..40, size in 1u32..16,
            cx in -0.6f64..0.6, cy in -0.6f64..0.6, r in 0.3f64..1.2, l in 1.0f64..4.0,
        ) {
            let v = view();
            let c = DVec3::new(cx, cy, 0.0);
            let sphere = sdf_sphere(c, r);
            let mp = MarchParams::new(l, sphere.bounds(), v.eye, 1000);
            let rect = Rect::new(x, y, size.min(64 - x), size.min(48 - y));
            let mut cones = vec![Cone::new(rect, 0.0, 0, true, &v, &mp)];
            while cones[0].state == ConeState::March {
                eval_round(&sphere, &mut cones, &mp);
            }
            let cone = cones[0];
            for i in 0..=8 {
                for j in 0..=8 {
                    let sx = f64::from(rect.x) + f64::from(rect.w) * f64::from(i) / 8.0;
                    let sy = f64::from(rect.y) + f64::from(rect.h) * f64::from(j) / 8.0;
                    let (hit, _) = crate::render::testutil::sphere_reference(v.eye, v.dir(sx, sy), c, r);
                    if hit {
                        let d = v.dir(sx, sy);
                        let along = (c - v.eye).dot(d);
                        let first = along - (r * r - ((c - v.eye).length_squared() - along * along)).sqrt();
                        proptest::prop_assert!(first >= cone.r * (1.0 - 1e-9), "surface at {first} < r {}", cone.r);
                    }
                }
            }
        }
    }

    #[test]
    fn cones_pointing_away_become_background_cheaply() {
        let v = View::new(
            &Camera::new(DVec3::new(0.0, 0.0, 5.0), DVec3::new(0.0, 0.0, 10.0), 40.0),
            64,
            48,
        );
        let sphere = sdf_sphere(DVec3::ZERO, 1.0);
        let mp = MarchParams::new(1.0, sphere.bounds(), v.eye, 1000);
        // Looking away from the box: background at birth, no evaluation at all.
        let cone = Cone::new(Rect::new(0, 0, 16, 16), 3.0, 0, true, &v, &mp);
        assert_eq!(cone.state, ConeState::Background);
        // Looking through the box past a small sphere: background right after the
        // box's far face, much nearer than the farthest corner.
        let v = View::new(
            &Camera::new(DVec3::new(0.0, 0.0, 5.0), DVec3::new(0.5, 0.5, 0.0), 20.0),
            64,
            48,
        );
        let small = sdf_sphere(DVec3::ZERO, 0.2);
        let mp = MarchParams::new(1.0, small.bounds(), v.eye, 1000);
        let mut cones = vec![Cone::new(Rect::new(24, 16, 16, 16), 0.0, 0, true, &v, &mp)];
        let mut rounds = 0;
        while cones[0].state == ConeState::March {
            eval_round(&small, &mut cones, &mp);
            rounds += 1;
        }
        assert_eq!(cones[0].state, ConeState::Background);
        assert!(cones[0].r_bg < mp.r_far - 0.3, "{} vs {}", cones[0].r_bg, mp.r_far);
        assert!(rounds < 10, "{rounds} rounds");
    }
}
