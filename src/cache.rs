//! Work kept on disk between runs (`--cache DIR`): the automatic bound's
//! search and the grid of local bounds, which depend on the surface and the
//! image's size but not on the camera, the lights or the tile. The tiles of
//! one image, the frames of a turntable and re-renders with other lights
//! load them instead of computing them again.
//!
//! An entry is named by its kind and a 128-bit key: a hash of all it
//! depends on ([`key`]), the build of imp included. The file holds the key
//! again and ends with a checksum, so a stale, foreign or damaged file is a
//! miss, never a wrong entry. Files are written whole and renamed into
//! place, so runs side by side may share a directory.

use crate::tape::hash128;
use glam::DVec3;
use std::collections::HashMap;
use std::hash::Hash;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

/// The first bytes of an entry, with the format's version.
const MAGIC: &[u8; 8] = b"IMPCACH1";

/// The key of an entry that depends on `parts` (and on the build of imp).
pub fn key(parts: &impl Hash) -> u128 {
    hash128(&(parts, build_identity()))
}

/// The running program's identity (its version, and its executable's size
/// and time of change): another build of imp may compute other entries.
fn build_identity() -> (String, u64, u128) {
    let exe = std::env::current_exe().and_then(std::fs::metadata).ok();
    let size = exe.as_ref().map_or(0, std::fs::Metadata::len);
    let changed = exe
        .and_then(|m| m.modified().ok())
        .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
        .map_or(0, |d| d.as_nanos());
    (env!("CARGO_PKG_VERSION").to_string(), size, changed)
}

/// What a cache did for one entry of a run.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum CacheUse {
    /// No cache, or nothing to keep.
    Off,
    /// The entry was loaded.
    Loaded,
    /// The entry was computed and stored.
    Stored,
    /// The entry was computed, and storing it failed (the error's text).
    Failed(String),
}

impl CacheUse {
    /// `off`, `loaded`, `stored` or `failed`, as stats report it.
    pub fn name(&self) -> &'static str {
        match self {
            CacheUse::Off => "off",
            CacheUse::Loaded => "loaded",
            CacheUse::Stored => "stored",
            CacheUse::Failed(_) => "failed",
        }
    }

    /// What storing gave: [`CacheUse::Stored`] or [`CacheUse::Failed`].
    pub fn of_store(result: std::io::Result<()>) -> CacheUse {
        match result {
            Ok(()) => CacheUse::Stored,
            Err(e) => CacheUse::Failed(e.to_string()),
        }
    }
}

/// Entries held in memory, by kind and key.
type Held = Arc<Mutex<HashMap<(String, u128), Arc<Vec<u8>>>>>;

/// A directory of entries, or entries held in memory for the runs of one
/// process (the frames of an animation whose surface does not move).
#[derive(Clone, Debug)]
pub struct Cache {
    dir: PathBuf,
    held: Option<Held>,
}

impl Cache {
    /// The cache in `dir` (created when the first entry is stored).
    pub fn new(dir: impl Into<PathBuf>) -> Cache {
        Cache {
            dir: dir.into(),
            held: None,
        }
    }

    /// A cache in memory, for this process only.
    pub fn in_memory() -> Cache {
        Cache {
            dir: PathBuf::new(),
            held: Some(Held::default()),
        }
    }

    /// The directory (empty for a cache in memory).
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    fn path(&self, kind: &str, key: u128) -> PathBuf {
        self.dir.join(format!("{kind}-{key:032x}.bin"))
    }

    /// The bytes stored as `kind` under `key`, if the file is there, whole
    /// and of that key.
    pub fn load(&self, kind: &str, key: u128) -> Option<Entry> {
        if let Some(held) = &self.held {
            let held = held.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
            let bytes = held.get(&(kind.to_string(), key))?.clone();
            let end = bytes.len();
            return Some(Entry { bytes, start: 0, end });
        }
        // A regular file only: a FIFO or a device there would block or
        // never end.
        let path = self.path(kind, key);
        std::fs::metadata(&path).ok().filter(std::fs::Metadata::is_file)?;
        let bytes = std::fs::read(path).ok()?;
        let (body, sum) = bytes.split_at_checked(bytes.len().checked_sub(16)?)?;
        (u128::from_le_bytes(sum.try_into().ok()?) == hash128(&body)).then_some(())?;
        let mut r = Reader::new(body);
        (r.take(8)? == MAGIC && r.u128()? == key).then_some(())?;
        let (start, end) = (r.at, body.len());
        Some(Entry {
            bytes: Arc::new(bytes),
            start,
            end,
        })
    }

