//! The render thread: owns the surface being shown, drives its progressive
//! render pass by pass and publishes the latest frame for the window.

use super::load::Loaded;
use crate::render::{shading_of, ProgressiveRender, Rect, RenderOptions, Scene, TapeField};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{channel, Receiver, Sender, TryRecvError};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Frames are published this often while refining (measured from the start of
/// one publication to the next; plus the first full preview and the final image).
const PUBLISH_INTERVAL: Duration = Duration::from_millis(30);
/// The first frame waits for the full preview at most this long: with active
/// regions the samples outside them are held, so the full preview may come late.
const FIRST_FRAME_WAIT: Duration = Duration::from_millis(100);

/// Everything one render needs.
pub struct Setup {
    /// The surface and its bound.
    pub loaded: Arc<Loaded>,
    /// Camera, lights and colours.
    pub scene: Scene,
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Anti-aliasing factor (1: off).
    pub aa: u32,
    /// Active regions.
    pub regions: Vec<Rect>,
    /// Identifies the render in the frames it publishes.
    pub id: u64,
}

enum Cmd {
    /// Start over with this setup, until the flag is set.
    Render(Box<Setup>, Arc<AtomicBool>),
    /// Steer the current render.
    Regions(Vec<Rect>),
}

/// A frame as the window shows it.
#[derive(Clone, Debug)]
pub struct Shown {
    /// Pixels, 0RGB, row-major.
    pub pixels: Vec<u32>,
    /// The render it belongs to ([`Setup::id`]).
    pub id: u64,
    /// Passes run.
    pub pass: u64,
    /// Fraction of pixels finished, 0..=1.
    pub converged: f64,
    /// Seconds since that render started.
    pub elapsed_s: f64,
    /// Whether this is the final image.
    pub complete: bool,
}

/// What the thread hands to the window.
#[derive(Default)]
struct Latest {
    frame: Option<Shown>,
    error: Option<String>,
}

/// The render thread and its channels. Dropping it stops the thread.
pub struct Worker {
    tx: Option<Sender<Cmd>>,
    /// Stops the latest render (each render has its own flag, so that stopping
    /// one can never stop the next).
    cancel: Arc<AtomicBool>,
    latest: Arc<Mutex<Latest>>,
    handle: Option<JoinHandle<()>>,
}

fn lock(m: &Mutex<Latest>) -> MutexGuard<'_, Latest> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

impl Worker {
    /// Starts the thread (idle until the first [`render`](Self::render)).
    pub fn spawn() -> std::io::Result<Self> {
        let (tx, rx) = channel();
        let latest = Arc::new(Mutex::new(Latest::default()));
        let l = latest.clone();
        let handle = std::thread::Builder::new()
            .name("imp-view-render".into())
            .spawn(move || run(&rx, &l))?;
        Ok(Self {
            tx: Some(tx),
            cancel: Arc::new(AtomicBool::new(false)),
            latest,
            handle: Some(handle),
        })
    }

    /// Stops the current render as soon as possible and starts `setup`.
    pub fn render(&mut self, setup: Setup) {
        let cancel = Arc::new(AtomicBool::new(false));
        self.send(Cmd::Render(Box::new(setup), cancel.clone()));
        std::mem::replace(&mut self.cancel, cancel).store(true, Ordering::SeqCst);
    }

    /// Steers the current render (from its next pass on).
    pub fn set_regions(&self, regions: Vec<Rect>) {
        self.send(Cmd::Regions(regions));
    }

    fn send(&self, cmd: Cmd) {
        if let Some(tx) = &self.tx {
            // A failed send means the thread is gone; `alive` reports it.
            let _ = tx.send(cmd);
        }
    }

    /// The newest frame published since the last call, if any.
    pub fn take_frame(&self) -> Option<Shown> {
        lock(&self.latest).frame.take()
    }

    /// A render that could not start since the last call (e.g. a scene that is not finite).
    pub fn take_error(&self) -> Option<String> {
        lock(&self.latest).error.take()
    }

    /// False once the thread has ended (it only ends on its own by panicking).
    pub fn alive(&self) -> bool {
        self.handle.as_ref().is_some_and(|h| !h.is_finished())
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        self.tx = None;
        self.cancel.store(true, Ordering::SeqCst);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

/// The thread: waits for a setup, renders it until done or replaced.
fn run(rx: &Receiver<Cmd>, latest: &Mutex<Latest>) {
    let mut next: Option<(Box<Setup>, Arc<AtomicBool>)> = None;
    loop {
        let (setup, cancel) = match next.take() {
            Some(s) => s,
            None => match rx.recv() {
                Ok(Cmd::Render(s, c)) => (s, c),
                Ok(Cmd::Regions(_)) => continue,
                Err(_) => return,
            },
        };
        match render(&setup, cancel, rx, latest) {
            End::Replaced(s, c) => next = Some((s, c)),
            End::Finished => {}
            End::Gone => return,
        }
    }
}

/// How a render ended.
enum End {
    /// A new setup replaced it.
    Replaced(Box<Setup>, Arc<AtomicBool>),
    /// It finished, was stopped, or could not start.
    Finished,
    /// The window is gone.
    Gone,
}

/// Renders `setup` until it ends, publishing frames.
fn render(setup: &Setup, cancel: Arc<AtomicBool>, rx: &Receiver<Cmd>, latest: &Mutex<Latest>) -> End {
    let field = TapeField::new(&setup.loaded.surface);
    let mut opts = RenderOptions::new(setup.width, setup.height, setup.loaded.lipschitz);
    opts.aa = setup.aa;
    // The file's shadows and occlusion, in the final pass.
    (opts.shadows, opts.occlusion) = shading_of(&setup.loaded.surface, false, false, false);
    opts.regions = setup.regions.clone();
    opts.cancel = Some(cancel);
    // One round a pass: short passes keep steering and publishing responsive.
    opts.steps_per_pass = 1;
    let mut pr = match setup
        .scene
        .validate()
        .and_then(|_| ProgressiveRender::new(&field, &setup.scene, &opts))
    {
        Ok(pr) => pr,
        Err(e) => {
            lock(latest).error = Some(e.to_string());
            return End::Finished;
        }
    };
    let pixels = f64::from(setup.width) * f64::from(setup.height);
    let start = Instant::now();
    let mut last: Option<Instant> = None;
    let mut ready = false;
    loop {
        loop {
            match rx.try_recv() {
                Ok(Cmd::Render(s, c)) => return End::Replaced(s, c),
                Ok(Cmd::Regions(r)) => pr.set_regions(r),
                Err(TryRecvError::Empty) => break,
                Err(TryRecvError::Disconnected) => return End::Gone,
            }
        }
        let more = pr.step();
        if pr.is_stopped() {
            return End::Finished;
        }
        let first = !ready && (pr.preview_ready() || start.elapsed() >= FIRST_FRAME_WAIT);
        ready |= first;
        if !more || first || ready && last.is_none_or(|t| t.elapsed() >= PUBLISH_INTERVAL) {
            last = Some(Instant::now());
            let converged = pr.pixels_done() as f64 / pixels;
            let f = pr.frame();
            let shown = Shown {
                pixels: f
                    .image
                    .pixels()
                    .map(|p| u32::from(p[0]) << 16 | u32::from(p[1]) << 8 | u32::from(p[2]))
                    .collect(),
                id: setup.id,
                pass: f.pass,
                converged,
                elapsed_s: f.elapsed_s,
                complete: f.complete,
            };
            lock(latest).frame = Some(shown);
        }
        if !more {
            return End::Finished;
        }
    }
}
