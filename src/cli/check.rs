//! `imp check`: how big the tape is and how good its Lipschitz bound is.

use super::input::load;
use super::{CliError, SurfaceArgs};
use crate::compile::RangeBound;
use crate::json::{Json, Number};
use crate::lang::{Diagnostic, Span};
use crate::lipschitz::{SearchOptions, SAMPLES};

/// Jet cost units (cells times the tape's cost per jet) of `imp check`'s
/// search: noise fields end by these, everything else by its 400 000 cells
/// or by converging. Cells and units, not time, end it, so it reports the
/// same bound on every machine and every run.
const CHECK_UNITS: f64 = 8.0e7;

/// The time after which the search stops anyway (a tape whose jets cost far
/// more than their units say), with a warning: a safety net far beyond what
/// the budget takes, since a bound that time ended differs between runs.
const CHECK_BACKSTOP: std::time::Duration = std::time::Duration::from_secs(120);

/// Arguments of `imp check`.
#[derive(clap::Args, Debug)]
pub struct CheckArgs {
    #[command(flatten)]
    surface: SurfaceArgs,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
    /// Random samples for the empirical max |grad f| (at most 2^26).
    #[arg(long, default_value_t = SAMPLES)]
    samples: usize,
}

/// Most `--samples`: a minute or so on a short tape.
const MAX_SAMPLES: usize = 1 << 26;

/// `{"error": {"message", and for a source error "file", "line", "column",
/// "line_text"}}`.
fn error_json(e: &CliError) -> Json {
    let fields = match e {
        CliError::Source(s) => vec![
            ("message", Json::Str(s.message.clone())),
            ("file", Json::Str(s.file.clone())),
            ("line", Json::Num(s.line as f64)),
            ("column", Json::Num(s.column as f64)),
            ("line_text", Json::Str(s.line_text.clone())),
        ],
        CliError::Io(m) | CliError::Usage(m) | CliError::Message(m) | CliError::Internal(m) => {
            vec![("message", Json::Str(m.clone()))]
        }
    };
    Json::obj([("error", Json::obj(fields))])
}

