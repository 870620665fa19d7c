//! Loading a surface from a `.imp` or `.vm` file, or from stdin.

use super::{CliError, SurfaceArgs};
use crate::compile::{compile_named_with, Bounds, Inputs, Surface};
use crate::lang::decode_source;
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

/// Reads `path` (`-` for stdin) as source text ([`decode_source`]).
pub fn read_text(path: &str) -> Result<String, CliError> {
    let bytes = if path == "-" {
        let mut bytes = Vec::new();
        std::io::stdin()
            .read_to_end(&mut bytes)
            .map_err(|e| CliError::Io(format!("reading stdin: {e}")))?;
        bytes
    } else {
        std::fs::read(path).map_err(|e| CliError::Io(format!("{path}: {e}")))?
    };
    decode_source(path, bytes).map_err(|e| CliError::Source(Box::new(e)))
}

/// Compiles `text`, read from `name`: the `.vm` format where
/// [`is_vm`](crate::compile::is_vm) says so (a name ending in `.vm`, or
/// standard input by its content), else the `.imp` language, with the
/// time and parameters of `args`, whose bounds override the file's.
pub fn compile_text(name: &str, text: &str, args: &SurfaceArgs) -> Result<Loaded, CliError> {
    compile_with_inputs(name, text, args.bounds, &args.inputs())
}

/// [`compile_text`] with the time and parameters of `inputs`; a parameter
/// the file does not declare is an error.
pub fn compile_with_inputs(
    name: &str,
    text: &str,
    bounds: Option<Bounds>,
    inputs: &Inputs,
) -> Result<Loaded, CliError> {
    let mut surface =
        compile_named_with(name, text, inputs).map_err(|d| CliError::Source(Box::new(d.locate(name, text))))?;
    if let Some(message) = surface.unknown_param(name, inputs) {
        return Err(CliError::Usage(message));
    }
    if let Some(b) = bounds {
        surface.bounds = b;
    }
    Ok(Loaded {
        surface,
        name: name.to_string(),
        text: text.to_string(),
    })
}

/// Reads and compiles the file of `args`.
pub fn load(args: &SurfaceArgs) -> Result<Loaded, CliError> {
    let text = read_text(&args.file)?;
    compile_text(&args.file, &text, args)
}

/// Parses `X,Y,Z`: three finite numbers.
pub fn parse_point(s: &str) -> Result<[f64; 3], String> {
    finite_numbers(s, "a point is three", "X,Y,Z")
}

/// Parses `N` comma-separated finite numbers; an error says what they are
/// (`lead`, e.g. "a point is three", and their names).
pub fn finite_numbers<const N: usize>(s: &str, lead: &str, names: &str) -> Result<[f64; N], String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|t| t.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| format!("{lead} numbers {names}, found `{s}`"))?;
    match <[f64; N]>::try_from(v) {
        Ok(a) if a.iter().all(|c| c.is_finite()) => Ok(a),
        _ => Err(format!("{lead} finite numbers {names}, found `{s}`")),
    }
}

/// Parses `--fov`: degrees strictly between 0 and 180.
pub fn parse_fov(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(d) if d > 0.0 && d < 180.0 => Ok(d),
        _ => Err(format!("the field of view is degrees between 0 and 180, found `{s}`")),
    }
}

/// Parses `--ortho`: a finite positive half height.
pub fn parse_ortho(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(h) if h > 0.0 && h.is_finite() => Ok(h),
        _ => Err(format!(
            "the orthographic half height must be a finite positive number, found `{s}`"
        )),
    }
}

/// Parses `--time`: a finite number.
pub fn parse_time(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(t) if t.is_finite() => Ok(t),
        _ => Err(format!("the time must be a finite number, found `{s}`")),
    }
}

/// Parses `NAME=VALUE` of `--param`.
pub fn parse_param(s: &str) -> Result<(String, f64), String> {
    let (name, value) = s
        .split_once('=')
        .ok_or_else(|| format!("a parameter is NAME=VALUE, e.g. r=0.4, found `{s}`"))?;
    let name = name.trim();
    let is_name = name.starts_with(|c: char| c.is_ascii_alphabetic() || c == '_')
        && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
    if !is_name {
        return Err(format!(
            "a parameter's name is a name of the file, found `{name}` in `{s}`"
        ));
    }
    match value.trim().parse::<f64>() {
        Ok(v) if v.is_finite() => Ok((name.to_string(), v)),
        _ => Err(format!(
            "a parameter's value is a finite number, found `{}` in `{s}`",
            value.trim()
        )),
    }
}

/// Parses `WxH`.
pub fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("size must be WxH, e.g. 640x480, found `{s}`"))?;
    let n = |t: &str| {
        t.trim()
            .parse::<u32>()
            .map_err(|_| format!("size must be WxH with whole numbers, found `{s}`"))
    };
    Ok((n(w)?, n(h)?))
}

/// Parses `x0,y0,z0,x1,y1,z1`.
pub fn parse_bounds(s: &str) -> Result<Bounds, String> {
    let v: [f64; 6] = finite_numbers(s, "bounds must be six", "x0,y0,z0,x1,y1,z1")?;
    Bounds::new([v[0], v[1], v[2]], [v[3], v[4], v[5]])
}
