//! The renderer: the progressive refinement tracer of Gamito & Maddock (2007) and
//! the conventional per-pixel Lipschitz ray caster, over any [`Field`].
//!
//! The stages, one folder or file each:
//! - `setup`: options, the scene and camera, the context every stage
//!   reads, and the stop condition (time limit, cancel).
//! - `bounds`: local Lipschitz bounds, a grid of sound per-cell facts
//!   (`cell`, `grid`, `local`), fine cells where it is loose (`fine`), and
//!   the plan of its size (`plan`).
//! - `progressive`: the pass loop, its cone samples, the queues of live
//!   samples, and when samples specialise their tapes (`specialise`).
//! - `raycast`: the per-pixel ray caster it is measured against.
//! - `march`: the per-ray stepping and hit rule both tracers share: a hit
//!   is a sign change of f between two evaluated points inside the bounds
//!   box (refined to a sixteenth of the footprint), or a graze confirmed by
//!   |grad f| to lie within half a footprint of the surface; never "|f|/L
//!   below a tolerance". f returning NaN or infinity means "no surface here".
//! - `rounds`: each round's points evaluated in batches by the tape each
//!   probe evaluates (`tapes` holds the specialised tapes), and the segment
//!   tests of crawling rays.
//! - `shading`: pixel buffers, normals, lighting, shadows, anti-aliasing,
//!   previews and the final image.
//! - `field` (what the tracers need of a surface), `tape_field` (a compiled
//!   tape as one), `counting` (exact evaluation counts), `stats`, `frame`
//!   and `output` (images written atomically).
//!
//! ```no_run
//! # use imp::render::*;
//! # fn demo(field: &dyn Field) -> Result<(), RenderError> {
//! let (lo, hi) = field.bounds();
//! let scene = Scene::framing(lo, hi, 320, 240);
//! let opts = RenderOptions::new(320, 240, 4.5);
//! let out = render(field, &scene, &opts, None)?;
//! write_png(std::path::Path::new("out.png"), &out.image)?;
//! println!("{}", out.stats.to_json());
//! # Ok(()) }
//! ```

mod blank;
mod bounds;
mod counting;
mod error;
mod field;
mod frame;
mod march;
mod output;
mod progressive;
mod raycast;
mod rounds;
mod setup;
mod shading;
mod stats;
mod tape_field;
mod tapes;
#[cfg(test)]
mod tests;
#[cfg(test)]
mod testutil;
pub mod tiles;

pub use blank::BlankCause;
pub use bounds::cell::CellFacts;
pub use bounds::local::{Active, LocalBounds, DEFAULT_CELLS};
pub use counting::CountingField;
pub use error::RenderError;
pub use field::Field;
pub use frame::{Frame, RenderOutput};
pub use output::{
    depth_to_gray16, is_stdout, stage, stage_bytes, stage_depth_png, stage_png, stage_text, write_depth_png,
    write_frame, write_png, Staged,
};
pub use progressive::{ProgressiveRender, SETTLE_STEPS};
pub use setup::bound_search::bound_search_options;
pub use setup::camera::{Camera, View};
pub use setup::framing::surface_framing;
pub use setup::options::{
    BoundMode, BuildProgress, ImagePart, Method, Rect, RenderOptions, Shadows, DEFAULT_OCCLUSION_REACH, MAX_AA,
    MAX_DIMENSION, MAX_LOCAL_CELLS, MAX_LOCAL_REFINE, MAX_PIXELS,
};
pub use setup::scene::{ColorField, ColorFn, Finish, Light, Scene};
pub use stats::Stats;
pub use tape_field::{scene_of, shading_of, TapeField};

/// Renders `field` with the method in `opts`. With `on_frame`, the progressive
/// tracer reports the first full preview, then a preview after a pass at most
/// every `opts.frame_interval`, and the final image (the ray caster only the
/// final image). A time limit or cancel returns the best image so far
/// with `stats.complete == false`.
pub fn render(
    field: &dyn Field,
    scene: &Scene,
    opts: &RenderOptions,
    mut on_frame: Option<&mut dyn FnMut(&Frame)>,
) -> Result<RenderOutput, RenderError> {
    match opts.method {
        Method::Raycast => {
            let out = raycast::render(field, scene, opts)?;
            if let Some(cb) = on_frame {
                cb(&Frame {
                    image: out.image.clone(),
                    pass: out.stats.passes,
                    complete: out.stats.complete,
                    elapsed_s: out.stats.total_s,
                });
            }
            Ok(out)
        }
        Method::Progressive => {
            let mut pr = ProgressiveRender::new(field, scene, opts)?;
            let mut last_frame: Option<std::time::Instant> = None;
            let mut ready = false;
            while pr.step() {
                let Some(cb) = on_frame.as_deref_mut() else {
                    continue;
                };
                let first = !ready && pr.preview_ready();
                ready |= first;
                if first || last_frame.is_none_or(|t| t.elapsed() >= opts.frame_interval) {
                    cb(&pr.frame());
                    last_frame = Some(std::time::Instant::now());
                }
            }
            if let Some(cb) = on_frame {
                cb(&pr.frame());
            }
            Ok(pr.into_output())
        }
    }
}
