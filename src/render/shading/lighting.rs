//! Lambert + Blinn-Phong shading in linear light, sRGB encoding.

use crate::render::setup::scene::{ColorField, Finish, Light, Scene};
use glam::DVec3;

/// Ambient light from the sky (along the camera's up) and from the ground
/// (against it), as fractions of the surface colour: a normal's share of
/// each follows its angle to up, so that what no light reaches keeps its
/// form instead of turning flat.
const SKY: f64 = 0.12;
const GROUND: f64 = 0.03;
/// The share of the lights' direct light that occlusion dims as it dims
/// the ambient light: what a crease hides is also light the surface
/// around it would have scattered there, and with an ambient light a
/// tenth of the key light's, occlusion of the ambient alone barely shows.
const OCCLUDED_DIRECT: f64 = 0.5;
/// Blinn-Phong exponent.
const SHININESS: i32 = 48;

/// A surface point to shade.
#[derive(Clone, Copy, Debug)]
pub(crate) struct ShadePoint {
    /// Position.
    pub p: DVec3,
    /// Direction of the viewing ray (unit, from the eye).
    pub dir: DVec3,
    /// Pixel footprint at `p` (offset scale for shadow rays).
    pub w: f64,
    /// Unit normal facing the viewer.
    pub n: DVec3,
    /// The surface's colour and highlight there.
    pub material: Material,
    /// Whether it is the front (f grows toward the eye there).
    pub front: bool,
    /// |grad f| there, or NaN where not known.
    pub slope: f64,
}

/// A colour in linear light and the strength of the (white) highlight.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Material {
    /// Colour, linear light.
    pub albedo: DVec3,
    /// Highlight, 0 to 1.
    pub specular: f64,
}

/// The shading normal: the normalized gradient turned toward the viewer, or the
/// reversed view direction when the gradient is zero or not finite.
pub(crate) fn facing_normal(grad: DVec3, dir: DVec3) -> DVec3 {
    match grad.try_normalize() {
        Some(n) if n.dot(dir) > 0.0 => -n,
        Some(n) => n,
        None => -dir,
    }
}

/// Whether a hit whose gradient is `grad`, seen along `dir`, is on the
/// surface's front: f grows toward the eye there (the outside, for a
/// field negative inside). A zero or undefined gradient counts as front.
pub(crate) fn is_front(grad: DVec3, dir: DVec3) -> bool {
    grad.dot(dir).is_nan() || grad.dot(dir) <= 0.0
}

/// sRGB (display) component to linear light.
pub(crate) fn srgb_to_linear(c: f64) -> f64 {
    let c = c.clamp(0.0, 1.0);
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// Linear light to an 8-bit sRGB component, by the formula.
fn srgb8_formula(c: f64) -> u8 {
    let c = if c.is_finite() { c.clamp(0.0, 1.0) } else { 0.0 };
    let s = if c <= 0.003_130_8 {
        12.92 * c
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    };
    (s * 255.0).round() as u8
}

/// For each code `v` in 1..=255, the least linear value the formula encodes
/// as `v` or above: found once by bisection over the bits of non-negative
/// floats (whose order is their values').
fn srgb8_thresholds() -> &'static [f64; 255] {
    static T: std::sync::OnceLock<[f64; 255]> = std::sync::OnceLock::new();
    T.get_or_init(|| {
        std::array::from_fn(|i| {
            let v = i as u8 + 1;
            let (mut lo, mut hi) = (0u64, 1.0f64.to_bits());
            while lo < hi {
                let mid = lo + (hi - lo) / 2;
                if srgb8_formula(f64::from_bits(mid)) >= v {
                    hi = mid;
                } else {
                    lo = mid + 1;
                }
            }
            f64::from_bits(lo)
        })
    })
}

/// Linear light to an 8-bit sRGB component: the formula's code, found by a
/// binary search of its thresholds instead of a `powf` per component (the
/// final image's encoding was a tenth of a small render's time).
fn linear_to_srgb8(c: f64) -> u8 {
    let c = if c.is_finite() { c } else { 0.0 };
    srgb8_thresholds().partition_point(|&t| t <= c) as u8
}

/// Linear RGB to 8-bit sRGB.
pub(crate) fn srgb8(c: DVec3) -> [u8; 3] {
    [linear_to_srgb8(c.x), linear_to_srgb8(c.y), linear_to_srgb8(c.z)]
}

