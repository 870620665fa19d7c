//! Loading a surface from a `.imp` or `.vm` file, or from stdin.

use super::CliError;
use crate::compile::{compile_named, Bounds, Surface};
use std::io::Read;

/// A loaded surface with the name and text it came from.
pub struct Loaded {
    /// The compiled surface.
    pub surface: Surface,
    /// File name as given (`-` for stdin).
    pub name: String,
    /// The source text (for locating spans in messages).
    pub text: String,
}

/// Reads `path` (`-` for stdin) as text.
pub fn read_text(path: &str) -> Result<String, CliError> {
    if path == "-" {
        let mut s = String::new();
        std::io::stdin()
            .read_to_string(&mut s)
            .map_err(|e| CliError::Io(format!("reading stdin: {e}")))?;
        Ok(s)
    } else {
        std::fs::read_to_string(path).map_err(|e| CliError::Io(format!("{path}: {e}")))
    }
}

/// Compiles `text`, read from `name`: the `.vm` format when the name ends in
/// `.vm`, else the `.imp` language. `bounds` overrides the file's bounds.
pub fn compile_text(name: &str, text: &str, bounds: Option<Bounds>) -> Result<Loaded, CliError> {
    let mut surface = compile_named(name, text).map_err(|d| CliError::Source(Box::new(d.locate(name, text))))?;
    if let Some(b) = bounds {
        surface.bounds = b;
    }
    Ok(Loaded {
        surface,
        name: name.to_string(),
        text: text.to_string(),
    })
}

/// Reads and compiles `path`.
pub fn load(path: &str, bounds: Option<Bounds>) -> Result<Loaded, CliError> {
    let text = read_text(path)?;
    compile_text(path, &text, bounds)
}

/// Parses `x0,y0,z0,x1,y1,z1`.
pub fn parse_bounds(s: &str) -> Result<Bounds, String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|t| t.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| format!("bounds must be six numbers x0,y0,z0,x1,y1,z1, found `{s}`"))?;
    if v.len() != 6 || v.iter().any(|x| !x.is_finite()) {
        return Err(format!(
            "bounds must be six finite numbers x0,y0,z0,x1,y1,z1, found `{s}`"
        ));
    }
    let b = Bounds {
        lo: [v[0], v[1], v[2]],
        hi: [v[3], v[4], v[5]],
    };
    if (0..3).any(|i| b.lo[i] >= b.hi[i]) {
        return Err("bounds: every lower coordinate must be below the upper one".into());
    }
    Ok(b)
}
