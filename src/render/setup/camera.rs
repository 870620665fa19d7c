//! The camera (a pinhole, or orthographic) and the mapping from image
//! coordinates to rays.

use glam::DVec3;

/// The eight corners of the box `lo..hi`.
pub(crate) fn box_corners(lo: DVec3, hi: DVec3) -> [DVec3; 8] {
    std::array::from_fn(|i| {
        DVec3::new(
            if i & 1 == 0 { lo.x } else { hi.x },
            if i & 2 == 0 { lo.y } else { hi.y },
            if i & 4 == 0 { lo.z } else { hi.z },
        )
    })
}

/// A camera: a pinhole with a vertical field of view, or orthographic with
/// a half height; right-handed, `up` (+y by default) up in the image.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    /// Position of the eye.
    pub eye: DVec3,
    /// Point the camera looks at.
    pub target: DVec3,
    /// Vertical field of view in degrees, strictly between 0 and 180 (others
    /// give [`Camera::DEFAULT_FOV`]).
    pub fov_deg: f64,
    /// The direction that is up in the image (its part across the view
    /// direction), if given; else +y, or ±z looking straight along y.
    pub up: Option<DVec3>,
    /// Orthographic, with this half height of the view (finite and
    /// positive): rays parallel to the view direction, `fov_deg` unused.
    pub ortho: Option<f64>,
}

/// An orthographic camera is traced as a pinhole this many times its half
/// height (or its eye's distance, if more) behind its target: its rays then
/// part by at most a millionth of a radian times the aspect, so a point at
/// depth `z` from the target moves by at most `z / 1e6` times its offset
/// from the axis, a thousandth of a pixel on an 8192-pixel image of a
/// scene a hundred half heights deep. One tracer then serves both cameras,
/// and hits keep ten digits of the scene's size at that distance.
const ORTHO_DISTANCE: f64 = 1e6;

impl Camera {
    /// Default vertical field of view of [`Camera::framing`], in degrees.
    pub const DEFAULT_FOV: f64 = 35.0;

    /// A camera at `eye` looking at `target`.
    pub fn new(eye: DVec3, target: DVec3, fov_deg: f64) -> Self {
        Self {
            eye,
            target,
            fov_deg,
            up: None,
            ortho: None,
        }
    }

    /// The same camera, orthographic with half height `h` if given.
    pub fn with_ortho(self, ortho: Option<f64>) -> Self {
        Self { ortho, ..self }
    }

    /// The pinhole that traces this camera: itself, or for an orthographic
    /// one the pinhole far behind its target ([`ORTHO_DISTANCE`]) whose
    /// view at the target is `2 h` high. It sees the whole box along the
    /// view direction, also what lies behind the eye.
    pub fn pinhole(&self) -> Camera {
        let Some(h) = self.ortho else {
            return *self;
        };
        let (forward, _, _) = self.basis();
        let distance = ORTHO_DISTANCE * h.max(self.eye.distance(self.target));
        Camera::new(
            self.target - forward * distance,
            self.target,
            2.0 * (h / distance).atan().to_degrees(),
        )
        .with_up(self.up)
    }

    /// The same camera with `up` up in the image (`None`: the default).
    pub fn with_up(self, up: Option<DVec3>) -> Self {
        Self { up, ..self }
    }

    /// Whether the eye and target are apart and a given `up` is not zero
    /// nor along the view direction (within a millionth of a radian): else
    /// the camera looks nowhere or has no up.
    pub fn is_proper(&self) -> bool {
        let unit = |v: DVec3| (v / v.abs().max_element()).try_normalize();
        match (unit(self.target - self.eye), self.up.map(unit)) {
            (None, _) | (_, Some(None)) => false,
            (Some(d), Some(Some(u))) => d.cross(u).length() > 1e-6,
            (Some(_), None) => true,
        }
    }

    /// A 3/4 view from above-front (+z is front, +x right, +y up) of the box
    /// `lo..hi`, with [`Camera::DEFAULT_FOV`], from the nearest distance at which
    /// all eight corners fall inside the central 92% of an image of the given
    /// aspect (width / height).
    pub fn framing(lo: DVec3, hi: DVec3, aspect: f64) -> Self {
        Self::framing_points(&box_corners(lo, hi), aspect, 0.92)
    }