    /// Stores `payload` as `kind` under `key`, atomically (a file of its own
    /// renamed into place: runs that store the same key write the same
    /// bytes). Errors are the caller's to report.
    pub fn store(&self, kind: &str, key: u128, payload: &[u8]) -> std::io::Result<()> {
        if let Some(held) = &self.held {
            let mut held = held.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
            held.insert((kind.to_string(), key), Arc::new(payload.to_vec()));
            return Ok(());
        }
        let mut w = Writer::default();
        w.bytes.extend_from_slice(MAGIC);
        w.u128(key);
        w.bytes.extend_from_slice(payload);
        let sum = hash128(&w.bytes.as_slice());
        w.u128(sum);
        if self.dir.exists() && !self.dir.is_dir() {
            return Err(std::io::Error::other("it is not a directory"));
        }
        std::fs::create_dir_all(&self.dir)?;
        let path = self.path(kind, key);
        let tmp = temp_beside(&path);
        std::fs::write(&tmp, &w.bytes)
            .and_then(|()| std::fs::rename(&tmp, &path))
            .inspect_err(|_| {
                let _ = std::fs::remove_file(&tmp);
            })
    }
}

/// The payload of an entry as loaded (not copied out of the file's bytes).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Entry {
    bytes: Arc<Vec<u8>>,
    start: usize,
    end: usize,
}

impl Entry {
    /// The bytes stored.
    pub fn payload(&self) -> &[u8] {
        &self.bytes[self.start..self.end]
    }
}

/// A name beside `path` that no other process writes.
fn temp_beside(path: &Path) -> PathBuf {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.subsec_nanos());
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(format!(".{}.{nanos}.tmp", std::process::id()));
    path.with_file_name(name)
}

/// Little-endian bytes of an entry.
#[derive(Default)]
pub struct Writer {
    bytes: Vec<u8>,
}

impl Writer {
    /// What was written.
    pub fn into_bytes(self) -> Vec<u8> {
        self.bytes
    }
    /// A byte.
    pub fn u8(&mut self, x: u8) {
        self.bytes.push(x);
    }
    /// A word.
    pub fn u64(&mut self, x: u64) {
        self.bytes.extend_from_slice(&x.to_le_bytes());
    }
    fn u128(&mut self, x: u128) {
        self.bytes.extend_from_slice(&x.to_le_bytes());
    }
    /// A float, bit for bit.
    pub fn f64(&mut self, x: f64) {
        self.u64(x.to_bits());
    }
    /// A single-precision float, bit for bit.
    pub fn f32(&mut self, x: f32) {
        self.bytes.extend_from_slice(&x.to_le_bytes());
    }
    /// A point.
    pub fn vec3(&mut self, v: DVec3) {
        for x in v.to_array() {
            self.f64(x);
        }
    }
    /// Bytes with their length.
    pub fn bytes(&mut self, b: &[u8]) {
        self.u64(b.len() as u64);
        self.bytes.extend_from_slice(b);
    }
    /// Words with their count.
    pub fn words(&mut self, w: impl ExactSizeIterator<Item = u64>) {
        self.u64(w.len() as u64);
        w.for_each(|x| self.u64(x));
    }
    /// The room for `n` more bytes.
    pub fn reserve(&mut self, n: usize) {
        self.bytes.reserve(n);
    }
}

