//! What a render is asked to do.

use crate::cache::Cache;
use crate::render::error::RenderError;
use std::fmt;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::Duration;

/// Which tracer renders the image.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Method {
    /// Gamito & Maddock progressive refinement (cone quadtree, then per-pixel rays).
    Progressive,
    /// Conventional per-pixel Lipschitz ray casting (the baseline).
    Raycast,
}

impl Method {
    /// Lower-case name, as used in stats and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Method::Progressive => "progressive",
            Method::Raycast => "raycast",
        }
    }
}

impl std::str::FromStr for Method {
    type Err = RenderError;

    /// Parses `progressive` or `raycast`.
    fn from_str(s: &str) -> Result<Self, RenderError> {
        match s {
            "progressive" => Ok(Method::Progressive),
            "raycast" => Ok(Method::Raycast),
            _ => Err(RenderError::BadOption(format!(
                "unknown method {s:?} (expected progressive or raycast)"
            ))),
        }
    }
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Which Lipschitz bounds the steps use.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BoundMode {
    /// One global bound L over the whole box.
    Global,
    /// Per-region bounds from the field ([`Field::local_jets`](crate::render::Field::local_jets)),
    /// each capped by L; the global bound for fields without them.
    Local,
    /// Local where the global bound is loose near the surface
    /// ([`LOCAL_LOOSENESS`]), else global: where L is hardly above |grad f|
    /// there, local bounds save fewer evaluations than their lookups cost.
    Auto,
}

/// [`BoundMode::Auto`] takes local bounds where L is at least this many
/// times |grad f| near the surface ([`looseness`]). Measured at 512x512
/// in the examples' own views (BENCHMARKS.md, "Local or global bounds"):
/// below 2.1, global renders took 0.5x to 0.93x the local ones' time;
/// from 2.98 up, local ones took 0.01x to 0.5x the global ones'. Not the
/// default: rays along a flat face (an extrusion seen down its axis)
/// crawl by the global bound, where the local slopes along the ray let
/// them jump (prospero seen from above took 9x as long).
///
/// [`looseness`]: crate::render::bounds::plan::looseness
pub const LOCAL_LOOSENESS: f64 = 2.5;

impl BoundMode {
    /// Lower-case name, as used in stats and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            BoundMode::Global => "global",
            BoundMode::Local => "local",
            BoundMode::Auto => "auto",
        }
    }
}

impl std::str::FromStr for BoundMode {
    type Err = RenderError;

    /// Parses `global`, `local` or `auto`.
    fn from_str(s: &str) -> Result<Self, RenderError> {
        match s {
            "global" => Ok(BoundMode::Global),
            "local" => Ok(BoundMode::Local),
            "auto" => Ok(BoundMode::Auto),
            _ => Err(RenderError::BadOption(format!(
                "unknown bound {s:?} (expected auto, global or local)"
            ))),
        }
    }
}

impl fmt::Display for BoundMode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A rectangle of pixels: columns `x..x+w`, rows `y..y+h` (y grows downwards).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Rect {
    /// Left column.
    pub x: u32,
    /// Top row.
    pub y: u32,
    /// Width in pixels.
    pub w: u32,
    /// Height in pixels.
    pub h: u32,
}

impl Rect {
    /// The rectangle `x..x+w` by `y..y+h`.
    pub fn new(x: u32, y: u32, w: u32, h: u32) -> Self {
        Self { x, y, w, h }
    }

    /// Whether it contains pixel `(px, py)`.
    pub fn contains(&self, px: u32, py: u32) -> bool {
        px >= self.x
            && py >= self.y
            && u64::from(px) < u64::from(self.x) + u64::from(self.w)
            && u64::from(py) < u64::from(self.y) + u64::from(self.h)
    }

    /// Whether it shares at least one pixel with `other`.
    pub fn intersects(&self, other: &Rect) -> bool {
        let end = |a: u32, len: u32| u64::from(a) + u64::from(len);
        u64::from(self.x) < end(other.x, other.w)
            && u64::from(other.x) < end(self.x, self.w)
            && u64::from(self.y) < end(other.y, other.h)
            && u64::from(other.y) < end(self.y, self.h)
    }
}

/// A callback that the local bounds' build tells the share of its grid
/// built so far (from the build's worker threads; 1 once built).
#[derive(Clone)]
pub struct BuildProgress(pub Arc<dyn Fn(f64) + Send + Sync>);

impl fmt::Debug for BuildProgress {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("BuildProgress")
    }
}

