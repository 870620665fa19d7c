//! The default view: the camera of [`Camera::framing`] fitted to where the
//! surface may be, not to the whole bounds box.
//!
//! An octree over the box keeps the cells where f may vanish (a sound
//! interval of f over the cell holds 0, or is unsound) and splits them, up
//! to [`LEVELS`] times while the cost (cells times tape length) stays within
//! [`BUDGET`]. The corners of the cells kept at the last level hold the
//! surface between them; the camera fits those corners. The choice depends
//! on the field and the box only, so every machine and every tile of an
//! image frames the same view.

use crate::render::field::Field;
use crate::render::setup::camera::{box_corners, Camera};
use glam::DVec3;

/// Splits of the box at most: cells of a 64th of the box's side.
const LEVELS: u32 = 6;

/// Cells times tape ops that the octree may evaluate at most, about 30 ms
/// of interval evaluation.
const BUDGET: f64 = 2e6;

/// The cells of the box where f may vanish, at the finest level the budget
/// affords; empty when f provably keeps one sign over the whole box.
pub(crate) fn surface_cells(field: &dyn Field) -> Vec<[DVec3; 2]> {
    let (lo, hi) = field.bounds();
    // An interval op costs about a quarter of a jet op, and a blob set's
    // cost grows with the blobs it holds, which `local_cost` counts.
    let ops = (field.tape_len().unwrap_or(1) as f64)
        .max(0.25 * field.local_cost())
        .max(1.0);
    let mut cells = vec![[lo, hi]];
    for level in 0..=LEVELS {
        let mut signed = vec![false; cells.len()];
        field.one_signed(&cells, &mut signed);
        cells = cells
            .into_iter()
            .zip(signed)
            .filter(|(_, s)| !s)
            .map(|(c, _)| c)
            .collect();
        if level == LEVELS || cells.is_empty() || 8.0 * cells.len() as f64 * ops > BUDGET {
            break;
        }
        cells = cells.iter().flat_map(|&c| children(c)).collect();
    }
    cells
}

/// The eight octants of a cell.
fn children([lo, hi]: [DVec3; 2]) -> impl Iterator<Item = [DVec3; 2]> {
    let mid = (lo + hi) * 0.5;
    (0..8).map(move |k| {
        let pick = |axis: usize| {
            if k >> axis & 1 == 0 {
                (lo[axis], mid[axis])
            } else {
                (mid[axis], hi[axis])
            }
        };
        let (x, y, z) = (pick(0), pick(1), pick(2));
        [DVec3::new(x.0, y.0, z.0), DVec3::new(x.1, y.1, z.1)]
    })
}

/// The default camera for `field` on an image of `aspect` (width over
/// height): [`Camera::framing`] of the corners of its [`surface_cells`], or
/// of the whole box where there are none.
pub fn surface_framing(field: &dyn Field, aspect: f64) -> Camera {
    let cells = surface_cells(field);
    if cells.is_empty() {
        let (lo, hi) = field.bounds();
        return Camera::framing(lo, hi, aspect);
    }
    let corners: Vec<DVec3> = cells.iter().flat_map(|&[lo, hi]| box_corners(lo, hi)).collect();
    // The cells reach past the surface already: a smaller margin than a box's.
    Camera::framing_points(&corners, aspect, 0.96)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::compile::compile_source;
    use crate::render::TapeField;

    #[test]
    fn the_cells_hold_the_surface_and_little_else() {
        let s = compile_source("bounds [-3, -3, -3] .. [3, 3, 3]; surface length(p - [1, 1, 0]) - 0.5;").unwrap();
        let field = TapeField::new(&s);
        let cells = surface_cells(&field);
        let (lo, hi) = cells.iter().fold((DVec3::INFINITY, DVec3::NEG_INFINITY), |(l, h), c| {
            (l.min(c[0]), h.max(c[1]))
        });
        // The ball's box, [0.5, 1.5] x [0.5, 1.5] x [-0.5, 0.5], within a cell.
        let cell = 6.0 / 64.0;
        for (got, want) in [(lo, DVec3::new(0.5, 0.5, -0.5)), (hi, DVec3::new(1.5, 1.5, 0.5))] {
            assert!((got - want).abs().max_element() <= cell + 1e-12, "{got} against {want}");
        }
        // The camera looks at the ball, not at the box's centre.
        let camera = surface_framing(&field, 4.0 / 3.0);
        assert!((camera.target - DVec3::new(1.0, 1.0, 0.0)).length() < cell);
        let whole = Camera::framing(DVec3::splat(-3.0), DVec3::splat(3.0), 4.0 / 3.0);
        assert!(camera.eye.distance(camera.target) < 0.5 * whole.eye.distance(whole.target));
    }

    #[test]
    fn no_surface_frames_the_box_and_long_tapes_stop_early() {
        let s = compile_source("bounds [-1, -1, -1] .. [1, 1, 1]; surface length(p) + 1;").unwrap();
        let field = TapeField::new(&s);
        assert!(surface_cells(&field).is_empty());
        assert_eq!(
            surface_framing(&field, 1.0),
            Camera::framing(DVec3::splat(-1.0), DVec3::splat(1.0), 1.0)
        );
        // A union of 400 spheres over a plane: the budget stops the octree
        // above the finest level.
        let terms: Vec<String> = (0..400)
            .map(|i| {
                format!(
                    "length(p - [{}, {}, 0]) - 0.02",
                    f64::from(i % 20) / 10.0 - 0.95,
                    f64::from(i / 20) / 10.0 - 0.95
                )
            })
            .collect();
        let s = compile_source(&format!(
            "bounds [-1, -1, -1] .. [1, 1, 1]; surface min({});",
            terms.join(", ")
        ))
        .unwrap();
        let field = TapeField::new(&s);
        let cells = surface_cells(&field);
        let side = (cells[0][1] - cells[0][0]).x;
        assert!(!cells.is_empty() && side > 2.0 / 64.0 + 1e-12, "cells of {side}");
    }
}
