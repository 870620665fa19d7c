//! Scene settings besides the surface: camera, lights, colours.

use crate::render::error::RenderError;
use crate::render::setup::camera::Camera;
use glam::DVec3;

/// A point light (no fall-off).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Light {
    /// Position in world space.
    pub position: DVec3,
    /// Intensity multiplier (about 1 for a key light).
    pub intensity: f64,
}

/// Camera, lights and colours. Colours are sRGB (display) values in 0..=1; the
/// surface colour is converted to linear light for shading.
#[derive(Clone, Debug, PartialEq)]
pub struct Scene {
    /// The camera.
    pub camera: Camera,
    /// Lights; empty means the default key and fill lights ([`Scene::default_lights`]).
    pub lights: Vec<Light>,
    /// Surface colour (sRGB): the front's, where f grows toward the eye.
    pub color: DVec3,
    /// The back's colour (sRGB), where f falls toward the eye (the inside,
    /// seen through an opening); the front's if `None`.
    pub back_color: Option<DVec3>,
    /// Colours that vary over the surface, replacing `color` and
    /// `back_color` where given.
    pub color_field: Option<ColorField>,
    /// Strength of the (white) highlight, 0 (matte) to 1.
    pub specular: f64,
    /// Background colour (sRGB), used for pixels that miss the surface.
    pub background: DVec3,
}

/// How the surface looks at a point: its colour and highlight.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Finish {
    /// sRGB colour, each channel 0 to 1.
    pub color: DVec3,
    /// Strength of the highlight, 0 (matte) to 1.
    pub specular: f64,
}

/// Colours as a function of the point: `(points, fronts, out)` sets
/// `out[k]` to the finish at `points[k]`, on its front if `fronts[k]`, else
/// on its back. `out` comes filled with the scene's constant colours and
/// highlight, for what the function leaves as it is.
pub type ColorFn = dyn Fn(&[DVec3], &[bool], &mut [Finish]) + Send + Sync;

/// A [`ColorFn`] to share; equal only to itself.
#[derive(Clone)]
pub struct ColorField(pub std::sync::Arc<ColorFn>);

impl std::fmt::Debug for ColorField {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("ColorField")
    }
}

impl PartialEq for ColorField {
    fn eq(&self, other: &Self) -> bool {
        std::sync::Arc::ptr_eq(&self.0, &other.0)
    }
}

impl Scene {
    /// A warm light grey.
    pub const DEFAULT_COLOR: DVec3 = DVec3::new(0.78, 0.76, 0.72);
    /// Dark grey.
    pub const DEFAULT_BACKGROUND: DVec3 = DVec3::new(0.1, 0.1, 0.11);
    /// A soft highlight.
    pub const DEFAULT_SPECULAR: f64 = 0.25;

    /// A scene with `camera`, default lights and default colours.
    pub fn new(camera: Camera) -> Self {
        Self {
            camera,
            lights: Vec::new(),
            color: Self::DEFAULT_COLOR,
            back_color: None,
            color_field: None,
            specular: Self::DEFAULT_SPECULAR,
            background: Self::DEFAULT_BACKGROUND,
        }
    }

    /// A scene whose camera is [`Camera::framing`] of the box for a `width` x `height` image.
    pub fn framing(lo: DVec3, hi: DVec3, width: u32, height: u32) -> Self {
        let aspect = f64::from(width.max(1)) / f64::from(height.max(1));
        Self::new(Camera::framing(lo, hi, aspect))
    }

    /// The lights used for rendering: `lights`, or the defaults when it is empty.
    pub fn effective_lights(&self, lo: DVec3, hi: DVec3) -> Vec<Light> {
        if self.lights.is_empty() {
            Self::default_lights(&self.camera, lo, hi)
        } else {
            self.lights.clone()
        }
    }

