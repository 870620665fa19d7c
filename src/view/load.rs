//! Reading and compiling the viewed file, and choosing its Lipschitz bound.

use crate::compile::{compile_source, compile_vm, Bounds, Surface};
use crate::lang::Diagnostic;
use crate::lipschitz::{global_bound, SearchOptions};
use std::path::Path;
use std::time::{Duration, Instant};

/// Budget of the automatic bound on each load. A search cut short stays sound,
/// only looser (so refinement is a little slower): a short one keeps the time
/// from a save to the first new preview low.
const BOUND_BUDGET: Duration = Duration::from_millis(40);

/// A compiled surface ready to render.
pub struct Loaded {
    /// The surface.
    pub surface: Surface,
    /// The Lipschitz bound used to render it: the declared one, else the automatic one.
    pub lipschitz: f64,
    /// Seconds spent compiling.
    pub compile_s: f64,
    /// Seconds spent on the automatic bound (0 when declared).
    pub bound_s: f64,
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
    fn plain(message: String) -> Self {
        Self {
            line: message.clone(),
            message,
        }
    }

    fn at(name: &str, text: &str, d: &Diagnostic) -> Self {
        let e = d.locate(name, text);
        Self {
            line: format!("{}:{}:{}: {}", e.file, e.line, e.column, e.message),
            message: e.to_string(),
        }
    }
}

/// Reads `path` and loads it with [`load_text`].
pub fn load_file(path: &Path, bounds: Option<Bounds>) -> Result<Loaded, LoadError> {
    let name = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| LoadError::plain(format!("{name}: {e}")))?;
    load_text(&name, &text, bounds)
}

/// Compiles `text` (the `.vm` format when `name` ends in `.vm`, else the `.imp`
/// language), applies the `bounds` override and chooses the bound.
pub fn load_text(name: &str, text: &str, bounds: Option<Bounds>) -> Result<Loaded, LoadError> {
    let start = Instant::now();
    let compiled = if name.ends_with(".vm") {
        compile_vm(text)
    } else {
        compile_source(text)
    };
    let mut surface = compiled.map_err(|d| LoadError::at(name, text, &d))?;
    if let Some(b) = bounds {
        surface.bounds = b;
    }
    let compile_s = start.elapsed().as_secs_f64();
    if let Some(l) = surface.lipschitz {
        return Ok(Loaded {
            surface,
            lipschitz: l,
            compile_s,
            bound_s: 0.0,
        });
    }
    let start = Instant::now();
    let opts = SearchOptions {
        tolerance: 1.05,
        max_cells: 20_000,
        time_limit: BOUND_BUDGET,
        ..SearchOptions::default()
    };
    let b = global_bound(&surface.tape, surface.bounds.lo, surface.bounds.hi, opts);
    match b.value {
        Some(l) => Ok(Loaded {
            surface,
            lipschitz: l,
            compile_s,
            bound_s: start.elapsed().as_secs_f64(),
        }),
        None => {
            let what = "the automatic Lipschitz bound is unbounded here: add a `lipschitz` statement";
            Err(match b.culprit {
                Some((_, span)) => LoadError::at(name, text, &Diagnostic::new(span, what)),
                None => LoadError::plain(format!(
                    "{name}: the automatic Lipschitz bound is unbounded: add a `lipschitz` statement"
                )),
            })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_good_file_loads_with_a_bound() {
        let l = load_text("s.imp", "surface x^2 + y^2 + z^2 - 1;", None).unwrap();
        assert!(l.lipschitz.is_finite() && l.lipschitz >= 2.0 * 3f64.sqrt() * 2.0 * 0.99);
        let l = load_text("s.imp", "surface length(p) - 1; lipschitz 1;", None).unwrap();
        assert_eq!(l.lipschitz, 1.0);
    }

    #[test]
    fn errors_point_at_the_source() {
        let e = load_text("bad.imp", "surface x +;\n", None).err().unwrap();
        assert!(e.message.starts_with("bad.imp:1:"), "{}", e.message);
        assert!(e.message.contains('^'), "{}", e.message);
        assert!(e.line.starts_with("bad.imp:1:") && !e.line.contains('\n'), "{}", e.line);
        let e = load_file(Path::new("/nonexistent/x.imp"), None).err().unwrap();
        assert!(e.line.contains("/nonexistent/x.imp"));
    }
}