/// Largest accepted width or height.
pub const MAX_DIMENSION: u32 = 1 << 16;
/// Largest accepted pixel count (width times height), e.g. 8192 x 8192: about
/// 200 bytes of state per pixel must fit in memory.
pub const MAX_PIXELS: u64 = 1 << 26;
/// Largest grid of local bounds, in cells per axis.
pub const MAX_LOCAL_CELLS: u32 = 256;
/// Most fine cells per grid cell of local bounds, per axis.
pub const MAX_LOCAL_REFINE: u32 = 8;
/// Largest anti-aliasing factor.
pub const MAX_AA: u32 = 16;

/// Shadows of the lights on the surface.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum Shadows {
    /// Every light reaches every point that faces it.
    #[default]
    Off,
    /// A point lights up only where its ray toward the light meets no surface.
    Hard,
    /// As if each light were a ball seen `spread_deg` degrees wide in
    /// radius: a ray that passes within `d` of the surface at distance `t`
    /// dims the light as that ball is covered, by the sound empty radius
    /// `d` against `t tan(spread)`.
    Soft {
        /// The lights' angular radius, in degrees (above 0, below 45).
        spread_deg: f64,
    },
}

impl Shadows {
    /// The lights' angular radius of [`Shadows::Soft`] unless given.
    pub const DEFAULT_SPREAD_DEG: f64 = 4.0;

    /// Whether any shadow rays are marched.
    pub fn any(self) -> bool {
        self != Shadows::Off
    }
}

/// The reach of ambient occlusion unless given, as a fraction of the
/// bounds box's diagonal.
pub const DEFAULT_OCCLUSION_REACH: f64 = 0.04;

/// Options of one render. Build with [`RenderOptions::new`] and adjust fields.
#[derive(Clone, Debug)]
pub struct RenderOptions {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Which tracer.
    pub method: Method,
    /// Global Lipschitz bound L of f over the bounds box (finite, > 0).
    pub lipschitz: f64,
    /// Global or local bounds for the steps.
    pub bound: BoundMode,
    /// Local bounds: cells per axis of the grid over the bounds box (1 to
    /// [`MAX_LOCAL_CELLS`]); `None` (the default) chooses at most
    /// [`DEFAULT_CELLS`](crate::render::DEFAULT_CELLS) from the field's cost, the
    /// image's size and how loose the global bound is near the surface.
    pub local_cells: Option<u32>,
    /// Local bounds: fine cells per grid cell along each axis (1 to
    /// [`MAX_LOCAL_REFINE`]; 1: none) in the cells where f may vanish;
    /// `None` (the default) chooses from the same budget as the grid.
    pub local_refine: Option<u32>,
    /// Local bounds: a ray that crawls (many steps short of a footprint,
    /// grazing a silhouette) tests a segment ahead by one jet of f over it.
    pub segments: bool,
    /// Stop refining after this long and return the best image so far.
    pub time_limit: Option<Duration>,
    /// Active regions (progressive only): samples touching them refine first.
    pub regions: Vec<Rect>,
    /// Anti-aliasing: up to `aa x aa` sub-samples on silhouette / depth-jump pixels (0 or 1: off).
    pub aa: u32,
    /// Shadows toward every light: none, hard, or soft.
    pub shadows: Shadows,
    /// Ambient occlusion: the ambient light at a hit is dimmed by how much
    /// surface lies within this distance along its normal (`None`: off).
    pub occlusion: Option<f64>,
    /// Set to true (from any thread) to stop the render.
    pub cancel: Option<Arc<AtomicBool>>,
    /// When set, told the share of the local bounds' grid built so far, as
    /// the build goes (1 once built), for a progress line.
    pub build_progress: Option<BuildProgress>,
    /// Cap on evaluations per ray (cone steps included); a capped ray is a miss.
    pub max_steps: u32,
    /// Side of the first progressive samples, in pixels.
    pub initial_size: u32,
    /// Marching rounds per progressive pass (each live sample or ray takes one step per round).
    pub steps_per_pass: u32,
    /// Progressive: prune each sample's tape over its view volume (when the
    /// field is a tape), and finish samples where f provably has no zero.
    pub prune: bool,
    /// [`render`](crate::render::render) calls `on_frame` at most this often (plus the first
    /// full preview and the final image); zero: after every pass.
    pub frame_interval: Duration,
    /// Where this `width` x `height` image lies in a larger one, if it is a
    /// part (a tile): the camera, and every choice that depends on the
    /// image's size, are the whole image's.
    pub part: Option<ImagePart>,
    /// Only these pixels (and the pixels they look at) are wanted, as of a
    /// tile in its margin: samples that touch none of them are not marched,
    /// and their pixels are left as misses. `None`: every pixel.
    pub needed: Option<Rect>,
    /// Where grids of local bounds are kept and looked up
    /// ([`crate::cache`]); `None`: each render builds its own.
    pub cache: Option<Cache>,
}

