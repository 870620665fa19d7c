//! Local Lipschitz bounds: a grid of sound per-cell facts (where f may vanish,
//! a bound of |grad f|, an enclosure of each partial), fine cells where the
//! grid is loose, and the plan of the grid's size.

pub(crate) mod cell;
pub(crate) mod fine;
pub(crate) mod grid;
pub(crate) mod local;
pub(crate) mod plan;
pub mod store;
#[cfg(test)]
mod tests;