/// Reads what a [`Writer`] wrote; `None` at a short or malformed read.
pub struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    /// A reader from the start of `bytes`.
    pub fn new(bytes: &'a [u8]) -> Reader<'a> {
        Reader { bytes, at: 0 }
    }
    /// The next `n` bytes.
    pub fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        let end = self.at.checked_add(n).filter(|&e| e <= self.bytes.len())?;
        let b = &self.bytes[self.at..end];
        self.at = end;
        Some(b)
    }
    /// Whether every byte was read.
    pub fn at_end(&self) -> bool {
        self.at == self.bytes.len()
    }
    /// A byte.
    pub fn u8(&mut self) -> Option<u8> {
        self.take(1).map(|b| b[0])
    }
    /// A word.
    pub fn u64(&mut self) -> Option<u64> {
        Some(u64::from_le_bytes(self.take(8)?.try_into().ok()?))
    }
    fn u128(&mut self) -> Option<u128> {
        Some(u128::from_le_bytes(self.take(16)?.try_into().ok()?))
    }
    /// A float.
    pub fn f64(&mut self) -> Option<f64> {
        self.u64().map(f64::from_bits)
    }
    /// A single-precision float.
    pub fn f32(&mut self) -> Option<f32> {
        Some(f32::from_le_bytes(self.take(4)?.try_into().ok()?))
    }
    /// A point.
    pub fn vec3(&mut self) -> Option<DVec3> {
        Some(DVec3::new(self.f64()?, self.f64()?, self.f64()?))
    }
    /// A count of items of `each` bytes that the rest can hold.
    pub fn count(&mut self, each: usize) -> Option<usize> {
        let n = usize::try_from(self.u64()?).ok()?;
        (n.checked_mul(each)? <= self.bytes.len() - self.at).then_some(n)
    }
    /// Bytes with their length.
    pub fn bytes(&mut self) -> Option<Vec<u8>> {
        let n = self.count(1)?;
        self.take(n).map(<[u8]>::to_vec)
    }
    /// Words with their count.
    pub fn words(&mut self) -> Option<Vec<u64>> {
        let n = self.count(8)?;
        (0..n).map(|_| self.u64()).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A fresh directory for one test.
    pub(crate) fn tempdir(tag: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("imp-cache-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("creates");
        dir
    }

    #[test]
    fn an_entry_loads_only_whole_and_under_its_key() {
        let dir = tempdir("entry");
        let cache = Cache::new(&dir);
        let payload: Vec<u8> = (0..200u32).map(|i| (i * 7) as u8).collect();
        let k = key(&"one");
        assert_ne!(k, key(&"two"));
        assert!(cache.load("x", k).is_none());
        cache.store("x", k, &payload).expect("stores");
        assert_eq!(cache.load("x", k).as_ref().map(Entry::payload), Some(&payload[..]));
        assert!(cache.load("y", k).is_none(), "another kind");
        let path = cache.path("x", k);
        let whole = std::fs::read(&path).expect("reads");
        // Cut short anywhere, or with any byte changed.
        for cut in [0, 7, 8, 24, 100, whole.len() - 1] {
            std::fs::write(&path, &whole[..cut]).expect("writes");
            assert!(cache.load("x", k).is_none(), "cut at {cut}");
        }
        for at in [0, 9, 30, 150, whole.len() - 3] {
            let mut bad = whole.clone();
            bad[at] ^= 0x5a;
            std::fs::write(&path, &bad).expect("writes");
            assert!(cache.load("x", k).is_none(), "byte {at} changed");
        }
        // A whole file under another key's name.
        let other = key(&"two");
        std::fs::write(cache.path("x", other), &whole).expect("writes");
        assert!(cache.load("x", other).is_none());
        std::fs::write(&path, &whole).expect("writes");
        assert_eq!(cache.load("x", k).as_ref().map(Entry::payload), Some(&payload[..]));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_device_or_a_directory_in_an_entrys_place_is_a_miss() {
        let dir = tempdir("special");
        let cache = Cache::new(&dir);
        let k = key(&"special");
        std::os::unix::fs::symlink("/dev/zero", cache.path("x", k)).expect("links");
        assert!(cache.load("x", k).is_none(), "/dev/zero is read whole");
        let d = key(&"dir");
        std::fs::create_dir(cache.path("x", d)).expect("creates");
        assert!(cache.load("x", d).is_none());
        // A cache directory that is a file says so.
        let file = Cache::new(dir.join("file"));
        std::fs::write(dir.join("file"), "").expect("writes");
        let e = file.store("x", k, b"abc").unwrap_err();
        assert!(e.to_string().contains("not a directory"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_cache_in_memory_is_shared_by_its_clones() {
        let cache = Cache::in_memory();
        let other = cache.clone();
        let k = key(&"m");
        assert!(cache.load("x", k).is_none());
        other.store("x", k, b"abc").expect("stores");
        assert_eq!(cache.load("x", k).as_ref().map(Entry::payload), Some(&b"abc"[..]));
        assert!(cache.load("y", k).is_none());
        assert!(Cache::in_memory().load("x", k).is_none(), "another cache");
    }
}
