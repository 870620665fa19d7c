//! Writing results: colour PNG, 16-bit depth PNG and preview frames. Every file is
//! written atomically: to a temporary file in the same directory, then renamed.

use super::error::RenderError;
use super::frame::Frame;
use image::codecs::png::PngEncoder;
use image::{ExtendedColorType, ImageEncoder, RgbImage};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// Distinguishes temporary files of concurrent writes within this process.
static TEMP_COUNTER: AtomicU64 = AtomicU64::new(0);

fn io_error(path: &Path) -> impl FnOnce(std::io::Error) -> RenderError + '_ {
    move |source| RenderError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Writes `path` through a temporary sibling file and a rename, so readers never
/// see a partial file; the temporary file is removed on failure.
fn write_atomic(
    path: &Path,
    write: impl FnOnce(&mut BufWriter<File>) -> Result<(), RenderError>,
) -> Result<(), RenderError> {
    let name = path.file_name().ok_or_else(|| RenderError::Io {
        path: path.to_path_buf(),
        source: std::io::Error::new(std::io::ErrorKind::InvalidInput, "not a file name"),
    })?;
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let tmp = dir.join(format!(
        ".{}.tmp-{}-{}",
        name.to_string_lossy(),
        std::process::id(),
        TEMP_COUNTER.fetch_add(1, Ordering::Relaxed)
    ));
    let result = (|| {
        let mut out = BufWriter::new(File::create(&tmp).map_err(io_error(&tmp))?);
        write(&mut out)?;
        let file = out.into_inner().map_err(|e| io_error(&tmp)(e.into_error()))?;
        file.sync_all().map_err(io_error(&tmp))?;
        std::fs::rename(&tmp, path).map_err(io_error(path))
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

fn encode(
    path: &Path,
    out: &mut BufWriter<File>,
    bytes: &[u8],
    (width, height): (u32, u32),
    color: ExtendedColorType,
) -> Result<(), RenderError> {
    PngEncoder::new(out.by_ref())
        .write_image(bytes, width, height, color)
        .map_err(|e| RenderError::Encode {
            path: path.to_path_buf(),
            message: e.to_string(),
        })
}

/// Writes an 8-bit sRGB PNG.
pub fn write_png(path: &Path, image: &RgbImage) -> Result<(), RenderError> {
    write_atomic(path, |out| {
        encode(path, out, image.as_raw(), image.dimensions(), ExtendedColorType::Rgb8)
    })
}

/// Maps depths to 16-bit grey: misses (non-finite) are 0; hits map linearly from
/// the nearest (65535, bright) to the farthest (1). If all hits are at one depth
/// they are 65535.
pub fn depth_to_gray16(depth: &[f64]) -> Vec<u16> {
    let (near, far) = depth
        .iter()
        .filter(|t| t.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &t| {
            (lo.min(t), hi.max(t))
        });
    depth
        .iter()
        .map(|&t| match t.is_finite() {
            false => 0,
            true if far > near => (1.0 + (far - t) / (far - near) * 65534.0).round() as u16,
            true => u16::MAX,
        })
        .collect()
}

/// Writes per-pixel depths (row-major, `width x height`) as a 16-bit grayscale PNG
/// with the mapping of [`depth_to_gray16`].
pub fn write_depth_png(path: &Path, depth: &[f64], width: u32, height: u32) -> Result<(), RenderError> {
    if depth.len() as u64 != u64::from(width) * u64::from(height) {
        return Err(RenderError::BadOption(format!(
            "{} depths for a {width}x{height} image",
            depth.len()
        )));
    }
    let bytes: Vec<u8> = depth_to_gray16(depth).into_iter().flat_map(u16::to_ne_bytes).collect();
    write_atomic(path, |out| {
        encode(path, out, &bytes, (width, height), ExtendedColorType::L16)
    })
}

/// Writes a preview frame as `dir/frame_NNNNN.png` (NNNNN = its pass) and returns the path.
pub fn write_frame(dir: &Path, frame: &Frame) -> Result<PathBuf, RenderError> {
    let path = dir.join(format!("frame_{:05}.png", frame.pass));
    write_png(&path, &frame.image)?;
    Ok(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp_dir(tag: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("imp-output-{tag}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn depth_mapping_is_near_bright() {
        let inf = f64::INFINITY;
        assert_eq!(depth_to_gray16(&[2.0, 4.0, inf, 3.0]), vec![65535, 1, 0, 32768]);
        assert_eq!(depth_to_gray16(&[5.0, inf]), vec![65535, 0]);
        assert_eq!(depth_to_gray16(&[inf]), vec![0]);
    }

    #[test]
    fn png_and_depth_round_trip_without_temp_files() {
        let dir = temp_dir("roundtrip");
        let mut img = RgbImage::new(3, 2);
        img.put_pixel(1, 1, image::Rgb([10, 200, 30]));
        write_png(&dir.join("c.png"), &img).unwrap();
        let back = image::open(dir.join("c.png")).unwrap().to_rgb8();
        assert_eq!(back, img);

        let depth = [1.0, 2.0, f64::INFINITY, 3.0, 1.5, 2.5];
        write_depth_png(&dir.join("d.png"), &depth, 3, 2).unwrap();
        let back = image::open(dir.join("d.png")).unwrap().to_luma16();
        assert_eq!(back.as_raw(), &depth_to_gray16(&depth));
        assert!(back.get_pixel(0, 0)[0] > back.get_pixel(1, 0)[0]);

        let frame = Frame {
            image: img,
            pass: 7,
            complete: false,
            elapsed_s: 0.0,
        };
        assert_eq!(write_frame(&dir, &frame).unwrap(), dir.join("frame_00007.png"));
        let mut names: Vec<String> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        assert_eq!(names, ["c.png", "d.png", "frame_00007.png"]);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn write_errors_are_reported_not_panics() {
        let img = RgbImage::new(2, 2);
        let missing = std::env::temp_dir().join("imp-no-such-dir-xyz/a/b.png");
        assert!(matches!(write_png(&missing, &img), Err(RenderError::Io { .. })));
        assert!(matches!(
            write_depth_png(Path::new("x.png"), &[1.0], 2, 2),
            Err(RenderError::BadOption(_))
        ));
    }
}