    /// The view of [`Camera::framing`] that fits `points` (at least one)
    /// inside the central `fill` of the image instead of a box's corners
    /// inside 92 %, looking at the centre of their bounding box.
    pub fn framing_points(points: &[DVec3], aspect: f64, fill: f64) -> Self {
        let (lo, hi) = points
            .iter()
            .fold((DVec3::INFINITY, DVec3::NEG_INFINITY), |(l, h), &p| {
                (l.min(p), h.max(p))
            });
        let centre = (lo + hi) * 0.5;
        let aspect = if aspect.is_finite() && aspect > 0.0 {
            aspect
        } else {
            1.0
        };
        let from = DVec3::new(0.55, 0.45, 0.85).normalize();
        let (forward, right, up) = Self::new(from, DVec3::ZERO, Self::DEFAULT_FOV).basis();
        let tan_v = fill * (Self::DEFAULT_FOV * 0.5).to_radians().tan();
        let tan_h = tan_v * aspect;
        // Corner c (relative to the centre) at eye distance D: depth D + c.forward,
        // which must be at least |c.right| / tan_h and |c.up| / tan_v.
        let dist = points
            .iter()
            .map(|&corner| {
                let c = corner - centre;
                (c.dot(right).abs() / tan_h).max(c.dot(up).abs() / tan_v) - c.dot(forward)
            })
            .fold(0.0, f64::max);
        let dist = if dist.is_finite() && dist > 0.0 { dist } else { 1.0 };
        Self::new(centre + from * dist, centre, Self::DEFAULT_FOV)
    }

    /// The field of view used, in degrees: `fov_deg` strictly between 0
    /// and 180 (all a file may give: a telephoto view of a thousandth of a
    /// degree is as valid as a fisheye's 179.9), else the default.
    pub fn fov_used(&self) -> f64 {
        if self.fov_deg > 0.0 && self.fov_deg < 180.0 {
            self.fov_deg
        } else {
            Self::DEFAULT_FOV
        }
    }

    /// Orthonormal `(forward, right, up)`, the image's up the part of the
    /// camera's `up` across the view. Degenerate cameras never give NaN: with
    /// `eye == target` the camera looks along -z; looking along `up` (+y),
    /// the image's up is -z (looking down) or +z (looking up), so right stays
    /// +x; looking along any other `up` that is also along z, it is +x.
    /// A target however far from the eye sets the direction (the difference
    /// is scaled to its largest component before normalising, whose squares
    /// would overflow beyond about 1e154).
    pub fn basis(&self) -> (DVec3, DVec3, DVec3) {
        let mut d = self.target - self.eye;
        if !d.is_finite() {
            d = self.target * 0.5 - self.eye * 0.5;
        }
        let forward = (d / d.abs().max_element()).try_normalize().unwrap_or(DVec3::NEG_Z);
        let up = self.up.unwrap_or(DVec3::Y);
        let world_up = (up / up.abs().max_element()).try_normalize().unwrap_or(DVec3::Y);
        let mut right = forward.cross(world_up);
        if right.length() < 1e-9 {
            let up = match (forward.z.abs() < 0.9, forward.y < 0.0) {
                (true, true) => DVec3::NEG_Z,
                (true, false) => DVec3::Z,
                (false, _) => DVec3::X,
            };
            right = forward.cross(up);
        }
        let right = right.normalize();
        let up = right.cross(forward).normalize();
        (forward, right, up)
    }
}

/// A camera bound to an image size: turns image coordinates into rays.
#[derive(Clone, Copy, Debug)]
pub struct View {
    /// Ray origin.
    pub eye: DVec3,
    forward: DVec3,
    right: DVec3,
    up: DVec3,
    tan_half: f64,
    aspect: f64,
    width: f64,
    height: f64,
    /// Where this view's image starts in the whole image (a tile's corner).
    offset: (f64, f64),
}

