//! Orbiting and zooming the camera around its target.

use crate::render::Camera;
use glam::DVec3;

/// Degrees one arrow-key press turns the camera.
pub const KEY_STEP_DEG: f64 = 10.0;
/// Degrees one pixel of mouse drag turns the camera.
pub const DRAG_DEG_PER_PIXEL: f64 = 0.4;
/// Distance factor of one zoom step (+ / - or one wheel notch).
pub const ZOOM_STEP: f64 = 1.15;
/// Highest elevation above (or below) the target's horizon, in degrees: the
/// camera never looks straight down, where its up vector would flip.
const MAX_PITCH_DEG: f64 = 89.0;

/// A camera as yaw and pitch around its target at a distance, in the frame
/// whose vertical is the camera's up (+y unless given).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Orbit {
    target: DVec3,
    /// The camera's given up, if any.
    up: Option<DVec3>,
    /// Turns +y onto the up direction: the orbit's frame.
    frame: glam::DQuat,
    /// Angle around the vertical from the frame's +z towards its +x, degrees.
    yaw: f64,
    /// Elevation above the target, degrees.
    pitch: f64,
    distance: f64,
    fov_deg: f64,
    /// An orthographic camera's half height at the starting distance (it
    /// scales with the distance, so that zooming works as for a pinhole).
    ortho: Option<f64>,
    start_distance: f64,
    /// Zoom limits, from the starting distance.
    min_distance: f64,
    max_distance: f64,
}

impl Orbit {
    /// The orbit that reproduces `camera`.
    pub fn new(camera: &Camera) -> Self {
        let vertical = camera.up.and_then(|u| u.try_normalize()).unwrap_or(DVec3::Y);
        let frame = glam::DQuat::from_rotation_arc(DVec3::Y, vertical);
        let offset = frame.inverse() * (camera.eye - camera.target);
        let distance = offset.length();
        let (distance, offset) = if distance.is_finite() && distance > 1e-9 {
            (distance, offset / distance)
        } else {
            (1.0, DVec3::Z)
        };
        Self {
            target: camera.target,
            up: camera.up,
            frame,
            yaw: offset.x.atan2(offset.z).to_degrees(),
            pitch: offset.y.clamp(-1.0, 1.0).asin().to_degrees(),
            distance,
            fov_deg: camera.fov_deg,
            ortho: camera.ortho,
            start_distance: distance,
            min_distance: distance * 1e-3,
            max_distance: distance * 1e3,
        }
    }

    /// Turns by `yaw` degrees around the vertical and `pitch` degrees up.
    pub fn turn(&mut self, yaw: f64, pitch: f64) {
        self.yaw = (self.yaw + yaw).rem_euclid(360.0);
        self.pitch = (self.pitch + pitch).clamp(-MAX_PITCH_DEG, MAX_PITCH_DEG);
    }

    /// Moves `steps` zoom steps closer (negative: farther).
    pub fn zoom(&mut self, steps: f64) {
        if !steps.is_finite() {
            return;
        }
        self.distance = (self.distance / ZOOM_STEP.powf(steps)).clamp(self.min_distance, self.max_distance);
    }

    /// The camera at this orbit position.
    pub fn camera(&self) -> Camera {
        let (yaw, pitch) = (self.yaw.to_radians(), self.pitch.to_radians());
        let dir = DVec3::new(pitch.cos() * yaw.sin(), pitch.sin(), pitch.cos() * yaw.cos());
        Camera::new(
            self.target + self.frame * dir * self.distance,
            self.target,
            self.fov_deg,
        )
        .with_up(self.up)
        .with_ortho(self.ortho.map(|h| h * self.distance / self.start_distance))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: DVec3, b: DVec3) -> bool {
        (a - b).length() < 1e-9
    }

    #[test]
    fn an_orbit_reproduces_its_camera() {
        let cam = Camera::new(DVec3::new(1.0, 2.0, 4.0), DVec3::new(0.5, 0.0, -1.0), 40.0);
        let o = Orbit::new(&cam);
        assert!(close(o.camera().eye, cam.eye) && close(o.camera().target, cam.target));
        assert_eq!(o.camera().fov_deg, 40.0);
        let degenerate = Orbit::new(&Camera::new(DVec3::ONE, DVec3::ONE, 35.0)).camera();
        assert!(degenerate.eye.is_finite() && degenerate.eye != degenerate.target);
    }

    #[test]
    fn turning_keeps_the_distance_and_stops_short_of_the_pole() {
        let cam = Camera::new(DVec3::new(0.0, 0.0, 5.0), DVec3::ZERO, 35.0);
        let mut o = Orbit::new(&cam);
        o.turn(90.0, 0.0);
        assert!(close(o.camera().eye, DVec3::new(5.0, 0.0, 0.0)));
        o.turn(-90.0, 500.0);
        let eye = o.camera().eye;
        assert!((eye.length() - 5.0).abs() < 1e-9 && eye.y < 5.0 && eye.z > 0.0);
        let (f, r, u) = o.camera().basis();
        assert!(f.is_finite() && r.is_finite() && u.is_finite());
    }

    #[test]
    fn an_orbit_turns_around_the_cameras_up() {
        let cam = Camera::new(DVec3::new(5.0, 0.0, 0.0), DVec3::ZERO, 35.0).with_up(Some(DVec3::Z));
        let mut o = Orbit::new(&cam);
        assert!(close(o.camera().eye, cam.eye) && o.camera().up == Some(DVec3::Z));
        // A quarter turn stays in the plane across z; a pitch leaves it, but
        // never reaches the pole, where up would lie along the view.
        o.turn(90.0, 0.0);
        let eye = o.camera().eye;
        assert!(eye.z.abs() < 1e-9 && (eye.length() - 5.0).abs() < 1e-9, "{eye}");
        o.turn(0.0, 500.0);
        let top = o.camera();
        assert!(top.eye.z > 4.9 && top.is_proper(), "{:?}", top.eye);
    }

    #[test]
    fn zoom_scales_the_distance_within_limits() {
        let mut o = Orbit::new(&Camera::new(DVec3::new(0.0, 0.0, 5.0), DVec3::ZERO, 35.0));
        o.zoom(1.0);
        assert!((o.camera().eye.z - 5.0 / ZOOM_STEP).abs() < 1e-9);
        o.zoom(-1.0);
        assert!((o.camera().eye.z - 5.0).abs() < 1e-9);
        o.zoom(1e6);
        assert!((o.camera().eye.z - 5e-3).abs() < 1e-9);
        o.zoom(f64::NAN);
        assert!(o.camera().eye.is_finite());
        // An orthographic view zooms by its half height, as the distance.
        let mut o = Orbit::new(&Camera::new(DVec3::new(0.0, 0.0, 5.0), DVec3::ZERO, 35.0).with_ortho(Some(2.0)));
        o.turn(30.0, 10.0);
        assert_eq!(o.camera().ortho, Some(2.0));
        o.zoom(2.0);
        let h = o.camera().ortho.unwrap();
        assert!((h - 2.0 / ZOOM_STEP / ZOOM_STEP).abs() < 1e-12, "{h}");
    }
}
