//! `imp eval`: f (and its gradient) at points read from stdin.

use super::input::{compile_text, read_text};
use super::{CliError, SurfaceArgs};
use crate::eval::{GradEval, PointEval};
use crate::json::Number;
use std::io::{BufWriter, Write};

/// Arguments of `imp eval`.
#[derive(clap::Args, Debug)]
pub struct EvalArgs {
    #[command(flatten)]
    surface: SurfaceArgs,
    /// Also print the gradient: `f gx gy gz`.
    #[arg(long)]
    grad: bool,
    /// Read the points from this file instead of stdin.
    #[arg(long)]
    points: Option<String>,
}

/// Parses a line of three numbers.
fn point(line: &str) -> Option<[f64; 3]> {
    let mut it = line.split_whitespace().map(|w| w.parse::<f64>());
    let p = [it.next()?.ok()?, it.next()?.ok()?, it.next()?.ok()?];
    it.next().is_none().then_some(p)
}

/// With the surface on stdin too, the points are the trailing lines that are
/// three numbers each (no `.imp` statement is: every statement ends in `;`).
fn split_source_and_points(text: &str) -> (&str, &str) {
    let mut cut = text.len();
    let mut pos = text.len();
    for line in text.split_inclusive('\n').rev() {
        pos -= line.len();
        let t = line.trim();
        if t.is_empty() || point(t).is_some() {
            cut = pos;
        } else {
            break;
        }
    }
    (&text[..cut], &text[cut..])
}

/// Prints one line per point; exit 0, or 2 on a malformed line.
pub fn run(a: EvalArgs) -> Result<u8, CliError> {
    let (source, points, name) = match (a.surface.file.as_str(), a.points.as_deref()) {
        ("-", None | Some("-")) => {
            let all = read_text("-")?;
            let (s, p) = split_source_and_points(&all);
            (s.to_string(), p.to_string(), "-".to_string())
        }
        (f, pts) => (read_text(f)?, read_text(pts.unwrap_or("-"))?, f.to_string()),
    };
    let loaded = compile_text(&name, &source, &a.surface)?;
    let tape = &loaded.surface.tape;
    let mut values = PointEval::new(tape);
    let mut grads = GradEval::new(tape);
    let stdout = std::io::stdout();
    let mut out = BufWriter::new(stdout.lock());
    for (i, line) in points.lines().enumerate() {
        let t = line.trim();
        if t.is_empty() || t.starts_with('#') {
            continue;
        }
        let p = point(t).ok_or_else(|| {
            CliError::Usage(format!(
                "point line {}: expected three numbers `x y z`, found `{t}`",
                i + 1
            ))
        })?;
        let r = if a.grad {
            let g = grads.eval(p);
            // Where f is undefined, so is its gradient (the partials of
            // the defined parts are not f's).
            let d = if g.v.is_nan() { [f64::NAN; 3] } else { g.d };
            let [gx, gy, gz] = d.map(Number);
            writeln!(out, "{} {gx} {gy} {gz}", Number(g.v))
        } else {
            writeln!(out, "{}", Number(values.eval(p)))
        };
        if let Err(e) = r {
            return super::closed_pipe_is_done(e).map(|()| 0);
        }
    }
    out.flush().or_else(super::closed_pipe_is_done)?;
    Ok(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splits_source_from_trailing_points() {
        let (s, p) = split_source_and_points("surface x;\n1 2 3\n\n4 5 6\n");
        assert_eq!(s, "surface x;\n");
        assert_eq!(p, "1 2 3\n\n4 5 6\n");
    }
}
