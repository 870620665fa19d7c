//! What a compiled file is: the tape of f and the scene settings.

use crate::cache::{Cache, CacheUse};
use crate::lang::{Diagnostic, Span};
use crate::lipschitz::{
    empirical_max, global_bound, param_settings, sample_gradients, Bound, GradientSample, SearchOptions,
};
use crate::tape::Tape;

/// The default bounds box of LANGUAGE.md.
pub const DEFAULT_BOUNDS: ([f64; 3], [f64; 3]) = ([-2.0; 3], [2.0; 3]);

/// An axis-aligned box.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bounds {
    /// Lower corner.
    pub lo: [f64; 3],
    /// Upper corner.
    pub hi: [f64; 3],
}

impl Bounds {
    /// Largest coordinate magnitude of a box: the squares of coordinates and
    /// of distances across the box, which the camera and the tracer take,
    /// stay finite (a box of +-5e307 drew hits everywhere).
    pub const MAX_COORDINATE: f64 = 1e150;

    /// The box `lo..hi`, if every lower coordinate is below the upper one
    /// and none is beyond [`MAX_COORDINATE`](Self::MAX_COORDINATE) in size.
    pub fn new(lo: [f64; 3], hi: [f64; 3]) -> Result<Bounds, String> {
        // Written so that a NaN fails each test.
        if (0..3).any(|i| lo[i].partial_cmp(&hi[i]) != Some(std::cmp::Ordering::Less)) {
            return Err("bounds: every lower coordinate must be below the upper one".into());
        }
        if lo.iter().chain(&hi).any(|c| c.abs() > Self::MAX_COORDINATE) {
            return Err(format!(
                "bounds: coordinates must lie within +-{:e}",
                Self::MAX_COORDINATE
            ));
        }
        Ok(Bounds { lo, hi })
    }
}

/// A `camera` statement.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraSpec {
    /// Eye position.
    pub eye: [f64; 3],
    /// Point looked at (default: the centre of the bounds box).
    pub target: Option<[f64; 3]>,
    /// Vertical field of view in degrees (default 35).
    pub fov: Option<f64>,
    /// The direction that is up in the image (default +y).
    pub up: Option<[f64; 3]>,
    /// Orthographic (parallel rays) with this half height of the view, in
    /// the surface's units; else a pinhole with `fov`.
    pub ortho: Option<f64>,
}

/// A camera given outside the file (the command line's `--eye`, `--target`,
/// `--fov`, `--up`, `--ortho`): each part given replaces the file's.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CameraOverride {
    /// Eye position.
    pub eye: Option<[f64; 3]>,
    /// Point looked at.
    pub target: Option<[f64; 3]>,
    /// Vertical field of view in degrees.
    pub fov: Option<f64>,
    /// The direction that is up in the image.
    pub up: Option<[f64; 3]>,
    /// Orthographic with this half height.
    pub ortho: Option<f64>,
}

impl CameraOverride {
    /// The file's camera `file` with the parts given here replaced; an
    /// error where no eye is known (the default framing chooses its own
    /// eye, target and field of view together) or the eye is the target.
    pub fn apply(&self, file: Option<CameraSpec>) -> Result<Option<CameraSpec>, String> {
        if *self == CameraOverride::default() {
            return Ok(file);
        }
        let Some(eye) = self.eye.or(file.map(|c| c.eye)) else {
            return Err("--target, --fov, --up and --ortho need --eye where the file has no camera".into());
        };
        if self.fov.is_some() && self.ortho.is_some() {
            return Err("--fov and --ortho exclude each other: a camera is a pinhole or orthographic".into());
        }
        // A projection given here replaces the file's, whichever it was.
        let (fov, ortho) = match (self.fov, self.ortho) {
            (None, None) => (file.and_then(|c| c.fov), file.and_then(|c| c.ortho)),
            given => given,
        };
        let spec = CameraSpec {
            eye,
            target: self.target.or(file.and_then(|c| c.target)),
            fov,
            up: self.up.or(file.and_then(|c| c.up)),
            ortho,
        };
        if spec.target == Some(eye) {
            return Err("the camera's eye and target are the same point: it would look nowhere".into());
        }
        if spec.up == Some([0.0; 3]) {
            return Err("the camera's up direction is zero: it points nowhere".into());
        }
        Ok(Some(spec))
    }
}

/// A `light` statement.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LightSpec {
    /// Position.
    pub position: [f64; 3],
    /// Intensity (default 1).
    pub intensity: f64,
}

