//! Reading and compiling the viewed file, and choosing its Lipschitz bound.

use crate::compile::{bound_advice, bound_floor_note, compile_named_with, Bounds, CameraOverride, Inputs, Surface};
use crate::lang::{decode_source, Diagnostic, SourceError};
use crate::lipschitz::SearchOptions;
use std::path::Path;
use std::time::{Duration, Instant};

/// Budget of the automatic bound on each load. A search cut short stays sound,
/// only looser (so refinement is a little slower): a short one keeps the time
/// from a save to the first new preview low.
const BOUND_BUDGET: Duration = Duration::from_millis(40);

/// What the command line sets over the file's own choices.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Overrides {
    /// The bounds box (`--bounds`).
    pub bounds: Option<Bounds>,
    /// The Lipschitz bound (`--lipschitz`): before the file's and the
    /// automatic one, as for `imp render` (a `.vm` file cannot declare one).
    pub lipschitz: Option<f64>,
    /// The time and parameters (`--time`, `--param`).
    pub inputs: Inputs,
    /// The parts of the camera given (`--eye`, `--target`, `--fov`).
    pub camera: CameraOverride,
}

/// A compiled surface ready to render.
pub struct Loaded {
    /// The surface.
    pub surface: Surface,
    /// The Lipschitz bound used to render it: `--lipschitz`, else the
    /// declared one, else the automatic one.
    pub lipschitz: f64,
    /// Seconds spent compiling.
    pub compile_s: f64,
    /// Seconds spent on the automatic bound (0 when it was cached).
    pub bound_s: f64,
    /// A warning to show: a bound given by hand below the automatic one.
    pub warning: Option<String>,
}

/// Why a file could not be loaded.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadError {
    /// The full message (for a source error: `file:line:col: error: ...` with the line and a caret).
    pub message: String,
    /// The same in one line, for a window title.
    pub line: String,
}

impl LoadError {
    /// An error without a place in the source.
    pub(super) fn plain(message: String) -> Self {
        Self {
            line: message.clone(),
            message,
        }
    }

    fn at(name: &str, text: &str, d: &Diagnostic) -> Self {
        Self::of(&d.locate(name, text))
    }

    fn of(e: &SourceError) -> Self {
        Self {
            line: format!("{}:{}:{}: {}", e.file, e.line, e.column, e.message),
            message: e.to_string(),
        }
    }
}

/// The automatic bound of the last surface loaded: an edit that leaves the
/// function and its box alone (colour, camera, lights, comments) reuses it.
#[derive(Default)]
pub struct BoundCache {
    /// The tape (every op, constant, noise table and blob) and the box, as text.
    key: String,
    /// Its automatic bound (`None`: unbounded) and where it is unbounded.
    bound: Option<f64>,
    culprit: Option<crate::lang::Span>,
    /// The largest |grad f| the search sampled.
    sampled: f64,
}

/// Reads `path` and loads it with [`load_text`].
pub fn load_file(path: &Path, over: &Overrides, cache: &mut BoundCache) -> Result<Loaded, LoadError> {
    let name = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| LoadError::plain(format!("{name}: {e}")))?;
    let text = decode_source(&name, bytes).map_err(|e| LoadError::of(&e))?;
    load_text(&name, &text, over, cache)
}