/// Lights and colours, ready for shading.
#[derive(Clone, Debug)]
pub(crate) struct Lighting {
    lights: Vec<Light>,
    /// The front's and the back's finishes (sRGB), what a colour field
    /// starts from.
    front: Finish,
    back: Finish,
    /// The same as materials (linear light), converted once.
    front_material: Material,
    back_material: Material,
    field: Option<ColorField>,
    background: DVec3,
    /// Where the sky is: the camera's up.
    up: DVec3,
}

/// A finish as a material: its colour in linear light, its highlight in
/// [0, 1] (0 where not finite).
fn material(f: Finish) -> Material {
    Material {
        albedo: linear(f.color),
        specular: if f.specular.is_finite() {
            f.specular.clamp(0.0, 1.0)
        } else {
            0.0
        },
    }
}

/// sRGB (display) colour to linear light; a channel that is not finite is 0.
fn linear(c: DVec3) -> DVec3 {
    let channel = |v: f64| if v.is_finite() { srgb_to_linear(v) } else { 0.0 };
    DVec3::new(channel(c.x), channel(c.y), channel(c.z))
}

impl Lighting {
    /// From the scene (default lights when it has none) for the box `lo..hi`.
    pub fn new(scene: &Scene, lo: DVec3, hi: DVec3) -> Self {
        let front = Finish {
            color: scene.color,
            specular: scene.specular,
        };
        let back = Finish {
            color: scene.back_color.unwrap_or(scene.color),
            specular: scene.specular,
        };
        Self {
            lights: scene.effective_lights(lo, hi),
            front,
            back,
            front_material: material(front),
            back_material: material(back),
            field: scene.color_field.clone(),
            background: linear(scene.background),
            up: scene.camera.up.and_then(|u| u.try_normalize()).unwrap_or(DVec3::Y),
        }
    }

    /// The surface's materials at `points`, each on its front if
    /// `fronts[k]` (where f grows toward the eye), else on its back.
    pub fn materials(&self, points: &[DVec3], fronts: &[bool]) -> Vec<Material> {
        let Some(field) = &self.field else {
            let side = |front: bool| if front { self.front_material } else { self.back_material };
            return fronts.iter().map(|&f| side(f)).collect();
        };
        let side = |front: bool| if front { self.front } else { self.back };
        let mut out: Vec<Finish> = fronts.iter().map(|&f| side(f)).collect();
        (field.0)(points, fronts, &mut out);
        out.into_iter().map(material).collect()
    }

    /// The material at one point, as [`Self::materials`].
    pub fn material_at(&self, p: DVec3, front: bool) -> Material {
        self.materials(&[p], &[front])[0]
    }

    /// The lights.
    pub fn lights(&self) -> &[Light] {
        &self.lights
    }

    /// Background in linear light.
    pub fn background(&self) -> DVec3 {
        self.background
    }

    /// Unit direction from `p` to light `i` and whether the surface faces it.
    pub fn toward(&self, i: usize, pt: &ShadePoint) -> (DVec3, bool) {
        let l = (self.lights[i].position - pt.p).normalize_or_zero();
        (l, pt.n.dot(l) > 0.0)
    }

    /// Linear colour at `pt`; `visible(i)` in 0..=1 scales light `i`
    /// (shadows), and `open` in 0..=1 the ambient light (occlusion).
    pub fn shade(&self, pt: &ShadePoint, open: f64, visible: impl Fn(usize) -> f64) -> DVec3 {
        let view = -pt.dir;
        let (mut diffuse, mut specular) = (0.0, 0.0);
        for (i, light) in self.lights.iter().enumerate() {
            let l = (light.position - pt.p).normalize_or_zero();
            let ndl = pt.n.dot(l);
            if ndl <= 0.0 {
                continue;
            }
            let k = light.intensity * visible(i);
            diffuse += k * ndl;
            let h = (l + view).normalize_or_zero();
            specular += k * pt.n.dot(h).max(0.0).powi(SHININESS);
        }
        let sky = 0.5 + 0.5 * pt.n.dot(self.up);
        let ambient = (GROUND + (SKY - GROUND) * sky) * open;
        let diffuse = diffuse * (1.0 - OCCLUDED_DIRECT * (1.0 - open));
        pt.material.albedo * (ambient + diffuse) + DVec3::splat(pt.material.specular * specular)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::setup::camera::Camera;

    #[test]
    fn srgb_round_trip_and_gamma() {
        for v in [0u8, 1, 10, 50, 128, 200, 255] {
            let lin = srgb_to_linear(f64::from(v) / 255.0);
            assert_eq!(linear_to_srgb8(lin), v);
        }
        assert_eq!(linear_to_srgb8(0.5), 188, "linear 0.5 is sRGB 188, not 128");
        assert_eq!(srgb8(DVec3::new(f64::NAN, 2.0, -1.0)), [0, 255, 0]);
    }

    #[test]
    fn encoding_by_thresholds_is_the_formula() {
        let mut x = 0x9e37_79b9_7f4a_7c15u64;
        for i in 0..200_000 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let c = match i % 4 {
                0 => (x >> 11) as f64 / (1u64 << 53) as f64,
                1 => ((x >> 11) as f64 / (1u64 << 53) as f64).powi(4),
                2 => f64::from_bits(x),
                _ => srgb8_thresholds()[(x % 255) as usize] * (1.0 + ((x >> 40) as f64 - 8e6) * 1e-22),
            };
            assert_eq!(linear_to_srgb8(c), srgb8_formula(c), "{c:e}");
        }
        for t in srgb8_thresholds() {
            for c in [*t, t.next_down(), t.next_up()] {
                assert_eq!(linear_to_srgb8(c), srgb8_formula(c), "{c:e}");
            }
        }
    }

