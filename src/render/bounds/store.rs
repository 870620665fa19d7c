//! Grids of local bounds kept on disk (`--grid-cache DIR`), so that the
//! tiles of one image, the frames of a turntable and re-renders with other
//! lights or another camera load the grid instead of building it again.
//!
//! A grid is a function of the field, the global bound, the plan and the
//! build's options, and of the code that built it. Its file is named by a
//! 128-bit hash of all of these ([`GridKey`]) and holds the key again, so a
//! stale or foreign file is a miss, never a wrong grid. A loaded grid is the
//! built one bit for bit (a checksum ends the file: a damaged one is a
//! miss too), and it brings the counts of the work its build did
//! (evaluations, ops, prunes), which the render adds as if it had built it:
//! images and stats do not depend on the cache.

use crate::render::bounds::cell::CellFacts;
use crate::render::bounds::local::LocalBounds;
use crate::tape::hash128;
use glam::DVec3;
use std::path::{Path, PathBuf};

/// The first bytes of a grid file, with its format's version.
const MAGIC: &[u8; 8] = b"IMPGRID1";

/// What a grid depends on, hashed: see the module's doc.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct GridKey(pub u128);

impl GridKey {
    /// The key of the grid built for the field of key `field` with global
    /// bound `lipschitz` and the build's other settings `settings` (its
    /// plan, fine cells and pruning, in a fixed order).
    pub fn new(field: u128, lipschitz: f64, settings: &[u64]) -> GridKey {
        let mut words = vec![field as u64, (field >> 64) as u64, lipschitz.to_bits()];
        words.extend_from_slice(settings);
        GridKey(hash128(&(words, build_identity())))
    }
}

/// The running program's identity (its version, and its executable's size
/// and time of change): another build of imp may build other grids.
fn build_identity() -> (String, u64, u128) {
    let exe = std::env::current_exe().and_then(std::fs::metadata).ok();
    let size = exe.as_ref().map_or(0, std::fs::Metadata::len);
    let changed = exe
        .and_then(|m| m.modified().ok())
        .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
        .map_or(0, |d| d.as_nanos());
    (env!("CARGO_PKG_VERSION").to_string(), size, changed)
}

/// The counts of the work a grid's build did, as the render's stats count it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct BuildCounts {
    /// Points evaluated.
    pub points: u64,
    /// Tape ops evaluated over those points.
    pub ops: u64,
    /// Boxes pruned.
    pub prunes: u64,
}

impl BuildCounts {
    /// The counts from `before` to these.
    pub fn since(self, before: BuildCounts) -> BuildCounts {
        BuildCounts {
            points: self.points - before.points,
            ops: self.ops - before.ops,
            prunes: self.prunes - before.prunes,
        }
    }
}

/// A directory of grid files.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct GridCache {
    dir: PathBuf,
}

impl GridCache {
    /// The cache in `dir` (created when the first grid is stored).
    pub fn new(dir: impl Into<PathBuf>) -> GridCache {
        GridCache { dir: dir.into() }
    }

    fn path(&self, key: GridKey) -> PathBuf {
        self.dir.join(format!("grid-{:032x}.bin", key.0))
    }

    /// The grid stored under `key` and its build's counts, if there is one
    /// and it reads back whole.
    pub fn load(&self, key: GridKey) -> Option<(LocalBounds, BuildCounts)> {
        let bytes = std::fs::read(self.path(key)).ok()?;
        let (payload, sum) = bytes.split_at_checked(bytes.len().checked_sub(16)?)?;
        (u128::from_le_bytes(sum.try_into().ok()?) == hash128(&payload)).then_some(())?;
        let mut r = Reader { bytes: payload, at: 0 };
        (r.take(8)? == MAGIC).then_some(())?;
        (r.u128()? == key.0).then_some(())?;
        let counts = BuildCounts {
            points: r.u64()?,
            ops: r.u64()?,
            prunes: r.u64()?,
        };
        let grid = LocalBounds::read(&mut r)?;
        r.at_end().then_some((grid, counts))
    }