/// Compiles `text` (the `.vm` format where [`is_vm`](crate::compile::is_vm)
/// says so, else the `.imp` language), applies the overrides and chooses
/// the bound.
pub fn load_text(name: &str, text: &str, over: &Overrides, cache: &mut BoundCache) -> Result<Loaded, LoadError> {
    let start = Instant::now();
    let mut surface = compile_named_with(name, text, &over.inputs).map_err(|d| LoadError::at(name, text, &d))?;
    if let Some(message) = surface.unknown_param(name, &over.inputs) {
        return Err(LoadError::plain(format!("error: {message}")));
    }
    surface.camera = over
        .camera
        .apply(surface.camera)
        .map_err(|m| LoadError::plain(format!("error: {m}")))?;
    if let Some(b) = over.bounds {
        surface.bounds = b;
    }
    let compile_s = start.elapsed().as_secs_f64();
    let start = Instant::now();
    // What the bound depends on: the bound tape without its params' values
    // (a bound over their ranges is the same at every value), so stepping a
    // ranged param keeps it.
    let tape = surface.bound_tape();
    let lows: Vec<f64> = tape.params().iter().map(|p| p.low).collect();
    let key = format!("{:?} {:?}", tape.with_param_values(&lows), surface.bounds);
    if key != cache.key {
        let opts = SearchOptions {
            tolerance: 1.05,
            max_cells: 20_000,
            time_limit: BOUND_BUDGET,
            ..SearchOptions::default()
        };
        let b = surface.automatic_bound(opts);
        *cache = BoundCache {
            key,
            bound: b.for_tracing(),
            culprit: b.culprit.map(|(_, span)| span),
            sampled: b.sampled,
        };
    }
    let bound_s = start.elapsed().as_secs_f64();
    // A bound by hand comes first, as for `imp render`, which also warns
    // where it is below the automatic one (it may then leave holes).
    if let Some(l) = over.lipschitz.or(surface.lipschitz) {
        let warning = cache
            .bound
            .filter(|&a| crate::lipschitz::below(l, a))
            .map(|a| crate::compile::low_bound_warning("the bound", l, "the automatic bound", a));
        return Ok(Loaded {
            surface,
            lipschitz: l,
            compile_s,
            bound_s,
            warning,
        });
    }
    match cache.bound {
        Some(l) => Ok(Loaded {
            surface,
            lipschitz: l,
            compile_s,
            bound_s,
            warning: None,
        }),
        None => {
            let advice = format!(
                "{} ({})",
                bound_advice(name, text),
                bound_floor_note(&surface, cache.sampled)
            );
            Err(match cache.culprit {
                Some(span) => LoadError::at(
                    name,
                    text,
                    &Diagnostic::new(
                        span,
                        format!("the automatic Lipschitz bound is unbounded here: {advice}"),
                    ),
                ),
                None => LoadError::plain(format!("{name}: the automatic Lipschitz bound is unbounded: {advice}")),
            })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_good_file_loads_with_a_bound() {
        let mut cache = BoundCache::default();
        let l = load_text(
            "s.imp",
            "surface x^2 + y^2 + z^2 - 1;",
            &Overrides::default(),
            &mut cache,
        )
        .unwrap();
        assert!(l.lipschitz.is_finite() && l.lipschitz >= 2.0 * 3f64.sqrt() * 2.0 * 0.99);
        let l = load_text(
            "s.imp",
            "surface length(p) - 1; lipschitz 1;",
            &Overrides::default(),
            &mut cache,
        )
        .unwrap();
        assert_eq!(l.lipschitz, 1.0);
    }

    #[test]
    fn the_bound_is_reused_only_for_the_same_function_and_box() {
        let mut cache = BoundCache::default();
        let sphere = "surface x^2 + y^2 + z^2 - 1;";
        let first = load_text("s.imp", sphere, &Overrides::default(), &mut cache)
            .unwrap()
            .lipschitz;
        assert_eq!(cache.bound, Some(first));
        cache.bound = Some(123.0);
        let mut load = |text: &str, bounds: Option<Bounds>| {
            let over = Overrides {
                bounds,
                ..Overrides::default()
            };
            load_text("s.imp", text, &over, &mut cache).unwrap().lipschitz
        };
        assert_eq!(load(&format!("{sphere} color [1, 0, 0]; # new colour"), None), 123.0);
        let wider = Bounds {
            lo: [-4.0; 3],
            hi: [4.0; 3],
        };
        assert!(load(sphere, Some(wider)) > 1.8 * first, "a larger box: a new bound");
        let steeper = load("surface 3 * (x^2 + y^2 + z^2) - 1;", None);
        assert!(steeper > 2.5 * first && steeper != 123.0, "{first} -> {steeper}");
    }

    #[test]
    fn a_lipschitz_override_comes_first() {
        let mut cache = BoundCache::default();
        let over = Overrides {
            lipschitz: Some(3.5),
            ..Overrides::default()
        };
        let l = load_text("s.imp", "surface length(p) - 1; lipschitz 1;", &over, &mut cache).unwrap();
        assert_eq!((l.lipschitz, l.warning), (3.5, None));
        // Below the automatic bound, as `imp render` does: a warning.
        let low = load_text(
            "s.imp",
            "surface 3 * length(p) - 1; lipschitz 1;",
            &Overrides::default(),
            &mut cache,
        )
        .unwrap();
        assert_eq!(low.lipschitz, 1.0);
        assert!(
            low.warning
                .as_deref()
                .is_some_and(|w| w.contains("below the automatic bound (3")),
            "{:?}",
            low.warning
        );
        // A .vm field whose automatic bound is unbounded (a step) loads with one, and not without.
        let step = "x var-x\ny var-y\nf floor x\ng add f y\n";
        assert_eq!(load_text("s.vm", step, &over, &mut cache).unwrap().lipschitz, 3.5);
        let e = load_text("s.vm", step, &Overrides::default(), &mut cache)
            .err()
            .expect("unbounded");
        assert!(e.message.contains("--lipschitz"), "{}", e.message);
        // floor(x) + y: where it does not jump, |grad f| is 1.
        assert!(
            e.message.contains("|grad f| reaches 1.0000 at sampled points"),
            "{}",
            e.message
        );
        assert!(
            !e.message.contains("statement"),
            "a .vm file cannot hold one: {}",
            e.message
        );
        let e = load_text("s.imp", "surface sqrt(abs(x)) + y;", &Overrides::default(), &mut cache)
            .err()
            .expect("unbounded");
        assert!(e.message.contains("add a `lipschitz` statement"), "{}", e.message);
    }

    #[test]
    fn errors_point_at_the_source() {
        let e = load_text(
            "bad.imp",
            "surface x +;\n",
            &Overrides::default(),
            &mut BoundCache::default(),
        )
        .err()
        .unwrap();
        assert!(e.message.starts_with("bad.imp:1:"), "{}", e.message);
        assert!(e.message.contains('^'), "{}", e.message);
        assert!(e.line.starts_with("bad.imp:1:") && !e.line.contains('\n'), "{}", e.line);
        let e = load_file(
            Path::new("/nonexistent/x.imp"),
            &Overrides::default(),
            &mut BoundCache::default(),
        )
        .err()
        .unwrap();
        assert!(e.line.contains("/nonexistent/x.imp"));
    }
}