/// Exit 0 when the bound in force covers the sampled gradient, 1 when it
/// does not (or there is none), 2 on errors.
pub fn run(a: CheckArgs) -> Result<u8, CliError> {
    if a.samples > MAX_SAMPLES {
        return Err(CliError::Usage(format!(
            "--samples must be at most {MAX_SAMPLES}, found {}",
            a.samples
        )));
    }
    let l = match load(&a.surface) {
        Ok(l) => l,
        Err(e) => {
            if a.json {
                // Scripts reading the JSON get the error too (exit 2 still).
                outln!("{}", error_json(&e));
            }
            return Err(e);
        }
    };
    let s = &l.surface;
    let (lo, hi) = (s.bounds.lo, s.bounds.hi);
    let opts = SearchOptions {
        max_units: CHECK_UNITS,
        time_limit: CHECK_BACKSTOP,
        ..SearchOptions::default()
    };
    let bound = s.automatic_bound(opts);
    if bound.timed_out {
        errln!("{}", super::render::backstop_warning(CHECK_BACKSTOP, bound.cells));
    }
    if let Some(note) = s.range_note(&l.name, &l.text) {
        errln!("{note}");
    }
    let sample = s.sampled_gradients(a.samples, bound.sampled);
    let sampled = sample.max;
    if sample.defined == 0 {
        errln!("{}", crate::compile::UNDEFINED_WARNING);
    }
    let in_force = s.lipschitz.or(bound.value);
    let ratio = in_force.map(|l| if sampled > 0.0 { l / sampled } else { f64::INFINITY });
    // Sampled gradients carry float rounding: a bound equal to the true
    // maximum may sit an ulp or two below a sample.
    let sound = in_force.is_some_and(|l| !crate::lipschitz::below(l, sampled));
    let at = |span: Span, message: &str| Diagnostic::new(span, message).locate(&l.name, &l.text);
    let culprit = bound
        .culprit
        .map(|(_, span)| (span, at(span, "the automatic bound is unbounded here")));
    if a.json {
        let j = Json::obj([
            ("file", Json::Str(l.name.clone())),
            ("lipschitz", Json::opt(bound.value)),
            ("lipschitz_declared", Json::opt(s.lipschitz)),
            ("lipschitz_in_force", Json::opt(in_force)),
            ("empirical_max_gradient", Json::Num(sampled)),
            ("defined_samples", Json::Num(sample.defined as f64)),
            ("samples", Json::Num(sample.samples as f64)),
            ("ratio", Json::opt(ratio)),
            ("sound", Json::Bool(sound)),
            ("unbounded", Json::Bool(bound.value.is_none())),
            (
                "unbounded_at",
                culprit.as_ref().map_or(Json::Null, |(span, c)| {
                    // `end_column` is one past the span's last character.
                    let end = at(Span::new(span.end, span.end), "");
                    Json::obj([
                        ("line", Json::Num(c.line as f64)),
                        ("column", Json::Num(c.column as f64)),
                        ("end_line", Json::Num(end.line as f64)),
                        ("end_column", Json::Num(end.column as f64)),
                        (
                            "text",
                            Json::Str(l.text.get(span.start..span.end).unwrap_or_default().to_string()),
                        ),
                        ("line_text", Json::Str(c.line_text.clone())),
                    ])
                }),
            ),
            ("tape_ops", Json::Num(s.tape.len() as f64)),
            ("registers", Json::Num(s.tape.registers() as f64)),
            ("bounds", Json::obj([("lo", Json::nums(&lo)), ("hi", Json::nums(&hi))])),
            ("cells", Json::Num(bound.cells as f64)),
            ("converged", Json::Bool(bound.converged)),
            ("timed_out", Json::Bool(bound.timed_out)),
            ("time", Json::Num(a.surface.time.unwrap_or(0.0))),
            ("params", s.params_json()),
            ("bound_params", s.bound_params_json()),
        ]);
        outln!("{j}");
    } else {
        outln!("{}: {} ops, {} registers", l.name, s.tape.len(), s.tape.registers());
        outln!("bounds      {:?} .. {:?}", lo, hi);
        match bound.value {
            Some(v) => outln!(
                "automatic   {} ({} cells{})",
                super::six_places(v),
                bound.cells,
                match (bound.converged, bound.timed_out) {
                    (true, _) => ", converged",
                    (false, false) => ", budget reached",
                    (false, true) => ", stopped by time",
                }
            ),
            None => outln!("automatic   unbounded"),
        }
        let ranges: Vec<String> = s
            .params
            .iter()
            .filter_map(|p| {
                p.range
                    .map(|(lo, hi)| format!("{} in [{}, {}]", p.name, Number(lo), Number(hi)))
            })
            .collect();
        if matches!(s.range_bound, RangeBound::Tape(_)) {
            outln!("over        {} (one bound for every value)", ranges.join(", "));
        }
        if let Some((_, c)) = &culprit {
            outln!("{c}");
        }
        match s.lipschitz {
            Some(d) => outln!("declared    {}", crate::json::Number(d)),
            None => outln!("declared    none"),
        }
        outln!(
            "sampled     {} (max |grad f| from {} samples + local refinement)",
            super::six_places(sampled),
            a.samples
        );
        if sample.defined < sample.samples {
            outln!(
                "defined     at {} of {} samples (f is NaN at the rest)",
                sample.defined,
                sample.samples
            );
        }
        if let Some(r) = ratio {
            outln!("ratio       {r:.4} (bound in force / sampled)");
        }
        match (in_force, sound) {
            (None, _) => outln!(
                "sound       no bound: {} to render",
                crate::compile::bound_advice(&l.name, &l.text)
            ),
            (Some(_), true) => outln!("sound       yes"),
            (Some(_), false) => {
                outln!("sound       NO: the bound in force is below a sampled gradient; renders may have holes")
            }
        }
    }
    Ok(if sound { 0 } else { 1 })
}