impl View {
    /// Binds `camera` to a `width` x `height` image (both at least 1).
    pub fn new(camera: &Camera, width: u32, height: u32) -> Self {
        let camera = camera.pinhole();
        let (forward, right, up) = camera.basis();
        let (width, height) = (f64::from(width.max(1)), f64::from(height.max(1)));
        Self {
            eye: camera.eye,
            forward,
            right,
            up,
            tan_half: (camera.fov_used() * 0.5).to_radians().tan(),
            aspect: width / height,
            width,
            height,
            offset: (0.0, 0.0),
        }
    }

    /// The view of a part of this one's image whose pixel `(0, 0)` is this
    /// one's pixel `(x, y)`: its rays are this view's, bit for bit (the
    /// offset is a whole number, added where coordinates are still exact).
    pub fn part(self, x: u32, y: u32) -> Self {
        Self {
            offset: (f64::from(x), f64::from(y)),
            ..self
        }
    }

    /// Unit direction through image point `(sx, sy)`; pixel `(i, j)` spans
    /// `[i, i+1] x [j, j+1]`, y grows downwards. Points of the quadtree's
    /// samples (multiples of a half) are exact with a part's offset.
    pub fn dir(&self, sx: f64, sy: f64) -> DVec3 {
        self.dir_whole(sx + self.offset.0, sy + self.offset.1)
    }

    /// [`dir`](Self::dir) in the whole image's coordinates.
    fn dir_whole(&self, sx: f64, sy: f64) -> DVec3 {
        let u = (2.0 * sx / self.width - 1.0) * self.tan_half * self.aspect;
        let v = (1.0 - 2.0 * sy / self.height) * self.tan_half;
        (self.forward + self.right * u + self.up * v).normalize()
    }

    /// Unit direction through the centre of pixel `(px, py)`.
    pub fn pixel_dir(&self, px: u32, py: u32) -> DVec3 {
        self.sub_pixel_dir(px, py, 0.5, 0.5)
    }

    /// Unit direction through the point `(fx, fy)` (each in `[0, 1)`) of
    /// pixel `(px, py)`: the pixel is placed in the whole image first, so
    /// that a fraction that is no multiple of a half rounds as it would in
    /// a whole render.
    pub fn sub_pixel_dir(&self, px: u32, py: u32, fx: f64, fy: f64) -> DVec3 {
        let (x, y) = (f64::from(px) + self.offset.0, f64::from(py) + self.offset.1);
        self.dir_whole(x + fx, y + fy)
    }

    /// How far the point `p` lies in front of the eye, along the view axis.
    pub fn depth(&self, p: DVec3) -> f64 {
        (p - self.eye).dot(self.forward)
    }

    /// The whole image's coordinates of the point `p` (as [`dir`](Self::dir)
    /// takes them), or `None` when `p` is not in front of the eye.
    pub fn project(&self, p: DVec3) -> Option<(f64, f64)> {
        let d = p - self.eye;
        let depth = self.depth(p);
        if depth.is_nan() || depth <= 0.0 {
            return None;
        }
        let (u, v) = (d.dot(self.right) / depth, d.dot(self.up) / depth);
        let sx = (u / (self.tan_half * self.aspect) + 1.0) * 0.5 * self.width;
        let sy = (1.0 - v / self.tan_half) * 0.5 * self.height;
        Some((sx, sy))
    }

    /// The whole image's width and height in pixels.
    pub fn size(&self) -> (f64, f64) {
        (self.width, self.height)
    }