    /// Stores `grid` and its build's `counts` under `key`, atomically (a
    /// file of its own renamed into place: concurrent renders that store the
    /// same key write the same bytes). Errors are the caller's to report.
    pub fn store(&self, key: GridKey, grid: &LocalBounds, counts: BuildCounts) -> std::io::Result<()> {
        let mut w = Writer::default();
        w.bytes.extend_from_slice(MAGIC);
        w.u128(key.0);
        w.u64(counts.points);
        w.u64(counts.ops);
        w.u64(counts.prunes);
        grid.write(&mut w);
        let sum = hash128(&w.bytes.as_slice());
        w.u128(sum);
        std::fs::create_dir_all(&self.dir)?;
        let path = self.path(key);
        let tmp = temp_beside(&path);
        std::fs::write(&tmp, &w.bytes)
            .and_then(|()| std::fs::rename(&tmp, &path))
            .inspect_err(|_| {
                let _ = std::fs::remove_file(&tmp);
            })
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

/// Little-endian bytes of a grid.
#[derive(Default)]
pub(crate) struct Writer {
    bytes: Vec<u8>,
}

impl Writer {
    pub(crate) fn u64(&mut self, x: u64) {
        self.bytes.extend_from_slice(&x.to_le_bytes());
    }
    fn u128(&mut self, x: u128) {
        self.bytes.extend_from_slice(&x.to_le_bytes());
    }
    pub(crate) fn f64(&mut self, x: f64) {
        self.u64(x.to_bits());
    }
    pub(crate) fn vec3(&mut self, v: DVec3) {
        for x in v.to_array() {
            self.f64(x);
        }
    }
    pub(crate) fn bytes(&mut self, b: &[u8]) {
        self.u64(b.len() as u64);
        self.bytes.extend_from_slice(b);
    }
    pub(crate) fn words(&mut self, w: impl ExactSizeIterator<Item = u64>) {
        self.u64(w.len() as u64);
        w.for_each(|x| self.u64(x));
    }
    pub(crate) fn facts(&mut self, facts: &[CellFacts]) {
        self.u64(facts.len() as u64);
        self.bytes.reserve(facts.len() * 29);
        for f in facts {
            for x in [f.k].iter().chain(&f.g_lo).chain(&f.g_hi) {
                self.bytes.extend_from_slice(&x.to_le_bytes());
            }
            self.bytes.push(u8::from(f.may_vanish));
        }
    }
}

/// Reads what a [`Writer`] wrote; `None` at a short or malformed read.
pub(crate) struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn take(&mut self, n: usize) -> Option<&[u8]> {
        let end = self.at.checked_add(n).filter(|&e| e <= self.bytes.len())?;
        let b = &self.bytes[self.at..end];
        self.at = end;
        Some(b)
    }
    fn at_end(&self) -> bool {
        self.at == self.bytes.len()
    }
    pub(crate) fn u64(&mut self) -> Option<u64> {
        Some(u64::from_le_bytes(self.take(8)?.try_into().ok()?))
    }
    fn u128(&mut self) -> Option<u128> {
        Some(u128::from_le_bytes(self.take(16)?.try_into().ok()?))
    }
    pub(crate) fn f64(&mut self) -> Option<f64> {
        self.u64().map(f64::from_bits)
    }
    pub(crate) fn vec3(&mut self) -> Option<DVec3> {
        Some(DVec3::new(self.f64()?, self.f64()?, self.f64()?))
    }
    /// A length that the rest of the file can hold, at `each` bytes an item.
    fn len(&mut self, each: usize) -> Option<usize> {
        let n = usize::try_from(self.u64()?).ok()?;
        (n.checked_mul(each)? <= self.bytes.len() - self.at).then_some(n)
    }
    pub(crate) fn bytes(&mut self) -> Option<Vec<u8>> {
        let n = self.len(1)?;
        self.take(n).map(<[u8]>::to_vec)
    }
    pub(crate) fn words(&mut self) -> Option<Vec<u64>> {
        let n = self.len(8)?;
        (0..n).map(|_| self.u64()).collect()
    }
    pub(crate) fn facts(&mut self) -> Option<Vec<CellFacts>> {
        let n = self.len(29)?;
        let mut out = Vec::with_capacity(n);
        for _ in 0..n {
            let b = self.take(29)?;
            let f = |i: usize| f32::from_le_bytes([b[4 * i], b[4 * i + 1], b[4 * i + 2], b[4 * i + 3]]);
            let may_vanish = match b[28] {
                0 => false,
                1 => true,
                _ => return None,
            };
            out.push(CellFacts {
                k: f(0),
                g_lo: [f(1), f(2), f(3)],
                g_hi: [f(4), f(5), f(6)],
                may_vanish,
            });
        }
        Some(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::compile::compile_source;
    use crate::render::field::Field;
    use crate::render::TapeField;

    fn bytes_of(grid: &LocalBounds) -> Vec<u8> {
        let mut w = Writer::default();
        grid.write(&mut w);
        w.bytes
    }

    /// A grid with fine cells of a bumpy surface, and its field's key.
    fn grid() -> (LocalBounds, u128) {
        let s = compile_source("surface length(p) - 1 + 0.1 * sin(9 * x) * sin(7 * z);").expect("compiles");
        let field = TapeField::new(&s);
        let grid = LocalBounds::build(&field, 3.0, 8, &|_| 2, &|| false).expect("a grid");
        assert!(grid.refined_cells() > 0, "the test needs fine cells");
        (grid, field.content_key().expect("a tape has a key"))
    }

    #[test]
    fn a_stored_grid_loads_bit_for_bit_with_its_counts() {
        let (grid, field) = grid();
        let dir = tempdir();
        let cache = GridCache::new(&dir);
        let key = GridKey::new(field, 3.0, &[8, 2]);
        assert!(cache.load(key).is_none());
        let counts = BuildCounts {
            points: 5,
            ops: 70,
            prunes: 3,
        };
        cache.store(key, &grid, counts).expect("stores");
        let (loaded, got) = cache.load(key).expect("loads");
        assert_eq!(got, counts);
        assert_eq!(bytes_of(&loaded), bytes_of(&grid));
        // Lookups agree, not only the bytes.
        for p in [DVec3::new(0.9, 0.1, 0.2), DVec3::new(-0.3, 0.95, 0.0)] {
            assert_eq!(loaded.empty_radius(p, 0.05), grid.empty_radius(p, 0.05));
            assert_eq!(loaded.ray_free(p, DVec3::X, 0.05), grid.ray_free(p, DVec3::X, 0.05));
        }
        // Another bound, plan or field is another key: a miss.
        for other in [
            GridKey::new(field, 3.5, &[8, 2]),
            GridKey::new(field, 3.0, &[8, 3]),
            GridKey::new(field ^ 1, 3.0, &[8, 2]),
        ] {
            assert_ne!(other, key);
            assert!(cache.load(other).is_none());
        }
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_damaged_or_foreign_file_is_a_miss() {
        let (grid, field) = grid();
        let dir = tempdir();
        let cache = GridCache::new(&dir);
        let key = GridKey::new(field, 3.0, &[8]);
        cache.store(key, &grid, BuildCounts::default()).expect("stores");
        let path = cache.path(key);
        let whole = std::fs::read(&path).expect("reads");
        // Cut short anywhere, or with a byte changed in its header or sizes.
        for cut in [0, 7, 8, 24, 100, whole.len() / 2, whole.len() - 1] {
            std::fs::write(&path, &whole[..cut]).expect("writes");
            assert!(cache.load(key).is_none(), "cut at {cut}");
        }
        for at in [0, 9, 60, 80] {
            let mut bad = whole.clone();
            bad[at] ^= 0x5a;
            std::fs::write(&path, &bad).expect("writes");
            assert!(cache.load(key).is_none(), "byte {at} changed");
        }
        // A file stored under one key and renamed to another's name.
        let other = GridKey::new(field, 2.0, &[8]);
        std::fs::write(cache.path(other), &whole).expect("writes");
        assert!(cache.load(other).is_none());
        std::fs::write(&path, &whole).expect("writes");
        assert!(cache.load(key).is_some(), "the whole file loads");
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// A fresh directory for one test.
    fn tempdir() -> PathBuf {
        let dir = std::env::temp_dir().join(format!(
            "imp-grid-test-{}-{}",
            std::process::id(),
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_nanos())
        ));
        std::fs::create_dir_all(&dir).expect("creates");
        dir
    }
}