    #[test]
    fn normals_face_the_viewer_and_fall_back() {
        let dir = DVec3::NEG_Z;
        assert_eq!(facing_normal(DVec3::new(0.0, 0.0, 2.0), dir), DVec3::Z);
        assert_eq!(facing_normal(DVec3::new(0.0, 0.0, -2.0), dir), DVec3::Z);
        assert_eq!(facing_normal(DVec3::ZERO, dir), DVec3::Z);
        assert_eq!(facing_normal(DVec3::splat(f64::NAN), dir), DVec3::Z);
    }

    #[test]
    fn lit_side_is_brighter_and_shadow_darkens() {
        let mut scene = Scene::new(Camera::new(DVec3::Z * 5.0, DVec3::ZERO, 35.0));
        scene.lights = vec![Light {
            position: DVec3::new(0.0, 10.0, 0.0),
            intensity: 1.0,
        }];
        let lighting = Lighting::new(&scene, DVec3::splat(-1.0), DVec3::splat(1.0));
        let pt = |n: DVec3| ShadePoint {
            p: DVec3::ZERO,
            dir: DVec3::NEG_Z,
            w: 0.01,
            n,
            material: lighting.material_at(DVec3::ZERO, true),
            front: true,
            slope: 1.0,
        };
        let top = lighting.shade(&pt(DVec3::new(0.0, 1.0, 1.0).normalize()), 1.0, |_| 1.0);
        let bottom = lighting.shade(&pt(DVec3::new(0.0, -1.0, 1.0).normalize()), 1.0, |_| 1.0);
        let shadowed = lighting.shade(&pt(DVec3::new(0.0, 1.0, 1.0).normalize()), 1.0, |_| 0.0);
        assert!(top.x > bottom.x && top.x > shadowed.x);
        // Unlit, a face keeps its form: more sky above than below.
        assert!(shadowed.x > bottom.x && bottom.x > 0.0, "{shadowed} {bottom}");
        let up = lighting.shade(&pt(DVec3::Y), 1.0, |_| 0.0);
        let down = lighting.shade(&pt(DVec3::NEG_Y), 1.0, |_| 0.0);
        let albedo = lighting.material_at(DVec3::ZERO, true).albedo;
        assert!((up - albedo * SKY).length() < 1e-12 && (down - albedo * GROUND).length() < 1e-12);
        // Occlusion scales the ambient light, and half the direct light;
        // partial shadow the lights.
        let closed = lighting.shade(&pt(DVec3::Y), 0.25, |_| 0.0);
        assert!((closed - albedo * SKY * 0.25).length() < 1e-12);
        let n = DVec3::new(0.0, 1.0, 1.0).normalize();
        let (open, hidden) = (
            lighting.shade(&pt(n), 1.0, |_| 1.0),
            lighting.shade(&pt(n), 0.0, |_| 1.0),
        );
        assert!(hidden.x < open.x && hidden.x > 0.4 * open.x, "{hidden} {open}");
        let half = lighting.shade(&pt(DVec3::new(0.0, 1.0, 1.0).normalize()), 1.0, |_| 0.5);
        assert!(shadowed.x < half.x && half.x < top.x, "{shadowed} {half} {top}");
    }
}
