//! Writing results: colour PNG, 16-bit depth PNG, text and preview frames.
//! Every file is written atomically: to a temporary file in the same
//! directory, then renamed; a command writing several stages them all first.
//! The path `-` is standard output.

use crate::render::error::RenderError;
use crate::render::frame::Frame;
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

/// A file written in full to a temporary sibling of its path, waiting to
/// replace it: [`commit`](Self::commit) renames it into place, so readers
/// never see a partial file; dropped uncommitted, it is removed. Staging
/// every output of a command before committing any lets a failure leave
/// all of them as they were.
///
/// A path that is a symbolic link stages next to the file it names, which
/// the link keeps naming. A path that is not a regular file (`/dev/null`, a
/// FIFO, a terminal) cannot be replaced: its bytes are held in memory and
/// written into it on commit, whose errors (`/dev/full`) are reported. So
/// are the bytes for the path `-`, written to standard output on commit.
#[must_use = "a staged file is removed unless committed"]
pub struct Staged {
    path: PathBuf,
    how: Pending,
}

/// Where a staged file's bytes wait.
enum Pending {
    /// In a temporary file beside the target, to be renamed over it.
    Temp { tmp: PathBuf, committed: bool },
    /// In memory, to be written into a target that is not a regular file.
    Direct(Vec<u8>),
    /// In memory, to be written to standard output (the path `-`).
    Stdout(Vec<u8>),
}

/// Whether `path` names standard output (`-`).
pub fn is_stdout(path: &Path) -> bool {
    path == Path::new("-")
}

impl Staged {
    /// Renames the file into place (or writes it into a special file).
    pub fn commit(mut self) -> Result<(), RenderError> {
        match &mut self.how {
            Pending::Temp { tmp, committed } => {
                std::fs::rename(&*tmp, &self.path).map_err(io_error(&self.path))?;
                *committed = true;
            }
            Pending::Direct(bytes) => {
                let mut out = std::fs::OpenOptions::new()
                    .write(true)
                    .open(&self.path)
                    .map_err(io_error(&self.path))?;
                out.write_all(bytes)
                    .and_then(|()| out.flush())
                    .map_err(io_error(&self.path))?;
            }
            Pending::Stdout(bytes) => {
                let mut out = std::io::stdout().lock();
                out.write_all(bytes)
                    .and_then(|()| out.flush())
                    .map_err(io_error(Path::new("standard output")))?;
            }
        }
        Ok(())
    }
}

impl Drop for Staged {
    fn drop(&mut self) {
        if let Pending::Temp { tmp, committed: false } = &self.how {
            let _ = std::fs::remove_file(tmp);
        }
    }
}

/// The file `path` names: itself, or what its chain of symbolic links
/// leads to (which need not exist yet).
fn resolve_links(path: &Path) -> PathBuf {
    let mut p = path.to_path_buf();
    // A bounded walk: a loop of links ends it, and creating the file then fails.
    for _ in 0..40 {
        match std::fs::read_link(&p) {
            Ok(target) => {
                let dir = p.parent().map(Path::to_path_buf).unwrap_or_default();
                p = dir.join(target);
            }
            Err(_) => break,
        }
    }
    p
}

/// Writes what `write` produces to a temporary sibling of `path` (synced
/// to disk), to be committed there; or, where `path` is not a regular
/// file or is `-` (standard output), to memory.
pub fn stage(
    path: &Path,
    write: impl FnOnce(&mut dyn Write) -> Result<(), RenderError>,
) -> Result<Staged, RenderError> {
    if is_stdout(path) {
        let mut bytes = Vec::new();
        write(&mut bytes)?;
        return Ok(Staged {
            path: path.to_path_buf(),
            how: Pending::Stdout(bytes),
        });
    }
    let target = resolve_links(path);
    let existing = std::fs::metadata(&target).ok();
    if existing.as_ref().is_some_and(|m| !m.is_file() && !m.is_dir()) {
        let mut bytes = Vec::new();
        write(&mut bytes)?;
        return Ok(Staged {
            path: target,
            how: Pending::Direct(bytes),
        });
    }
    let name = target.file_name().ok_or_else(|| RenderError::Io {
        path: path.to_path_buf(),
        source: std::io::Error::new(std::io::ErrorKind::InvalidInput, "not a file name"),
    })?;
    let dir = match target.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let tmp = dir.join(format!(
        ".{}.tmp-{}-{}",
        name.to_string_lossy(),
        std::process::id(),
        TEMP_COUNTER.fetch_add(1, Ordering::Relaxed)
    ));
    // Errors name the path asked for: the temporary one is ours.
    let file = File::create(&tmp).map_err(io_error(path))?;
    // From here the guard removes the temporary file on any failure.
    let staged = Staged {
        path: target,
        how: Pending::Temp { tmp, committed: false },
    };
    if let Some(m) = &existing {
        // A replaced file keeps its permissions.
        file.set_permissions(m.permissions()).map_err(io_error(path))?;
    }
    let mut out = BufWriter::new(file);
    write(&mut out)?;
    let file = out.into_inner().map_err(|e| io_error(path)(e.into_error()))?;
    file.sync_all().map_err(io_error(path))?;
    Ok(staged)
}

