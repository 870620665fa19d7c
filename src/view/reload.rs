//! Following the file: polling its modification time, and loading new
//! versions on a thread of their own so that the window never waits.

use super::load::{load_file, BoundCache, LoadError, Loaded, Overrides};
use crate::compile::Inputs;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{channel, Receiver, Sender};
use std::thread::JoinHandle;
use std::time::SystemTime;

/// What identifies a version of the file: modification time and length.
type Stamp = (SystemTime, u64);

fn stamp(path: &Path) -> Option<Stamp> {
    let m = std::fs::metadata(path).ok()?;
    Some((m.modified().ok()?, m.len()))
}

/// Notices when a file changes, by polling its metadata (cheap enough to do
/// every frame).
pub struct Watcher {
    path: PathBuf,
    last: Option<Stamp>,
}

impl Watcher {
    /// Watches `path`, taking its current state as seen.
    pub fn new(path: &Path) -> Self {
        Self {
            path: path.to_path_buf(),
            last: stamp(path),
        }
    }

    /// The new modification time if the file changed since the last call. A file
    /// that is missing (e.g. between an editor's delete and rename) or empty (e.g.
    /// truncated, about to be written) is not a change.
    pub fn poll(&mut self) -> Option<SystemTime> {
        let now = stamp(&self.path).filter(|s| s.1 > 0)?;
        (self.last != Some(now)).then(|| {
            self.last = Some(now);
            now.0
        })
    }
}

/// The outcome of loading one version of the file.
pub struct Reloaded {
    /// The surface, or why it could not be loaded.
    pub result: Result<Loaded, LoadError>,
    /// When that version was saved (its modification time).
    pub saved: SystemTime,
}

/// A load to do: the version saved at `saved`, with `inputs`.
struct Request {
    saved: SystemTime,
    inputs: Inputs,
}

/// A thread that loads the file on request. Dropping it stops the thread.
pub struct Loader {
    tx: Option<Sender<Request>>,
    rx: Receiver<Reloaded>,
    handle: Option<JoinHandle<()>>,
}

impl Loader {
    /// Starts the thread for `path` with the command line's overrides, and
    /// the bound of the version already loaded.
    pub fn spawn(path: &Path, over: Overrides, mut cache: BoundCache) -> std::io::Result<Self> {
        let (tx, requests) = channel::<Request>();
        let (results, rx) = channel();
        let path = path.to_path_buf();
        let handle = std::thread::Builder::new()
            .name("imp-view-load".into())
            .spawn(move || {
                while let Ok(mut request) = requests.recv() {
                    // Only the newest version matters.
                    while let Ok(r) = requests.try_recv() {
                        request = r;
                    }
                    let (saved, over) = (
                        request.saved,
                        Overrides {
                            inputs: request.inputs,
                            ..over.clone()
                        },
                    );
                    // A bug in loading must not stop the window following
                    // the file: it is reported as this version's error.
                    let load = std::panic::AssertUnwindSafe(|| load_file(&path, &over, &mut cache));
                    let result = std::panic::catch_unwind(load).unwrap_or_else(|_| {
                        Err(LoadError::plain(format!(
                            "{}: internal error while loading (a bug in imp; please report it)",
                            path.display()
                        )))
                    });
                    // An error in a version already replaced (e.g. read while being
                    // written) is not worth reporting: the newer one comes next.
                    if result.is_err() && stamp(&path).is_some_and(|s| s.0 != saved) {
                        continue;
                    }
                    if results.send(Reloaded { result, saved }).is_err() {
                        return;
                    }
                }
            })?;
        Ok(Self {
            tx: Some(tx),
            rx,
            handle: Some(handle),
        })
    }

    /// Asks for the version saved at `saved` to be loaded with the time
    /// and parameters `inputs`.
    pub fn request(&self, saved: SystemTime, inputs: &Inputs) {
        if let Some(tx) = &self.tx {
            let _ = tx.send(Request {
                saved,
                inputs: inputs.clone(),
            });
        }
    }

    /// A finished load, if any.
    pub fn try_result(&self) -> Option<Reloaded> {
        self.rx.try_recv().ok()
    }
}

impl Drop for Loader {
    fn drop(&mut self) {
        self.tx = None;
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::{Duration, Instant};

    #[test]
    fn a_saved_file_is_noticed_and_reloaded() {
        let dir = std::env::temp_dir().join(format!("imp-view-reload-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("s.imp");
        std::fs::write(&path, "surface length(p) - 1; lipschitz 1;").unwrap();
        let mut w = Watcher::new(&path);
        assert_eq!(w.poll(), None);
        std::fs::write(&path, "surface length(p) - 1.5; lipschitz 1;\n").unwrap();
        let saved = w.poll().expect("a change");
        assert_eq!(w.poll(), None);
        let loader = Loader::spawn(&path, Overrides::default(), BoundCache::default()).unwrap();
        loader.request(saved, &Inputs::default());
        let start = Instant::now();
        let r = loop {
            if let Some(r) = loader.try_result() {
                break r;
            }
            assert!(start.elapsed() < Duration::from_secs(10));
            std::thread::sleep(Duration::from_millis(5));
        };
        assert_eq!(r.saved, saved);
        assert_eq!(r.result.ok().map(|l| l.lipschitz), Some(1.0));
        std::fs::write(&path, "").unwrap();
        assert_eq!(w.poll(), None, "an empty file is no change");
        std::fs::remove_file(&path).unwrap();
        assert_eq!(w.poll(), None, "a missing file is no change");
        let _ = std::fs::remove_dir(&dir);
    }
}