    /// The scene turned `degrees` about the camera's up (+y unless given)
    /// through the camera's target, as on a turntable seen from a still camera: the
    /// camera and the lights go round the surface together.
    pub fn turned(&self, degrees: f64) -> Scene {
        let centre = self.camera.target;
        // About the camera's up: a turntable spins the way the image stands.
        let turn = match self.camera.up.and_then(|u| u.try_normalize()) {
            Some(axis) => glam::DQuat::from_axis_angle(axis, degrees.to_radians()),
            None => glam::DQuat::from_rotation_y(degrees.to_radians()),
        };
        let around = |p: DVec3| centre + turn * (p - centre);
        let mut scene = self.clone();
        scene.camera.eye = around(self.camera.eye);
        for light in &mut scene.lights {
            light.position = around(light.position);
        }
        scene
    }

    /// A key light above-right of the viewer (intensity 0.9) and a dimmer fill
    /// light from the left (0.3), both well outside the box and on the camera's side.
    pub fn default_lights(camera: &Camera, lo: DVec3, hi: DVec3) -> Vec<Light> {
        let (forward, right, up) = camera.basis();
        let centre = (lo + hi) * 0.5;
        let reach = 3.0 * (lo.distance(hi) + camera.eye.distance(centre)).max(1.0);
        let at = |r: f64, u: f64, b: f64| centre + (right * r + up * u - forward * b).normalize() * reach;
        vec![
            Light {
                position: at(0.6, 0.8, 0.6),
                intensity: 0.9,
            },
            Light {
                position: at(-0.8, 0.15, 0.5),
                intensity: 0.3,
            },
        ]
    }

    /// Checks that every setting is finite.
    pub fn validate(&self) -> Result<(), RenderError> {
        let bad = |what: &str| Err(RenderError::BadScene(format!("{what} is not finite")));
        if !self.camera.eye.is_finite() {
            return bad("camera eye");
        }
        if !self.camera.target.is_finite() {
            return bad("camera target");
        }
        if !self.camera.fov_deg.is_finite() {
            return bad("camera fov");
        }
        if !self.camera.up.unwrap_or(DVec3::Y).is_finite() {
            return bad("camera up");
        }
        if self.camera.ortho.is_some_and(|h| !(h > 0.0 && h.is_finite())) {
            return Err(RenderError::BadScene(
                "the orthographic half height must be finite and positive".into(),
            ));
        }
        if !self.camera.is_proper() {
            return Err(RenderError::BadScene(
                "the camera looks nowhere: its eye is its target, or its up direction lies along the view".into(),
            ));
        }
        if !self.color.is_finite() || !self.back_color.unwrap_or(self.color).is_finite() {
            return bad("surface colour");
        }
        if !(0.0..=1.0).contains(&self.specular) {
            return Err(RenderError::BadScene(
                "the highlight's strength must be between 0 and 1".into(),
            ));
        }
        if !self.background.is_finite() {
            return bad("background colour");
        }
        if self
            .lights
            .iter()
            .any(|l| !l.position.is_finite() || !l.intensity.is_finite())
        {
            return bad("a light");
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_lights_are_in_front_and_above() {
        let (lo, hi) = (DVec3::splat(-1.0), DVec3::splat(1.0));
        let scene = Scene::framing(lo, hi, 64, 48);
        let lights = scene.effective_lights(lo, hi);
        assert_eq!(lights.len(), 2);
        let (f, r, _) = scene.camera.basis();
        assert!(lights[0].position.dot(r) > 0.0 && lights[0].position.y > 1.0);
        assert!(lights[1].position.dot(r) < 0.0);
        assert!(lights.iter().all(|l| l.position.dot(f) < 0.0));
        let mut custom = scene.clone();
        custom.lights = vec![Light {
            position: DVec3::Y * 9.0,
            intensity: 1.0,
        }];
        assert_eq!(custom.effective_lights(lo, hi).len(), 1);
    }

    #[test]
    fn non_finite_settings_are_rejected() {
        let mut scene = Scene::new(Camera::new(DVec3::Z * 5.0, DVec3::ZERO, 35.0));
        assert!(scene.validate().is_ok());
        scene.camera.eye.x = f64::NAN;
        assert!(matches!(scene.validate(), Err(RenderError::BadScene(_))));
    }
}
