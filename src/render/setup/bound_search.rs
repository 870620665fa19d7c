//! The automatic bound's search of a render: budgets of cells and jet cost
//! units by the bound mode and the image size, so that a file renders with
//! the same bound on every machine and every run.

use crate::lipschitz::SearchOptions;
use crate::render::setup::options::BoundMode;
use std::time::Duration;

/// Cells for the automatic bound's search with local bounds, per
/// [`LOCAL_SEARCH_PIXELS`] of the image (a larger image's render repays a
/// longer search). There the global bound only caps the cells' own, which
/// do most of the work, so a short search costs the render little and
/// brings the first preview sooner; it still matters for blob sets, whose
/// cells' jets are loose and capped by it (BENCHMARKS.md, "The bound search
/// of `imp render`").
const LOCAL_SEARCH_CELLS: usize = 16_384;

/// Jet cost units ([`JetEval::cost`](crate::lipschitz::JetEval::cost)) for
/// the same search, per [`LOCAL_SEARCH_PIXELS`]: noise fields end by these,
/// everything else by its cells or by converging. Cells and units, not
/// time, end the search, so the bound, and the evaluations that depend on
/// it, are the same on every machine and every run.
const LOCAL_SEARCH_UNITS: f64 = 4.0e6;

/// The image size the local search's budgets are for (512x384); larger
/// images scale them, up to the global search's.
const LOCAL_SEARCH_PIXELS: f64 = 196_608.0;

/// Cells for the automatic bound's search with one global bound, whose
/// every step it sets.
const GLOBAL_SEARCH_CELLS: usize = 200_000;

/// Jet cost units for the same search (noise fields end by these).
const GLOBAL_SEARCH_UNITS: f64 = 6.0e7;

/// A search whose budgets of cells and units take longer than this, per
/// [`LOCAL_SEARCH_PIXELS`] (a tape whose jets cost far more than their units
/// say), stops by time; at most [`MAX_BACKSTOP`]. A safety net only: it
/// lies far beyond what the budgets take on a loaded machine (a bound that
/// time ended differs from run to run), and `imp render` says when it fires.
const LOCAL_SEARCH_BACKSTOP: Duration = Duration::from_secs(15);

/// The longest backstop: that of `--bound global` and of large images.
const MAX_BACKSTOP: Duration = Duration::from_secs(60);

/// The search stops once doubling its cells tightened the bound by less than
/// this factor (noise: the whole budget bought 0 to 4 %).
const SEARCH_STALL: f64 = 1.01;

/// The automatic bound's search for a render of `pixels` (what `imp
/// render` runs): its budgets of
/// cells and jet cost units are set by the bound mode (and the size, with
/// local bounds); its time is at most half of the render's time limit, and
/// at most the backstop.
pub fn bound_search_options(bound: BoundMode, pixels: u64, time_limit: Option<Duration>) -> SearchOptions {
    let global_scale = GLOBAL_SEARCH_UNITS / LOCAL_SEARCH_UNITS;
    let scale = match bound {
        BoundMode::Local | BoundMode::Auto => (pixels as f64 / LOCAL_SEARCH_PIXELS).clamp(1.0, global_scale),
        BoundMode::Global => global_scale,
    };
    // The global search's budgets are the local ones at the largest scale.
    let max_cells = ((LOCAL_SEARCH_CELLS as f64 * scale) as usize).min(GLOBAL_SEARCH_CELLS);
    let max_units = LOCAL_SEARCH_UNITS * scale;
    let backstop = LOCAL_SEARCH_BACKSTOP.mul_f64(scale).min(MAX_BACKSTOP);
    SearchOptions {
        tolerance: 1.02,
        max_cells,
        max_units,
        time_limit: time_limit.map_or(backstop, |l| backstop.min(l / 2)),
        stall: Some(SEARCH_STALL),
        ..SearchOptions::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_bound_search_is_short_with_local_bounds_and_fits_the_time_limit() {
        let small = 512 * 384;
        let opts = |bound, px, limit: Option<f64>| bound_search_options(bound, px, limit.map(Duration::from_secs_f64));
        let local = opts(BoundMode::Local, small, None);
        let global = opts(BoundMode::Global, small, None);
        assert_eq!(
            (local.max_cells, local.max_units),
            (LOCAL_SEARCH_CELLS, LOCAL_SEARCH_UNITS)
        );
        assert_eq!(
            (global.max_cells, global.max_units),
            (GLOBAL_SEARCH_CELLS, GLOBAL_SEARCH_UNITS)
        );
        assert_eq!(local.stall, Some(SEARCH_STALL));
        // Small images get the budgets of 512x384, larger ones more, up to the global search's.
        let tiny = opts(BoundMode::Local, 64 * 48, None);
        assert_eq!((tiny.max_cells, tiny.max_units), (local.max_cells, local.max_units));
        let large = opts(BoundMode::Local, 4 * small, None);
        assert_eq!(
            (large.max_cells, large.max_units),
            (4 * LOCAL_SEARCH_CELLS, 4.0 * LOCAL_SEARCH_UNITS)
        );
        assert_eq!(large.time_limit, 4 * local.time_limit);
        let huge = opts(BoundMode::Local, 100 * small, None);
        assert_eq!(
            (huge.max_cells, huge.max_units),
            (GLOBAL_SEARCH_CELLS, GLOBAL_SEARCH_UNITS)
        );
        assert_eq!(huge.time_limit, global.time_limit);
        // The backstop leaves the budgets of cells and units to end the search.
        assert_eq!(local.time_limit, LOCAL_SEARCH_BACKSTOP);
        assert_eq!(global.time_limit, MAX_BACKSTOP);
        assert!(local.time_limit < global.time_limit);
        // A time limit gives the search at most half of it.
        assert_eq!(
            opts(BoundMode::Global, small, Some(0.5)).time_limit,
            Duration::from_millis(250)
        );
        assert_eq!(opts(BoundMode::Local, small, Some(40.0)).time_limit, local.time_limit);
        assert_eq!(opts(BoundMode::Local, small, Some(0.0)).time_limit, Duration::ZERO);
    }
}