fn encode(
    path: &Path,
    out: &mut dyn Write,
    bytes: &[u8],
    (width, height): (u32, u32),
    color: ExtendedColorType,
) -> Result<(), RenderError> {
    PngEncoder::new(out)
        .write_image(bytes, width, height, color)
        .map_err(|e| RenderError::Encode {
            path: path.to_path_buf(),
            message: e.to_string(),
        })
}

/// Writes an 8-bit sRGB PNG.
pub fn write_png(path: &Path, image: &RgbImage) -> Result<(), RenderError> {
    stage_png(path, image)?.commit()
}

/// Stages an 8-bit sRGB PNG.
pub fn stage_png(path: &Path, image: &RgbImage) -> Result<Staged, RenderError> {
    stage(path, |out| {
        encode(path, out, image.as_raw(), image.dimensions(), ExtendedColorType::Rgb8)
    })
}

/// Stages a text file.
pub fn stage_text(path: &Path, text: &str) -> Result<Staged, RenderError> {
    stage_bytes(path, text.as_bytes())
}

/// Stages `bytes` for `path`, as [`stage_png`] does an image.
pub fn stage_bytes(path: &Path, bytes: &[u8]) -> Result<Staged, RenderError> {
    stage(path, |out| out.write_all(bytes).map_err(io_error(path)))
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
    stage_depth_png(path, depth, width, height)?.commit()
}

/// Stages the depth PNG of [`write_depth_png`].
pub fn stage_depth_png(path: &Path, depth: &[f64], width: u32, height: u32) -> Result<Staged, RenderError> {
    if depth.len() as u64 != u64::from(width) * u64::from(height) {
        return Err(RenderError::BadOption(format!(
            "{} depths for a {width}x{height} image",
            depth.len()
        )));
    }
    let bytes: Vec<u8> = depth_to_gray16(depth).into_iter().flat_map(u16::to_ne_bytes).collect();
    stage(path, |out| {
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
    fn staged_files_replace_their_paths_only_when_committed() {
        let dir = temp_dir("staged");
        let (kept, replaced) = (dir.join("kept.txt"), dir.join("replaced.txt"));
        std::fs::write(&kept, "old").unwrap();
        std::fs::write(&replaced, "old").unwrap();
        drop(stage_text(&kept, "new").unwrap());
        stage_text(&replaced, "new").unwrap().commit().unwrap();
        assert_eq!(std::fs::read_to_string(&kept).unwrap(), "old");
        assert_eq!(std::fs::read_to_string(&replaced).unwrap(), "new");
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 2, "no temporary file left");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_link_keeps_naming_the_replaced_file_which_keeps_its_mode() {
        use std::os::unix::fs::PermissionsExt;
        let dir = temp_dir("link");
        let (file, link) = (dir.join("real.txt"), dir.join("link.txt"));
        std::fs::write(&file, "old").unwrap();
        std::fs::set_permissions(&file, std::fs::Permissions::from_mode(0o600)).unwrap();
        std::os::unix::fs::symlink("real.txt", &link).unwrap();
        stage_text(&link, "new").unwrap().commit().unwrap();
        assert!(std::fs::symlink_metadata(&link).unwrap().file_type().is_symlink());
        assert_eq!(std::fs::read_to_string(&file).unwrap(), "new");
        assert_eq!(std::fs::metadata(&file).unwrap().permissions().mode() & 0o777, 0o600);
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 2, "no temporary file left");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_special_file_is_written_into_not_replaced() {
        let dir = temp_dir("fifo");
        let fifo = dir.join("pipe");
        let made = std::process::Command::new("mkfifo").arg(&fifo).status();
        if !made.is_ok_and(|s| s.success()) {
            eprintln!("skipped: no mkfifo");
            return;
        }
        let reader = {
            let fifo = fifo.clone();
            std::thread::spawn(move || std::fs::read_to_string(fifo).unwrap())
        };
        stage_text(&fifo, "through the pipe").unwrap().commit().unwrap();
        assert_eq!(reader.join().unwrap(), "through the pipe");
        let kind = std::fs::symlink_metadata(&fifo).unwrap().file_type();
        assert!(
            std::os::unix::fs::FileTypeExt::is_fifo(&kind),
            "the FIFO is still there"
        );
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1, "no temporary file left");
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
