//! `imp view`: a window that shows the progressive render as it refines and
//! follows the file as it is edited.
//!
//! Threads: the window loop (`window`) polls the file, handles input and
//! shows the latest frame at up to 60 frames per second; the render thread
//! (`worker`) owns the surface and drives its [`ProgressiveRender`]
//! pass by pass; the load thread (`reload`) compiles new versions of the
//! file, so neither compiling nor rendering ever holds up the window.
//!
//! [`ProgressiveRender`]: crate::render::ProgressiveRender

mod load;
mod orbit;
mod regions;
mod reload;
mod window;
mod worker;

use crate::compile::Bounds;
use std::path::PathBuf;
use std::time::Duration;

pub use window::run;

/// What to show and how.
#[derive(Clone, Debug)]
pub struct ViewOptions {
    /// The `.imp` (or `.vm`) file to show and follow.
    pub path: PathBuf,
    /// Overrides the file's bounds box.
    pub bounds: Option<Bounds>,
    /// Overrides the file's (or the automatic) Lipschitz bound.
    pub lipschitz: Option<f64>,
    /// The file's time and parameters.
    pub inputs: crate::compile::Inputs,
    /// The parts of the camera given on the command line.
    pub camera: crate::compile::CameraOverride,
    /// Window (and image) width.
    pub width: u32,
    /// Window (and image) height.
    pub height: u32,
    /// Close the window after this long.
    pub quit_after: Option<Duration>,
    /// Print timings to stderr: save-to-preview latency of each reload, the
    /// latency of camera moves, and the frame rate at exit.
    pub timings: bool,
}

/// Why the viewer could not run.
#[derive(Debug, thiserror::Error)]
pub enum ViewError {
    /// The file could not be loaded at start (the full message, with a caret for source errors).
    #[error("{0}")]
    Load(String),
    /// There is no display to open a window on.
    #[error("error: {0}")]
    NoDisplay(String),
    /// The window failed.
    #[error("error: {0}")]
    Window(String),
    /// Bad options.
    #[error("error: {0}")]
    Usage(String),
}

/// The keys, as H prints them.
pub const KEYS: &str = "\
imp view keys:
  drag            mark an active region (refined first); right-click or Esc clears regions
  shift/ctrl-drag orbit the camera
  arrows          orbit the camera
  + / - / wheel   zoom in / out
  R               reset to the file's camera
  A               toggle anti-aliasing (3x3 on silhouettes)
  [ / ]           step the time t back / on by 0.05
  P               select the file's next param
  , / .           step the selected param down / up (a twentieth of its range)
  S               save the current image as a PNG beside the file
  H               print this list
  Q               quit
Saving the file reloads it; errors keep the last good image.";
