//! `imp merge`: tiles rendered with `imp render --tile I/N` joined into the
//! whole image, bit for bit the image of a whole render.

use super::render::sidecar_path;
use super::CliError;
use crate::json::Json;
use crate::render::{stage_png, tiles, Rect};
use image::RgbImage;
use std::path::{Path, PathBuf};

/// Arguments of `imp merge`.
#[derive(clap::Args, Debug)]
pub struct MergeArgs {
    /// The whole image to write (PNG).
    output: PathBuf,
    /// Every tile's PNG (each with its `.tile.json` sidecar beside it).
    #[arg(required = true)]
    tiles: Vec<PathBuf>,
}

/// One tile read back: its place, the whole image it belongs to, its pixels.
struct Tile {
    index: u32,
    count: u32,
    rect: Rect,
    image_size: (u32, u32),
    pixels: RgbImage,
}

/// Joins the tiles and writes the image; exit 0, or 2 on errors.
pub fn run(a: MergeArgs) -> Result<u8, CliError> {
    let tiles = a.tiles.iter().map(|p| read_tile(p)).collect::<Result<Vec<_>, _>>()?;
    let first = &tiles[0];
    let (count, (w, h)) = (first.count, first.image_size);
    let mut seen = vec![None::<&Path>; count as usize];
    for (t, path) in tiles.iter().zip(&a.tiles) {
        if (t.count, t.image_size) != (count, (w, h)) {
            return Err(CliError::Usage(format!(
                "{}: a tile of {} for a {}x{} image, but {} is one of {count} for {w}x{h}",
                path.display(),
                t.count,
                t.image_size.0,
                t.image_size.1,
                a.tiles[0].display()
            )));
        }
        if let Some(other) = seen[t.index as usize - 1].replace(path) {
            return Err(CliError::Usage(format!(
                "tile {} of {count} is given twice: {} and {}",
                t.index,
                other.display(),
                path.display()
            )));
        }
    }
    let missing: Vec<String> = (1..=count)
        .filter(|i| seen[*i as usize - 1].is_none())
        .map(|i| i.to_string())
        .collect();
    if !missing.is_empty() {
        return Err(CliError::Usage(format!(
            "tiles {} of {count} are missing: the image would have holes",
            missing.join(", ")
        )));
    }
    let mut whole = RgbImage::new(w, h);
    for t in &tiles {
        image::imageops::replace(&mut whole, &t.pixels, i64::from(t.rect.x), i64::from(t.rect.y));
    }
    let io = |e: crate::render::RenderError| CliError::Io(e.to_string());
    stage_png(&a.output, &whole).map_err(io)?.commit().map_err(io)?;
    Ok(0)
}

/// Reads the tile at `png` and its sidecar, and checks that the two agree
/// with each other and with the tiling rule.
fn read_tile(png: &Path) -> Result<Tile, CliError> {
    let side = sidecar_path(png);
    let text = std::fs::read_to_string(&side)
        .map_err(|e| CliError::Io(format!("{}: {e} (the sidecar of {})", side.display(), png.display())))?;
    let bad = |what: &str| CliError::Usage(format!("{}: {what}", side.display()));
    let j = Json::parse_flat(&text).ok_or_else(|| bad("not a tile's sidecar (a flat JSON object)"))?;
    if j.get("format") != Some(&Json::Str("imp-tile-1".into())) {
        return Err(bad("not a tile's sidecar (its format is not imp-tile-1)"));
    }
    let number = |key: &str| match j.get(key) {
        Some(Json::Num(v)) if v.fract() == 0.0 && (0.0..=f64::from(u32::MAX)).contains(v) => Ok(*v as u32),
        _ => Err(bad(&format!("`{key}` is not a whole number"))),
    };
    let (index, count) = (number("index")?, number("count")?);
    let image_size = (number("image_width")?, number("image_height")?);
    let rect = Rect::new(number("x")?, number("y")?, number("width")?, number("height")?);
    let expected = tiles::tile_rect(image_size.0, image_size.1, index, count).map_err(|e| bad(&e))?;
    if rect != expected {
        return Err(bad(&format!(
            "tile {index} of {count} lies at {},{} ({}x{}), not where tile {index} lies",
            rect.x, rect.y, rect.w, rect.h
        )));
    }
    let pixels = image::open(png)
        .map_err(|e| CliError::Io(format!("{}: {e}", png.display())))?
        .to_rgb8();
    if pixels.dimensions() != (rect.w, rect.h) {
        return Err(CliError::Usage(format!(
            "{}: {}x{} pixels, but its sidecar says {}x{}",
            png.display(),
            pixels.width(),
            pixels.height(),
            rect.w,
            rect.h
        )));
    }
    Ok(Tile {
        index,
        count,
        rect,
        image_size,
        pixels,
    })
}
