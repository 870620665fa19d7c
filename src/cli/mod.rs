//! The `imp` command line: a thin layer over the library.

/// `println!` for the commands' output: a closed pipe (a reader such as
/// `head` that has read enough) ends the output quietly, any other failed
/// write returns a [`CliError`] from the calling function.
macro_rules! outln {
    ($($arg:tt)*) => {
        $crate::cli::write_stdout(format_args!("{}\n", format_args!($($arg)*)))?
    };
}

/// `eprint!` for messages: stderr is the last place to report a failure,
/// so a failed write there is dropped.
macro_rules! errout {
    ($($arg:tt)*) => {
        $crate::cli::write_stderr(format_args!($($arg)*))
    };
}

/// `eprintln!` for messages, as [`errout`].
macro_rules! errln {
    ($($arg:tt)*) => {
        $crate::cli::write_stderr(format_args!("{}\n", format_args!($($arg)*)))
    };
}

mod animate;
mod bench;
mod check;
mod eval;
mod input;
mod merge;
mod mesh;
mod render;
mod view;

use crate::compile::Bounds;
use crate::lang::SourceError;
use clap::{Parser, Subcommand};
use std::io::Write;
use std::process::ExitCode;

/// Errors of the command line; each is printed to stderr with exit code 2.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    /// A malformed source file.
    #[error("{0}")]
    Source(Box<SourceError>),
    /// A file could not be read or written.
    #[error("error: {0}")]
    Io(String),
    /// Bad arguments or input data.
    #[error("error: {0}")]
    Usage(String),
    /// A message printed as it is.
    #[error("{0}")]
    Message(String),
    /// A panic: a bug in imp, never the input's fault.
    #[error("error: internal error (a bug in imp, please report it): {0}")]
    Internal(String),
}

/// imp: implicit surfaces with automatic Lipschitz bounds and a progressive tracer.
#[derive(Parser, Debug)]
#[command(name = "imp", version, about)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Report tape size, the automatic Lipschitz bound and how tight it is.
    Check(check::CheckArgs),
    /// Evaluate f (and its gradient) at points read from stdin.
    Eval(eval::EvalArgs),
    /// Print the bytecode tape.
    Tape(TapeArgs),
    /// Time batch evaluation of the tape.
    Bench(bench::BenchArgs),
    /// Render the surface to a PNG (progressive refinement or ray casting).
    Render(render::RenderArgs),
    /// Open a window showing the progressive render; follows the file as it is saved.
    View(view::ViewArgs),
    /// Join tiles rendered with `render --tile I/N` into the whole image.
    Merge(merge::MergeArgs),
    /// Render a PNG sequence over the time t and a turntable, and an animated PNG.
    Animate(animate::AnimateArgs),
    /// Write a watertight triangle mesh of the surface (STL, OBJ or PLY).
    Mesh(mesh::MeshArgs),
}

/// Options shared by every command that reads a surface.
#[derive(clap::Args, Debug, Clone)]
pub struct SurfaceArgs {
    /// A `.imp` file, a `.vm` tape, or `-` for stdin.
    pub file: String,
    /// Override the bounds box: x0,y0,z0,x1,y1,z1.
    #[arg(long, value_parser = input::parse_bounds, allow_hyphen_values = true)]
    pub bounds: Option<Bounds>,
    /// The time `t` of the file (default 0).
    #[arg(long, value_parser = input::parse_time, allow_hyphen_values = true)]
    pub time: Option<f64>,
    /// Set the file's `param NAME` to VALUE (repeatable).
    #[arg(long = "param", value_name = "NAME=VALUE", value_parser = input::parse_param, allow_hyphen_values = true)]
    pub params: Vec<(String, f64)>,
}

impl SurfaceArgs {
    /// The time and parameters given.
    pub fn inputs(&self) -> crate::compile::Inputs {
        crate::compile::Inputs {
            time: self.time.unwrap_or(0.0),
            params: self.params.clone(),
        }
    }
}

/// The camera on the command line (`render`, `animate`, `view`): the only
/// way to give a `.vm` tape one.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct CameraArgs {
    /// The camera's eye, X,Y,Z (replaces the file's).
    #[arg(long, value_name = "X,Y,Z", value_parser = input::parse_point, allow_hyphen_values = true)]
    pub eye: Option<[f64; 3]>,
    /// The point the camera looks at, X,Y,Z (default: the file's, else the box's centre).
    #[arg(long, value_name = "X,Y,Z", value_parser = input::parse_point, allow_hyphen_values = true)]
    pub target: Option<[f64; 3]>,
    /// The vertical field of view in degrees, strictly between 0 and 180.
    #[arg(long, value_name = "DEG", value_parser = input::parse_fov)]
    pub fov: Option<f64>,
    /// The direction that is up in the image, X,Y,Z (default: the file's, else +y).
    #[arg(long, value_name = "X,Y,Z", value_parser = input::parse_point, allow_hyphen_values = true)]
    pub up: Option<[f64; 3]>,
    /// An orthographic view (parallel rays) whose half height is H, in the
    /// surface's units (replaces the file's projection).
    #[arg(long, value_name = "H", value_parser = input::parse_ortho)]
    pub ortho: Option<f64>,
}