/// A `part` statement: a named part of the surface with its own look.
#[derive(Clone, Debug)]
pub struct Part {
    /// Its name.
    pub name: String,
    /// Its field: a hit belongs to the part whose field is least there.
    pub tape: Tape,
    /// Its colours, if given (else the file's `color`).
    pub color: Option<Paint>,
    /// Its highlight's strength, 0 to 1, if given.
    pub specular: Option<f64>,
}

/// A `shadows` statement.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ShadowSpec {
    /// `shadows hard;`
    Hard,
    /// `shadows soft [SPREAD];`: the lights' angular radius in degrees, if given.
    Soft(Option<f64>),
}

/// The colours of a surface (`color FRONT [back BACK];`), sRGB, each
/// channel from 0 to 1.
#[derive(Clone, Debug)]
pub struct Paint {
    /// Where f grows toward the eye: the outside.
    pub front: Tint,
    /// The inside, seen through an opening or from within; the front's
    /// colour if not given.
    pub back: Option<Tint>,
}

/// One side's colour.
#[derive(Clone, Debug)]
pub enum Tint {
    /// The same everywhere.
    Constant([f64; 3]),
    /// Red, green and blue as functions of the point: a tape each.
    Field(std::sync::Arc<[Tape; 3]>),
}

impl Tint {
    /// The constant colour, if it is one.
    pub fn constant(&self) -> Option<[f64; 3]> {
        match self {
            Tint::Constant(c) => Some(*c),
            Tint::Field(_) => None,
        }
    }
}

/// A compiled file: the tape of f and the scene settings.
#[derive(Clone, Debug)]
pub struct Surface {
    /// The tape of f.
    pub tape: Tape,
    /// The bounds box (f and its bound matter only inside).
    pub bounds: Bounds,
    /// The declared `lipschitz` bound, if any.
    pub lipschitz: Option<f64>,
    /// The source span of the `lipschitz` statement.
    pub lipschitz_span: Option<Span>,
    /// The camera, if given.
    pub camera: Option<CameraSpec>,
    /// The lights, in order.
    pub lights: Vec<LightSpec>,
    /// The surface's colours, if given.
    pub color: Option<Paint>,
    /// Background colour.
    pub background: Option<[f64; 3]>,
    /// The `part` statements, in order: the surface is their union unless a
    /// `surface` statement gives it.
    pub parts: Vec<Part>,
    /// The `shadows` statement, if any.
    pub shadows: Option<ShadowSpec>,
    /// The `occlusion` statement, if any: its reach, if given.
    pub occlusion: Option<Option<f64>>,
    /// Noise seed.
    pub seed: u64,
    /// The file's `param` statements, with the values compiled in.
    pub params: Vec<Param>,
    /// Whether f or a setting uses the time `t`.
    pub uses_time: bool,
    /// The tape the automatic bound is searched on where params have ranges.
    pub range_bound: RangeBound,
}

/// Where a file has params with a range, what its automatic bound is
/// searched on.
#[derive(Clone, Debug)]
pub enum RangeBound {
    /// No param has a range: the bound is that of the tape of f.
    NoRange,
    /// f with each ranged param an op that boxes read as its range: its
    /// bound holds at every value of the ranges, so one bound serves them
    /// all.
    Tape(Tape),
    /// A ranged param is used where a constant is needed (an exponent, a
    /// number of copies, a blob's radius, the bounds box): the bound holds
    /// at the compiled values only. The error says where.
    Blocked(Diagnostic),
}

impl Surface {
    /// The tape the automatic bound is searched on: the ranged tape where
    /// there is one, else the tape of f.
    pub fn bound_tape(&self) -> &Tape {
        match &self.range_bound {
            RangeBound::Tape(t) => t,
            RangeBound::NoRange | RangeBound::Blocked(_) => &self.tape,
        }
    }

    /// The automatic bound over the bounds box and, where params have
    /// ranges, over every value in them: every command gets it here, so
    /// renders at different values step by the same bound.
    pub fn automatic_bound(&self, opts: SearchOptions) -> Bound {
        global_bound(self.bound_tape(), self.bounds.lo, self.bounds.hi, opts)
    }