/// The place of a rendered part in the whole image.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ImagePart {
    /// The whole image's width.
    pub full_width: u32,
    /// The whole image's height.
    pub full_height: u32,
    /// The part's left column in the whole image.
    pub x: u32,
    /// The part's top row in the whole image.
    pub y: u32,
}

impl RenderOptions {
    /// Defaults: progressive, local bounds (a grid of at most 32 cells per
    /// axis, its size chosen by the cost model), pruning on, no limits, no regions, no AA, no shadows nor occlusion,
    /// 10 000 steps per ray, 16-pixel first samples, 4 rounds per pass, frames
    /// at most every 100 ms.
    pub fn new(width: u32, height: u32, lipschitz: f64) -> Self {
        Self {
            width,
            height,
            method: Method::Progressive,
            lipschitz,
            bound: BoundMode::Local,
            local_cells: None,
            local_refine: None,
            segments: true,
            time_limit: None,
            regions: Vec::new(),
            aa: 1,
            shadows: Shadows::Off,
            occlusion: None,
            cancel: None,
            build_progress: None,
            max_steps: 10_000,
            initial_size: 16,
            steps_per_pass: 4,
            prune: true,
            frame_interval: Duration::from_millis(100),
            part: None,
            needed: None,
            cache: None,
        }
    }

    /// The whole image's width and height (this one's, unless a part).
    pub fn full_size(&self) -> (u32, u32) {
        self.part
            .map_or((self.width, self.height), |p| (p.full_width, p.full_height))
    }