    /// Width of one pixel at unit distance on the axis (the footprint grows as `t` times this).
    pub fn pixel_angle(&self) -> f64 {
        2.0 * self.tan_half / self.height
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn finite(v: DVec3) -> bool {
        v.is_finite() && (v.length() - 1.0).abs() < 1e-12
    }

    #[test]
    fn basis_is_right_handed_and_finite_for_degenerate_cameras() {
        let cases = [
            Camera::new(DVec3::new(0.0, 0.0, 5.0), DVec3::ZERO, 35.0),
            Camera::new(DVec3::ONE, DVec3::ONE, 35.0),
            Camera::new(DVec3::new(0.0, 3.0, 0.0), DVec3::ZERO, 35.0),
            Camera::new(DVec3::new(0.0, -3.0, 0.0), DVec3::ZERO, 35.0),
            Camera::new(DVec3::new(1e-12, 3.0, 0.0), DVec3::ZERO, f64::NAN),
        ];
        for cam in cases {
            let (f, r, u) = cam.basis();
            assert!(finite(f) && finite(r) && finite(u), "{cam:?}");
            assert!(f.dot(r).abs() < 1e-9 && f.dot(u).abs() < 1e-9 && r.dot(u).abs() < 1e-9);
            assert!((r.cross(u) - (-f)).length() < 1e-9, "right x up must point back");
            let view = View::new(&cam, 64, 48);
            assert!(finite(view.dir(0.0, 0.0)) && finite(view.pixel_dir(63, 47)));
        }
        // Targets far beyond the eye (their squared distance overflows), and
        // at the ends of the float range, set the direction as a near one does.
        for (eye, target, forward) in [
            (DVec3::Z * 5.0, DVec3::Z * 1e300, DVec3::Z),
            (DVec3::Z * 5.0, DVec3::X * -1e300, DVec3::NEG_X),
            (DVec3::X * -f64::MAX, DVec3::X * f64::MAX, DVec3::X),
            (DVec3::ZERO, DVec3::Y * 1e-300, DVec3::Y),
        ] {
            let (f, r, u) = Camera::new(eye, target, 35.0).basis();
            assert!((f - forward).length() < 1e-12, "{eye} -> {target}: {f}");
            assert!(finite(r) && finite(u));
        }
        let (_, r, u) = cases[0].basis();
        assert!((r - DVec3::X).length() < 1e-12 && (u - DVec3::Y).length() < 1e-12);
        let (f, r, u) = cases[2].basis();
        assert!((f + DVec3::Y).length() < 1e-12 && (r - DVec3::X).length() < 1e-12);
        assert!((u + DVec3::Z).length() < 1e-12);
    }

    #[test]
    fn framing_keeps_every_box_corner_in_view() {
        let (lo, hi) = (DVec3::new(-2.0, -1.0, -3.0), DVec3::new(2.0, 1.0, 3.0));
        for aspect in [0.5, 1.0, 4.0 / 3.0, 2.5] {
            let cam = Camera::framing(lo, hi, aspect);
            let (f, r, u) = cam.basis();
            let t = (cam.fov_used() * 0.5).to_radians().tan();
            assert!(cam.eye.y > cam.target.y && cam.eye.z > cam.target.z && cam.eye.x > 0.0);
            for c in box_corners(lo, hi) {
                let v = c - cam.eye;
                let depth = v.dot(f);
                assert!(depth > 0.0);
                assert!((v.dot(r) / depth).abs() <= t * aspect);
                assert!((v.dot(u) / depth).abs() <= t);
            }
        }
    }

    #[test]
    fn pixel_directions_span_the_field_of_view() {
        let cam = Camera::new(DVec3::new(0.0, 0.0, 5.0), DVec3::ZERO, 90.0);
        let view = View::new(&cam, 100, 50);
        let top = view.dir(50.0, 0.0);
        assert!((top.y - top.z.abs()).abs() < 1e-12, "45 degrees up at the top edge");
        let right = view.dir(100.0, 25.0);
        assert!((right.x / -right.z - 2.0).abs() < 1e-12, "aspect 2 horizontally");
        assert!((view.pixel_angle() - 2.0 / 50.0).abs() < 1e-15);
        // Any view a file may give is honoured, however narrow or wide.
        for fov in [0.002, 179.9] {
            let view = View::new(&Camera::new(DVec3::new(0.0, 0.0, 5.0), DVec3::ZERO, fov), 100, 50);
            let tan_half = (0.5 * fov).to_radians().tan();
            assert!(
                (view.pixel_angle() / (2.0 * tan_half / 50.0) - 1.0).abs() < 1e-12,
                "{fov}"
            );
        }
    }
}
