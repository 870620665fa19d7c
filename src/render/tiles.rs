//! Tiles: a render split into parts that join, bit for bit, into the
//! image of a whole render.
//!
//! A tile is rendered as a part of the whole image ([`ImagePart`]): the
//! camera, the bound and every choice that depends on the image's size are
//! the whole image's. Its corners lie on multiples of [`TILE_ALIGN`], so its
//! first samples, and with them every sample and ray, are those of a whole
//! render; and a margin around it gives its border pixels the neighbours
//! that their normals and anti-aliasing look at.

use crate::render::setup::options::{ImagePart, Rect};

/// The part of the whole image to render for a tile, as render options
/// take it: its place and its size.
pub fn part_options(rect: Rect, width: u32, height: u32) -> (ImagePart, u32, u32) {
    let part = ImagePart {
        full_width: width,
        full_height: height,
        x: rect.x,
        y: rect.y,
    };
    (part, rect.w, rect.h)
}

/// Tile corners lie on multiples of this many pixels: a multiple of the
/// first samples' side and of the blocks whose pruned tapes give normals.
pub const TILE_ALIGN: u32 = 16;

/// How far a pixel's shading looks at other pixels: normals from
/// neighbouring hits, and anti-aliasing's edge test, look one pixel away.
const NEIGHBOUR_REACH: u32 = 1;

/// Columns and rows of a grid of `count` tiles over a `width` x `height`
/// image: the factorisation whose tiles are nearest to square.
pub fn grid(width: u32, height: u32, count: u32) -> (u32, u32) {
    let squareness = |columns: u32| {
        let rows = count / columns;
        let aspect = (f64::from(width) / f64::from(columns)) / (f64::from(height) / f64::from(rows));
        aspect.ln().abs()
    };
    let best = (1..=count)
        .filter(|&c| count.is_multiple_of(c))
        .min_by(|&a, &b| squareness(a).total_cmp(&squareness(b)))
        .unwrap_or(1);
    (best, count / best.max(1))
}

/// The cut positions of `parts` nearly equal parts of `len` pixels, on
/// multiples of [`TILE_ALIGN`] (the last at `len`), or `None` if some part
/// would be empty.
fn cuts(len: u32, parts: u32) -> Option<Vec<u32>> {
    let aligned = |k: u32| {
        let at = u64::from(len) * u64::from(k) / u64::from(parts);
        let rounded = (at + u64::from(TILE_ALIGN) / 2) / u64::from(TILE_ALIGN) * u64::from(TILE_ALIGN);
        rounded.min(u64::from(len)) as u32
    };
    let cuts: Vec<u32> = (0..=parts).map(|k| if k == parts { len } else { aligned(k) }).collect();
    cuts.windows(2).all(|w| w[0] < w[1]).then_some(cuts)
}

/// Tile `index` (from 1) of `count` over a `width` x `height` image, in
/// rows from the top left; an error names what is wrong.
pub fn tile_rect(width: u32, height: u32, index: u32, count: u32) -> Result<Rect, String> {
    if count == 0 || index == 0 || index > count {
        return Err(format!("a tile is I/N with 1 <= I <= N, found {index}/{count}"));
    }
    let (columns, rows) = grid(width, height, count);
    let (Some(xs), Some(ys)) = (cuts(width, columns), cuts(height, rows)) else {
        return Err(format!(
            "{count} tiles ({columns}x{rows}) are too many for a {width}x{height} image: \
             tiles start on multiples of {TILE_ALIGN} pixels"
        ));
    };
    let (c, r) = ((index - 1) % columns, (index - 1) / columns);
    let (c, r) = (c as usize, r as usize);
    Ok(Rect::new(xs[c], ys[r], xs[c + 1] - xs[c], ys[r + 1] - ys[r]))
}

/// The part to render for `tile` of a `width` x `height` image: the tile
/// and a margin, out to multiples of [`TILE_ALIGN`] within the image.
pub fn padded(tile: Rect, width: u32, height: u32) -> Rect {
    let down = |v: u32| v.saturating_sub(NEIGHBOUR_REACH) / TILE_ALIGN * TILE_ALIGN;
    let up = |v: u32, len: u32| {
        (v + NEIGHBOUR_REACH)
            .div_ceil(TILE_ALIGN)
            .saturating_mul(TILE_ALIGN)
            .min(len)
    };
    let (x0, y0) = (down(tile.x), down(tile.y));
    let (x1, y1) = (up(tile.x + tile.w, width), up(tile.y + tile.h, height));
    Rect::new(x0, y0, x1 - x0, y1 - y0)
}

/// The pixels of `part` (the padded part of a `width` x `height` image
/// that is rendered for `tile`) that the tile needs, in the part's own
/// coordinates: the tile and the neighbours its pixels look at. The rest
/// of the margin only completes the first samples and blocks.
pub fn needed(tile: Rect, part: Rect, width: u32, height: u32) -> Rect {
    let x0 = tile.x.saturating_sub(NEIGHBOUR_REACH);
    let y0 = tile.y.saturating_sub(NEIGHBOUR_REACH);
    let x1 = (tile.x + tile.w + NEIGHBOUR_REACH).min(width);
    let y1 = (tile.y + tile.h + NEIGHBOUR_REACH).min(height);
    Rect::new(x0 - part.x, y0 - part.y, x1 - x0, y1 - y0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tiles_cover_the_image_once_on_aligned_corners() {
        for (w, h, n) in [
            (640, 480, 16),
            (1000, 333, 6),
            (97, 61, 3),
            (4096, 4096, 16),
            (50, 700, 7),
            (17, 17, 1),
        ] {
            let mut covered = vec![0u8; w as usize * h as usize];
            for i in 1..=n {
                let t = tile_rect(w, h, i, n).unwrap();
                assert!(t.w > 0 && t.h > 0);
                assert!(
                    t.x.is_multiple_of(TILE_ALIGN) && t.y.is_multiple_of(TILE_ALIGN),
                    "{t:?}"
                );
                let part = padded(t, w, h);
                assert!(part.x.is_multiple_of(TILE_ALIGN) && part.y.is_multiple_of(TILE_ALIGN));
                assert!(part.x + part.w <= w && part.y + part.h <= h);
                // The margin reaches a neighbour beyond every inner edge.
                assert!(part.x + NEIGHBOUR_REACH <= t.x || part.x == 0);
                assert!(t.x + t.w + NEIGHBOUR_REACH <= part.x + part.w || t.x + t.w == w);
                for y in t.y..t.y + t.h {
                    for x in t.x..t.x + t.w {
                        covered[(y * w + x) as usize] += 1;
                    }
                }
            }
            assert!(covered.iter().all(|&c| c == 1), "{w}x{h} in {n}");
        }
    }

    #[test]
    fn the_grid_is_nearest_to_square_tiles_and_bad_tiles_are_errors() {
        assert_eq!(grid(1000, 1000, 16), (4, 4));
        assert_eq!(grid(3000, 500, 8), (8, 1));
        assert_eq!(grid(640, 480, 7), (7, 1));
        assert!(tile_rect(640, 480, 0, 4).unwrap_err().contains("1 <= I <= N"));
        assert!(tile_rect(640, 480, 5, 4).is_err());
        assert!(tile_rect(40, 40, 1, 16).unwrap_err().contains("too many"));
    }
}
