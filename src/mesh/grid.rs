//! The grid of cells over the bounds box, and the field meshed on it: f
//! capped by the box, so that the mesh closes where the solid meets it.

use crate::compile::Bounds;
use crate::tape::{box_distance, box_gradient};

/// Most cells along an axis: cell keys pack three indices in 21 bits each.
pub const MAX_CELLS: usize = (1 << 21) - 2;

/// Cubic cells of side `h` covering the bounds box with a margin of at
/// least half a cell on every side, so that the grid's outer corners all
/// lie outside the box (the capped field is positive there).
#[derive(Clone, Debug)]
pub struct Grid {
    /// The position of corner (0, 0, 0).
    pub origin: [f64; 3],
    /// The cell size.
    pub h: f64,
    /// Cells along each axis.
    pub n: [usize; 3],
    centre: [f64; 3],
    half: [f64; 3],
    /// The bounds box.
    pub lo: [f64; 3],
    /// The bounds box.
    pub hi: [f64; 3],
}

impl Grid {
    /// The grid of cells of side `h` over `bounds`, or an error naming the
    /// cell count when it exceeds [`MAX_CELLS`] along an axis.
    pub fn new(bounds: &Bounds, h: f64) -> Result<Grid, String> {
        let (lo, hi) = (bounds.lo, bounds.hi);
        let cells = |a: usize| ((hi[a] - lo[a]) / h).ceil() + 1.0;
        let n = [0, 1, 2].map(cells);
        let fits = n.iter().all(|&c| c <= MAX_CELLS as f64);
        if !(h > 0.0 && h.is_finite() && fits) {
            return Err(format!(
                "a cell of {h} makes more than {MAX_CELLS} cells along an axis of the bounds box"
            ));
        }
        let centre = [0, 1, 2].map(|a| 0.5 * (lo[a] + hi[a]));
        Ok(Grid {
            origin: [0, 1, 2].map(|a| centre[a] - 0.5 * n[a] * h),
            h,
            n: n.map(|c| c as usize),
            centre,
            half: [0, 1, 2].map(|a| 0.5 * (hi[a] - lo[a])),
            lo,
            hi,
        })
    }

    /// The position of corner `i` (one formula, so that every brick
    /// computes a shared corner alike).
    pub fn corner(&self, i: [usize; 3]) -> [f64; 3] {
        [0, 1, 2].map(|a| self.origin[a] + i[a] as f64 * self.h)
    }

    /// The signed distance to the bounds box (negative inside).
    pub fn box_distance(&self, p: [f64; 3]) -> f64 {
        box_distance([0, 1, 2].map(|a| p[a] - self.centre[a]), self.half)
    }

    /// The outward normal of the bounds box nearest `p`.
    pub fn box_normal(&self, p: [f64; 3]) -> [f64; 3] {
        box_gradient([0, 1, 2].map(|a| p[a] - self.centre[a]), self.half)
    }

    /// The capped field from f at a point `d` from the box: `max(f, d)`,
    /// with an undefined f outside (a NaN is no solid), and the box's
    /// distance alone outside the box, where f does not matter (and a
    /// tape pruned to a box inside the bounds need not equal f).
    pub fn capped(f: f64, d: f64) -> f64 {
        if d >= 0.0 {
            d
        } else if f.is_nan() {
            f64::MIN_POSITIVE
        } else {
            f.max(d)
        }
    }

    /// The packed key of cell `i`.
    pub fn key(i: [usize; 3]) -> u64 {
        i[0] as u64 | (i[1] as u64) << 21 | (i[2] as u64) << 42
    }

    /// The cell of a packed key.
    pub fn unkey(k: u64) -> [usize; 3] {
        [0, 21, 42].map(|s| ((k >> s) & ((1 << 21) - 1)) as usize)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_grid_overhangs_the_box_by_half_a_cell_at_least() {
        let b = Bounds::new([-1.0, -2.0, 0.0], [1.0, 2.0, 0.3]).unwrap();
        let g = Grid::new(&b, 0.25).unwrap();
        for a in 0..3 {
            let far = g.corner(g.n);
            assert!(g.origin[a] <= b.lo[a] - 0.125 && far[a] >= b.hi[a] + 0.125, "{g:?}");
            assert!(g.origin[a] > b.lo[a] - 0.25 - 1e-12);
        }
        assert!(Grid::new(&b, 1e-9).is_err());
        assert_eq!(Grid::unkey(Grid::key([3, 1 << 20, 7])), [3, 1 << 20, 7]);
    }

    #[test]
    fn the_cap_is_the_box_outside_and_undefined_is_outside() {
        assert_eq!(Grid::capped(-1.0, 0.5), 0.5);
        assert_eq!(Grid::capped(-1.0, -0.5), -0.5);
        assert_eq!(Grid::capped(0.2, -0.5), 0.2);
        assert!(Grid::capped(f64::NAN, -0.5) > 0.0);
    }
}
