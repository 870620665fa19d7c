//! Draws a binary STL written by `imp mesh` to a PNG, from the camera,
//! lights and colours of the `.imp` file it came from: flat-shaded
//! triangles with their edges drawn dark, by a z-buffer. It makes the
//! README's picture of an exported mesh beside imp's render of the file
//! (a binary of the peer crate, which has imp, glam and image already):
//!
//! ```text
//! imp mesh examples/csg.imp -o csg.stl --resolution 64
//! cargo run --release --manifest-path benches/peer/Cargo.toml --bin mesh_png -- \
//!     examples/csg.imp csg.stl docs/gallery/csg_mesh.png 480x360
//! ```

use glam::DVec3;
use imp::render::scene_of;

/// The triangles of a binary STL.
fn read_stl(path: &str) -> Result<Vec<[DVec3; 3]>, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("{path}: {e}"))?;
    let n = bytes
        .get(80..84)
        .map(|b| u32::from_le_bytes(b.try_into().unwrap()) as usize)
        .ok_or("not a binary STL")?;
    if bytes.len() < 84 + 50 * n {
        return Err(format!("{path}: shorter than its {n} triangles"));
    }
    let f = |o: usize| f64::from(f32::from_le_bytes(bytes[o..o + 4].try_into().unwrap()));
    Ok((0..n)
        .map(|t| {
            let at = 84 + 50 * t + 12;
            std::array::from_fn(|k| DVec3::new(f(at + 12 * k), f(at + 12 * k + 4), f(at + 12 * k + 8)))
        })
        .collect())
}

fn main() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [imp_file, stl, png] = &args[..3.min(args.len())] else {
        return Err("usage: mesh_png FILE.imp MESH.stl OUT.png [WxH]".into());
    };
    let (w, h) = args.get(3).map_or(Ok((640, 480)), |s| {
        let (a, b) = s.split_once('x').ok_or("size is WxH")?;
        Ok::<_, String>((
            a.parse().map_err(|_| "size is WxH")?,
            b.parse().map_err(|_| "size is WxH")?,
        ))
    })?;
    let text = std::fs::read_to_string(imp_file).map_err(|e| format!("{imp_file}: {e}"))?;
    let surface = imp::compile::compile_source(&text).map_err(|e| format!("{imp_file}: {e:?}"))?;
    let scene = scene_of(&surface, w, h);
    let cam = scene.camera;
    let (forward, right, up) = cam.basis();
    let tan_half = (cam.fov_used() * 0.5).to_radians().tan();
    let (wf, hf) = (f64::from(w), f64::from(h));
    // Image coordinates (pixels) and depth along the view.
    let project = |p: DVec3| {
        let d = p - cam.eye;
        let z = d.dot(forward);
        let u = d.dot(right) / (z * tan_half * wf / hf);
        let v = d.dot(up) / (z * tan_half);
        DVec3::new((u + 1.0) * 0.5 * wf, (1.0 - v) * 0.5 * hf, z)
    };
    let lights: Vec<(DVec3, f64)> = match scene.lights.is_empty() {
        true => vec![(cam.eye + up * 2.0, 1.0)],
        false => scene.lights.iter().map(|l| (l.position, l.intensity)).collect(),
    };
    let background = scene.background.to_array().map(|c| (c * 255.0) as u8);
    let mut image = image::RgbImage::from_pixel(w, h, image::Rgb(background));
    let mut depth = vec![f64::INFINITY; (w * h) as usize];
    for tri in read_stl(stl)? {
        let n = (tri[1] - tri[0]).cross(tri[2] - tri[0]).normalize_or_zero();
        let centre = (tri[0] + tri[1] + tri[2]) / 3.0;
        let light: f64 = lights
            .iter()
            .map(|(p, i)| i * n.dot((*p - centre).normalize()).max(0.0))
            .sum();
        let shade = (0.12 + light).min(1.0);
        let s = tri.map(project);
        if s.iter().any(|p| p.z <= 0.0) {
            continue;
        }
        let area = (s[1].x - s[0].x) * (s[2].y - s[0].y) - (s[2].x - s[0].x) * (s[1].y - s[0].y);
        if area.abs() < 1e-12 {
            continue;
        }
        let x0 = s.iter().map(|p| p.x).fold(f64::INFINITY, f64::min).floor().max(0.0) as u32;
        let x1 = s
            .iter()
            .map(|p| p.x)
            .fold(f64::NEG_INFINITY, f64::max)
            .ceil()
            .min(wf - 1.0) as u32;
        let y0 = s.iter().map(|p| p.y).fold(f64::INFINITY, f64::min).floor().max(0.0) as u32;
        let y1 = s
            .iter()
            .map(|p| p.y)
            .fold(f64::NEG_INFINITY, f64::max)
            .ceil()
            .min(hf - 1.0) as u32;
        for y in y0..=y1 {
            for x in x0..=x1 {
                let (px, py) = (f64::from(x) + 0.5, f64::from(y) + 0.5);
                let b: [f64; 3] = std::array::from_fn(|k| {
                    let (a, c) = (s[(k + 1) % 3], s[(k + 2) % 3]);
                    ((c.x - a.x) * (py - a.y) - (px - a.x) * (c.y - a.y)) / area
                });
                if b.iter().any(|&t| t < 0.0) {
                    continue;
                }
                let z = b[0] * s[0].z + b[1] * s[1].z + b[2] * s[2].z;
                let at = (y * w + x) as usize;
                if z >= depth[at] {
                    continue;
                }
                depth[at] = z;
                // Within about a pixel of an edge: drawn darker, so the triangles show.
                let edge = (0..3).any(|k| {
                    let (a, c) = (s[(k + 1) % 3], s[(k + 2) % 3]);
                    b[k] * area.abs() / (c - a).truncate().length() < 0.6
                });
                let tone = if edge { 0.55 } else { 1.0 } * shade;
                let rgb = (scene.color * tone)
                    .to_array()
                    .map(|c| (c.clamp(0.0, 1.0) * 255.0) as u8);
                image.put_pixel(x, y, image::Rgb(rgb));
            }
        }
    }
    image.save(png).map_err(|e| format!("{png}: {e}"))
}
