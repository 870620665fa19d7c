//! `imp view`: a live, progressive preview window that follows the file.

use super::input::parse_size;
use super::{CliError, SurfaceArgs};
use crate::view::{ViewError, ViewOptions};
use std::path::PathBuf;

/// Arguments of `imp view`.
#[derive(clap::Args, Debug)]
pub struct ViewArgs {
    #[command(flatten)]
    surface: SurfaceArgs,
    /// Window size, WxH.
    #[arg(long, default_value = "640x480", value_parser = parse_size)]
    size: (u32, u32),
    /// Use this Lipschitz bound instead of the file's or the automatic one
    /// (which a `.vm` file with a step or a division by a coordinate may not
    /// have).
    #[arg(long, allow_hyphen_values = true)]
    lipschitz: Option<f64>,
    /// Close the window after this many seconds (for scripted demos and tests).
    #[arg(long, allow_hyphen_values = true)]
    quit_after: Option<f64>,
    /// Print the save-to-preview latency of each reload, the latency of camera
    /// moves and the frame rate to stderr.
    #[arg(long)]
    timings: bool,
    #[command(flatten)]
    camera: super::CameraArgs,
}

/// Runs the viewer; exit 0 when the window closes, 2 on errors.
pub fn run(a: ViewArgs) -> Result<u8, CliError> {
    if a.surface.file == "-" {
        return Err(CliError::Usage(
            "imp view follows a file as it is edited: give a file name, not `-`".into(),
        ));
    }
    let quit_after = super::seconds_flag("--quit-after", a.quit_after)?;
    super::check_lipschitz_flag(a.lipschitz)?;
    let opts = ViewOptions {
        path: PathBuf::from(&a.surface.file),
        bounds: a.surface.bounds,
        lipschitz: a.lipschitz,
        inputs: a.surface.inputs(),
        camera: a.camera.camera(),
        width: a.size.0,
        height: a.size.1,
        quit_after,
        timings: a.timings,
    };
    crate::view::run(opts).map_err(|e| match e {
        ViewError::Load(m) => CliError::Message(m),
        e => CliError::Message(e.to_string()),
    })?;
    Ok(0)
}