    /// Checks sizes and numbers (buffers are checked again when allocated).
    pub fn validate(&self) -> Result<(), RenderError> {
        let (width, height) = (self.width, self.height);
        if width == 0 || height == 0 {
            return Err(RenderError::EmptySize { width, height });
        }
        let too_large = |reason: String| Err(RenderError::TooLarge { width, height, reason });
        if width > MAX_DIMENSION || height > MAX_DIMENSION {
            return too_large(format!("each side must be at most {MAX_DIMENSION}"));
        }
        // A part's margin (a tile's neighbours, up to two blocks a side) is
        // not counted: a poster of 16 tiles of the largest image is allowed.
        let margin = if self.part.is_some() {
            2 * crate::render::tiles::TILE_ALIGN
        } else {
            0
        };
        let counted = |side: u32| u64::from(side.saturating_sub(margin));
        if counted(width) * counted(height) > MAX_PIXELS {
            return too_large(format!("at most {MAX_PIXELS} pixels"));
        }
        if self
            .part
            .is_some_and(|p| p.full_width > MAX_DIMENSION || p.full_height > MAX_DIMENSION)
        {
            return too_large(format!("each side of the whole image must be at most {MAX_DIMENSION}"));
        }
        if !(self.lipschitz.is_finite() && self.lipschitz > 0.0) {
            return Err(RenderError::BadLipschitz(self.lipschitz));
        }
        if self.aa > MAX_AA {
            return Err(RenderError::BadOption(format!(
                "aa {} is above the maximum {MAX_AA}",
                self.aa
            )));
        }
        if let Shadows::Soft { spread_deg } = self.shadows {
            if !(spread_deg > 0.0 && spread_deg < 45.0) {
                return Err(RenderError::BadOption(format!(
                    "the soft shadows' spread {spread_deg} is not between 0 and 45 degrees"
                )));
            }
        }
        if let Some(reach) = self.occlusion {
            if !(reach > 0.0 && reach.is_finite()) {
                return Err(RenderError::BadOption(format!(
                    "the occlusion's reach {reach} is not finite and positive"
                )));
            }
        }
        if let Some(cells) = self.local_cells {
            if !(1..=MAX_LOCAL_CELLS).contains(&cells) {
                return Err(RenderError::BadOption(format!(
                    "local_cells {cells} is not between 1 and {MAX_LOCAL_CELLS}"
                )));
            }
        }
        if let Some(m) = self.local_refine {
            if !(1..=MAX_LOCAL_REFINE).contains(&m) {
                return Err(RenderError::BadOption(format!(
                    "local_refine {m} is not between 1 and {MAX_LOCAL_REFINE}"
                )));
            }
        }
        if let Some(r) = self.regions.iter().find(|r| r.x >= width || r.y >= height) {
            return Err(RenderError::BadOption(format!(
                "the region {},{},{},{} lies outside the {width}x{height} image",
                r.x,
                r.y,
                r.x + r.w,
                r.y + r.h
            )));
        }
        if let Some(p) = self.part {
            let aligned = |v: u32| v.is_multiple_of(crate::render::tiles::TILE_ALIGN);
            let divides = crate::render::tiles::TILE_ALIGN.is_multiple_of(self.initial_size);
            if !(aligned(p.x) && aligned(p.y) && divides) {
                return Err(RenderError::BadOption(format!(
                    "a part's corner ({},{}) must lie on multiples of {}, and initial_size {} divide it",
                    p.x,
                    p.y,
                    crate::render::tiles::TILE_ALIGN,
                    self.initial_size
                )));
            }
            let inside = |at: u32, len: u32, full: u32| u64::from(at) + u64::from(len) <= u64::from(full);
            if !(inside(p.x, width, p.full_width) && inside(p.y, height, p.full_height)) {
                return Err(RenderError::BadOption(format!(
                    "the part {width}x{height} at {},{} lies outside the {}x{} image",
                    p.x, p.y, p.full_width, p.full_height
                )));
            }
        }
        for (name, value) in [
            ("max_steps", self.max_steps),
            ("initial_size", self.initial_size),
            ("steps_per_pass", self.steps_per_pass),
        ] {
            if value == 0 {
                return Err(RenderError::BadOption(format!("{name} must be at least 1")));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn method_names_round_trip() {
        for m in [Method::Progressive, Method::Raycast] {
            assert_eq!(m.name().parse::<Method>().unwrap(), m);
        }
        assert!("fast".parse::<Method>().is_err());
        for b in [BoundMode::Global, BoundMode::Local] {
            assert_eq!(b.name().parse::<BoundMode>().unwrap(), b);
        }
        assert!("tight".parse::<BoundMode>().is_err());
    }

    #[test]
    fn rect_geometry() {
        let r = Rect::new(2, 3, 4, 5);
        assert!(r.contains(2, 3) && r.contains(5, 7) && !r.contains(6, 3) && !r.contains(2, 8));
        assert!(r.intersects(&Rect::new(5, 7, 10, 10)));
        assert!(!r.intersects(&Rect::new(6, 0, 10, 10)));
        assert!(!r.intersects(&Rect::new(0, 0, 0, 0)));
        let huge = Rect::new(u32::MAX - 1, u32::MAX - 1, u32::MAX, u32::MAX);
        assert!(huge.contains(u32::MAX, u32::MAX) && !huge.contains(0, 0));
    }

    #[test]
    fn invalid_options_are_errors() {
        let ok = RenderOptions::new(64, 48, 1.0);
        assert!(ok.validate().is_ok());
        let with = |f: &dyn Fn(&mut RenderOptions)| {
            let mut o = ok.clone();
            f(&mut o);
            o.validate()
        };
        assert!(matches!(with(&|o| o.width = 0), Err(RenderError::EmptySize { .. })));
        assert!(matches!(with(&|o| o.height = 0), Err(RenderError::EmptySize { .. })));
        assert!(matches!(
            with(&|o| o.width = u32::MAX),
            Err(RenderError::TooLarge { .. })
        ));
        assert!(matches!(
            with(&|o| {
                o.width = 60_000;
                o.height = 60_000;
            }),
            Err(RenderError::TooLarge { .. })
        ));
        for l in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert!(matches!(with(&|o| o.lipschitz = l), Err(RenderError::BadLipschitz(_))));
        }
        assert!(matches!(with(&|o| o.aa = 17), Err(RenderError::BadOption(_))));
        assert!(matches!(with(&|o| o.max_steps = 0), Err(RenderError::BadOption(_))));
        assert!(matches!(
            with(&|o| o.local_cells = Some(0)),
            Err(RenderError::BadOption(_))
        ));
        assert!(matches!(
            with(&|o| o.local_cells = Some(257)),
            Err(RenderError::BadOption(_))
        ));
        assert!(with(&|o| o.local_cells = Some(256)).is_ok());
        assert!(with(&|o| o.local_refine = Some(0)).is_err());
        assert!(with(&|o| o.local_refine = Some(MAX_LOCAL_REFINE + 1)).is_err());
        assert!(with(&|o| o.local_refine = Some(MAX_LOCAL_REFINE)).is_ok());
        let (w, h) = (ok.width, ok.height);
        assert!(with(&|o| o.regions = vec![Rect::new(w - 1, h - 1, 50, 50)]).is_ok());
        assert!(with(&|o| o.regions = vec![Rect::new(0, 0, 1, 1), Rect::new(w, 0, 1, 1)]).is_err());
        assert!(with(&|o| o.regions = vec![Rect::new(0, h, 1, 1)]).is_err());
    }
}
