//! Grids of local bounds in a [`Cache`]: a grid depends on the field, the
//! global bound, the plan and the build's options, and a loaded grid is the
//! built one bit for bit. It brings the counts of the work its build did
//! (evaluations, ops, prunes), which the render adds as if it had built it:
//! images and stats do not depend on the cache.

use crate::cache::{Cache, Reader, Writer};
use crate::render::bounds::cell::CellFacts;
use crate::render::bounds::local::LocalBounds;

/// The kind of grid entries in a cache.
const KIND: &str = "grid";

/// The key of the grid built for the field of key `field` with global
/// bound `lipschitz` and the build's other settings `settings` (its plan,
/// fine cells and pruning, in a fixed order).
pub fn grid_key(field: u128, lipschitz: f64, settings: &[u64]) -> u128 {
    crate::cache::key(&(KIND, field, lipschitz.to_bits(), settings))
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

/// The grid stored under `key` and its build's counts, if there is one and
/// it reads back whole.
pub fn load_grid(cache: &Cache, key: u128) -> Option<(LocalBounds, BuildCounts)> {
    let entry = cache.load(KIND, key)?;
    let mut r = Reader::new(entry.payload());
    let counts = BuildCounts {
        points: r.u64()?,
        ops: r.u64()?,
        prunes: r.u64()?,
    };
    let grid = LocalBounds::read(&mut r)?;
    r.at_end().then_some((grid, counts))
}

/// Stores `grid` and its build's `counts` under `key`.
pub fn store_grid(cache: &Cache, key: u128, grid: &LocalBounds, counts: BuildCounts) -> std::io::Result<()> {
    let mut w = Writer::default();
    w.u64(counts.points);
    w.u64(counts.ops);
    w.u64(counts.prunes);
    grid.write(&mut w);
    cache.store(KIND, key, &w.into_bytes())
}

/// Bytes per cell's facts.
const FACTS_BYTES: usize = 29;

/// Writes `facts` with their count.
pub(crate) fn write_facts(w: &mut Writer, facts: &[CellFacts]) {
    w.u64(facts.len() as u64);
    w.reserve(facts.len() * FACTS_BYTES);
    for f in facts {
        for &x in [f.k].iter().chain(&f.g_lo).chain(&f.g_hi) {
            w.f32(x);
        }
        w.u8(u8::from(f.may_vanish));
    }
}

/// Facts that [`write_facts`] wrote.
pub(crate) fn read_facts(r: &mut Reader) -> Option<Vec<CellFacts>> {
    let n = r.count(FACTS_BYTES)?;
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        let k = r.f32()?;
        let g_lo = [r.f32()?, r.f32()?, r.f32()?];
        let g_hi = [r.f32()?, r.f32()?, r.f32()?];
        let may_vanish = match r.u8()? {
            0 => false,
            1 => true,
            _ => return None,
        };
        out.push(CellFacts {
            k,
            g_lo,
            g_hi,
            may_vanish,
        });
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::compile::compile_source;
    use crate::render::field::Field;
    use crate::render::TapeField;
    use glam::DVec3;

    fn bytes_of(grid: &LocalBounds) -> Vec<u8> {
        let mut w = Writer::default();
        grid.write(&mut w);
        w.into_bytes()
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
        let dir = std::env::temp_dir().join(format!("imp-grid-store-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let cache = Cache::new(&dir);
        let key = grid_key(field, 3.0, &[8, 2]);
        assert!(load_grid(&cache, key).is_none());
        let counts = BuildCounts {
            points: 5,
            ops: 70,
            prunes: 3,
        };
        store_grid(&cache, key, &grid, counts).expect("stores");
        let (loaded, got) = load_grid(&cache, key).expect("loads");
        assert_eq!(got, counts);
        assert_eq!(bytes_of(&loaded), bytes_of(&grid));
        // Lookups agree, not only the bytes.
        for p in [DVec3::new(0.9, 0.1, 0.2), DVec3::new(-0.3, 0.95, 0.0)] {
            assert_eq!(loaded.empty_radius(p, 0.05), grid.empty_radius(p, 0.05));
            assert_eq!(loaded.ray_free(p, DVec3::X, 0.05), grid.ray_free(p, DVec3::X, 0.05));
        }
        // Another bound, plan or field is another key: a miss.
        for other in [
            grid_key(field, 3.5, &[8, 2]),
            grid_key(field, 3.0, &[8, 3]),
            grid_key(field ^ 1, 3.0, &[8, 2]),
        ] {
            assert_ne!(other, key);
            assert!(load_grid(&cache, other).is_none());
        }
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_grid_whose_sizes_do_not_fit_its_cells_is_refused() {
        let (grid, _) = grid();
        let bytes = bytes_of(&grid);
        assert!(LocalBounds::read(&mut Reader::new(&bytes)).is_some());
        // The cell count (after the two corners) raised by one: the facts no
        // longer fit the cells, whatever the checksum would say.
        let mut bad = bytes.clone();
        bad[48] += 1;
        assert!(LocalBounds::read(&mut Reader::new(&bad)).is_none());
        // Cut short.
        assert!(LocalBounds::read(&mut Reader::new(&bytes[..bytes.len() - 5])).is_none());
    }
}
