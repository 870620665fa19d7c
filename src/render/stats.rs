//! Measurements of one render.

use crate::cache::CacheUse;
use crate::json::Json;
use crate::render::setup::options::{BoundMode, Method};

/// What a render cost and whether it finished.
#[derive(Clone, Debug, PartialEq)]
pub struct Stats {
    /// Tracer used.
    pub method: Method,
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Global Lipschitz bound used.
    pub lipschitz: f64,
    /// The bounds the steps used (local only when asked and the field has them).
    pub bound: BoundMode,
    /// Seconds spent building local bounds (included in `total_s`).
    pub bound_build_s: f64,
    /// Cells per axis of the local bounds' grid (0 with the global bound).
    pub local_cells: u32,
    /// Fine cells per grid cell along each axis in the cells the surface may
    /// cross (1: none; 0 with the global bound).
    pub local_refine: u32,
    /// Grid cells that have fine cells.
    pub refined_cells: u64,
    /// Points evaluated: every point passed to `eval_batch` and `eval_grad`.
    pub evaluations: u64,
    /// Tape ops per evaluated point, on average (pruned tapes are shorter);
    /// `None` when the field is not a tape.
    pub mean_tape_len: Option<f64>,
    /// Boxes over which the tape was pruned (one interval evaluation each).
    pub prunes: u64,
    /// Segment tests of crawling rays that took a jet of f over their box
    /// (not in `evaluations`): those the interval left open.
    pub segment_jets: u64,
    /// Segment tests of crawling rays (one sound interval of f over a box
    /// each, not in `evaluations`).
    pub segment_intervals: u64,
    /// Rays that reached the step cap and were called misses (0 unless the
    /// bound is far too loose; each may be a hole).
    pub capped_rays: u64,
    /// Passes run (progressive: marching passes plus the final shading pass;
    /// raycast: wavefront rounds, one step of every live ray each).
    pub passes: u64,
    /// Seconds until a full-image preview existed (raycast: the finished image).
    pub first_frame_s: f64,
    /// Seconds for the whole render.
    pub total_s: f64,
    /// False if a time limit or cancel stopped the render early.
    pub complete: bool,
    /// What the cache ([`RenderOptions::cache`](crate::render::RenderOptions::cache))
    /// did for the grid of local bounds.
    pub grid_cache: CacheUse,
}

impl Stats {
    /// Evaluations per pixel.
    pub fn evaluations_per_pixel(&self) -> f64 {
        self.evaluations as f64 / (f64::from(self.width) * f64::from(self.height)).max(1.0)
    }

    /// A JSON object with exactly the keys `method, width, height,
    /// lipschitz, bound, bound_build_s, local_cells, local_refine,
    /// refined_cells, evaluations, mean_tape_len, prunes, segment_jets,
    /// segment_intervals, capped_rays, passes, first_frame_s, total_s,
    /// complete, grid_cache` (non-finite or unknown
    /// numbers as null); `imp render --stats` adds its own keys to it.
    pub fn to_json_value(&self) -> Json {
        Json::obj([
            ("method", Json::Str(self.method.name().to_string())),
            ("width", Json::Num(f64::from(self.width))),
            ("height", Json::Num(f64::from(self.height))),
            ("lipschitz", Json::Num(self.lipschitz)),
            ("bound", Json::Str(self.bound.name().to_string())),
            ("bound_build_s", Json::Num(self.bound_build_s)),
            ("local_cells", Json::Num(f64::from(self.local_cells))),
            ("local_refine", Json::Num(f64::from(self.local_refine))),
            ("refined_cells", Json::Num(self.refined_cells as f64)),
            ("evaluations", Json::Num(self.evaluations as f64)),
            ("mean_tape_len", Json::opt(self.mean_tape_len)),
            ("prunes", Json::Num(self.prunes as f64)),
            ("segment_jets", Json::Num(self.segment_jets as f64)),
            ("segment_intervals", Json::Num(self.segment_intervals as f64)),
            ("capped_rays", Json::Num(self.capped_rays as f64)),
            ("passes", Json::Num(self.passes as f64)),
            ("first_frame_s", Json::Num(self.first_frame_s)),
            ("total_s", Json::Num(self.total_s)),
            ("complete", Json::Bool(self.complete)),
            ("grid_cache", Json::Str(self.grid_cache.name().to_string())),
        ])
    }

    /// [`to_json_value`](Self::to_json_value) as one line of text.
    pub fn to_json(&self) -> String {
        self.to_json_value().to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn json_has_exactly_the_keys() {
        let s = Stats {
            method: Method::Raycast,
            width: 4,
            height: 2,
            lipschitz: 1.5,
            bound: BoundMode::Local,
            bound_build_s: 0.5,
            local_cells: 16,
            local_refine: 4,
            refined_cells: 9,
            evaluations: 80,
            mean_tape_len: Some(12.5),
            prunes: 7,
            segment_jets: 5,
            segment_intervals: 6,
            capped_rays: 2,
            passes: 3,
            first_frame_s: 0.25,
            total_s: f64::NAN,
            complete: true,
            grid_cache: CacheUse::Loaded,
        };
        assert_eq!(
            s.to_json(),
            "{\"method\": \"raycast\", \"width\": 4, \"height\": 2, \"lipschitz\": 1.5, \"bound\": \"local\", \
             \"bound_build_s\": 0.5, \"local_cells\": 16, \"local_refine\": 4, \"refined_cells\": 9, \"evaluations\": 80, \
             \"mean_tape_len\": 12.5, \"prunes\": 7, \"segment_jets\": 5, \"segment_intervals\": 6, \"capped_rays\": 2, \"passes\": 3, \"first_frame_s\": 0.25, \
             \"total_s\": null, \"complete\": true, \"grid_cache\": \"loaded\"}"
        );
        assert_eq!(s.evaluations_per_pixel(), 10.0);
    }
}