    /// [`Self::automatic_bound`], loaded from `cache` where it holds the
    /// same search of the same function, else searched and stored there
    /// (not a search that its time budget ended: that one may differ from
    /// run to run); with what the cache did.
    pub fn automatic_bound_cached(&self, opts: SearchOptions, cache: Option<&Cache>) -> (Bound, CacheUse) {
        let Some(cache) = cache else {
            return (self.automatic_bound(opts), CacheUse::Off);
        };
        let box_bits = [self.bounds.lo, self.bounds.hi].map(|c| c.map(f64::to_bits));
        let key = crate::cache::key(&(
            BOUND_KIND,
            self.bound_tape().content_hash(),
            box_bits,
            format!("{opts:?}"),
        ));
        let loaded = cache.load(BOUND_KIND, key).and_then(|entry| {
            let mut r = crate::cache::Reader::new(entry.payload());
            Bound::read(&mut r).filter(|_| r.at_end())
        });
        if let Some(b) = loaded {
            return (b, CacheUse::Loaded);
        }
        let b = self.automatic_bound(opts);
        if b.timed_out {
            return (b, CacheUse::Off);
        }
        let mut w = crate::cache::Writer::default();
        b.write(&mut w);
        (b, CacheUse::of_store(cache.store(BOUND_KIND, key, &w.into_bytes())))
    }

    /// The names of the params over whose whole range the automatic bound
    /// holds, as a JSON array for stats and reports.
    pub fn bound_params_json(&self) -> crate::json::Json {
        let names = match self.range_bound {
            RangeBound::Tape(_) => self
                .params
                .iter()
                .filter(|p| p.range.is_some())
                .map(|p| crate::json::Json::Str(p.name.clone()))
                .collect(),
            RangeBound::NoRange | RangeBound::Blocked(_) => Vec::new(),
        };
        crate::json::Json::Arr(names)
    }

    /// Why the automatic bound holds at the given values only, though params
    /// have ranges, as a note for the file `name` of source `text`.
    pub fn range_note(&self, name: &str, text: &str) -> Option<String> {
        let RangeBound::Blocked(why) = &self.range_bound else {
            return None;
        };
        let at = why.locate(name, text);
        Some(format!(
            "note: the automatic bound holds at the given param values only, not over their ranges: \
             a ranged param is used where a constant is needed, at {}:{}:{}",
            at.file, at.line, at.column
        ))
    }

    /// The largest |grad f| of `samples` random points of the bounds box
    /// (raised to `found`): at the compiled values, and where the bound
    /// covers ranges, also at a few fixed values across them, so that a
    /// bound over the ranges is judged against them. The counts are those
    /// at the compiled values.
    pub fn sampled_gradients(&self, samples: usize, found: f64) -> GradientSample {
        let (lo, hi) = (self.bounds.lo, self.bounds.hi);
        let mut sample = empirical_max(&self.tape, lo, hi, samples, found);
        if let RangeBound::Tape(ranged) = &self.range_bound {
            for values in param_settings(ranged.params(), RANGE_SAMPLE_MIXES) {
                let at = sample_gradients(&ranged.with_param_values(&values), lo, hi, samples, 1);
                sample.max = sample.max.max(at.max);
            }
        }
        sample
    }

    /// The values of the file's parameters, by name, for stats and reports.
    pub fn params_json(&self) -> crate::json::Json {
        crate::json::Json::obj(
            self.params
                .iter()
                .map(|p| (p.name.clone(), crate::json::Json::Num(p.value))),
        )
    }

    /// The error for a parameter of `inputs` that this surface, compiled
    /// from the file `name`, does not declare, if any.
    pub fn unknown_param(&self, name: &str, inputs: &Inputs) -> Option<String> {
        let (unknown, _) = inputs
            .params
            .iter()
            .find(|(n, _)| !self.params.iter().any(|p| p.name == *n))?;
        let names: Vec<String> = self.params.iter().map(|p| format!("`{}`", p.name)).collect();
        let has = match names.is_empty() {
            true => "it has no `param` statement".to_string(),
            false => format!("its parameters are {}", names.join(", ")),
        };
        Some(format!("--param {unknown}: {name} has no `param {unknown}` ({has})"))
    }
}

/// The kind of the automatic bound's entries in a cache.
const BOUND_KIND: &str = "bound";

/// Settings of the params at random points of their ranges that
/// [`Surface::sampled_gradients`] samples, besides their ends and middles.
const RANGE_SAMPLE_MIXES: usize = 4;

/// A `param` statement of a file and the value it was compiled with.
#[derive(Clone, Debug, PartialEq)]
pub struct Param {
    /// Its name.
    pub name: String,
    /// The value compiled in: the given one, else the default.
    pub value: f64,
    /// The file's default.
    pub default: f64,
    /// The values it may take (`in [LOW, HIGH]`), if limited.
    pub range: Option<(f64, f64)>,
}

/// Values from outside a file: its time `t` and its `param`s by name (a
/// name the file lacks is left to the caller to report, by
/// [`Surface::params`]).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Inputs {
    /// The time `t` (0 unless set).
    pub time: f64,
    /// Values of `param`s, by name.
    pub params: Vec<(String, f64)>,
}