impl CameraArgs {
    /// The parts of the camera given.
    pub fn camera(&self) -> crate::compile::CameraOverride {
        crate::compile::CameraOverride {
            eye: self.eye,
            target: self.target,
            fov: self.fov,
            up: self.up,
            ortho: self.ortho,
        }
    }

    /// Replaces the parts of `surface`'s camera that are given.
    pub fn apply(&self, surface: &mut crate::compile::Surface) -> Result<(), CliError> {
        surface.camera = self.camera().apply(surface.camera).map_err(CliError::Usage)?;
        Ok(())
    }
}

#[derive(clap::Args, Debug)]
struct TapeArgs {
    #[command(flatten)]
    surface: SurfaceArgs,
}

/// A bound or gradient for a person: six decimals, or six significant
/// digits with an exponent where six decimals would show nothing or too much.
pub(crate) fn six_places(v: f64) -> String {
    if v == 0.0 || !v.is_finite() || (1e-3..1e12).contains(&v.abs()) {
        format!("{v:.6}")
    } else {
        format!("{v:.6e}")
    }
}

/// Writes to stdout (see [`outln`]).
pub(crate) fn write_stdout(text: std::fmt::Arguments) -> Result<(), CliError> {
    std::io::stdout().lock().write_fmt(text).or_else(closed_pipe_is_done)
}

/// A failed write to stdout as an error, except a closed pipe: the reader
/// wants no more, which is no failure of the command.
pub(crate) fn closed_pipe_is_done(e: std::io::Error) -> Result<(), CliError> {
    match e.kind() {
        std::io::ErrorKind::BrokenPipe => Ok(()),
        _ => Err(CliError::Io(format!("writing stdout: {e}"))),
    }
}

/// Writes to stderr (see [`errout`]).
pub(crate) fn write_stderr(text: std::fmt::Arguments) {
    let _ = std::io::stderr().lock().write_fmt(text);
}

/// A flag's number of seconds as a time limit: non-negative, and past what
/// a [`Duration`](std::time::Duration) holds (about 585 billion years),
/// none at all.
pub(crate) fn seconds_flag(flag: &str, value: Option<f64>) -> Result<Option<std::time::Duration>, CliError> {
    match value {
        Some(t) if t.is_nan() || t < 0.0 => Err(CliError::Usage(format!(
            "{flag} must be a non-negative number of seconds, found {}",
            crate::json::Number(t)
        ))),
        Some(t) => Ok(std::time::Duration::try_from_secs_f64(t).ok()),
        None => Ok(None),
    }
}

/// Checks `--lipschitz`: a positive finite number, if given.
pub(crate) fn check_lipschitz_flag(value: Option<f64>) -> Result<(), CliError> {
    match value {
        Some(l) if !(l.is_finite() && l > 0.0) => Err(CliError::Usage(format!(
            "--lipschitz must be a finite positive number, found {}",
            crate::json::Number(l)
        ))),
        _ => Ok(()),
    }
}

/// Runs the command line and returns the process exit code.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    // Compilation recurses along the bracket nesting (limited by the parser);
    // a large stack keeps deeply nested but legal files far from overflow.
    let worker = std::thread::Builder::new()
        .stack_size(256 << 20)
        .spawn(move || run(cli));
    let result = match worker {
        Ok(handle) => handle.join().unwrap_or_else(|panic| {
            let what = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "a panic".into());
            Err(CliError::Internal(what))
        }),
        Err(e) => Err(CliError::Io(format!("cannot start: {e}"))),
    };
    match result {
        Ok(code) => ExitCode::from(code),
        Err(e) => {
            errln!("{e}");
            ExitCode::from(2)
        }
    }
}

fn run(cli: Cli) -> Result<u8, CliError> {
    match cli.command {
        Command::Check(a) => check::run(a),
        Command::Eval(a) => eval::run(a),
        Command::Tape(a) => {
            let l = input::load(&a.surface)?;
            write_stdout(format_args!("{}", l.surface.tape.disassemble()))?;
            Ok(0)
        }
        Command::Bench(a) => bench::run(a),
        Command::Render(a) => render::run(a),
        Command::View(a) => view::run(a),
        Command::Merge(a) => merge::run(a),
        Command::Animate(a) => animate::run(a),
        Command::Mesh(a) => mesh::run(a),
    }
}
