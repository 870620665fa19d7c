//! Register allocation, shared by the scheduler (graph to tape) and the
//! pruner (tape to shorter tape).
//!
//! Values are numbered in evaluation order. A value's register is taken
//! before the registers of its inputs at their last use are released, so an
//! op's output never aliases its inputs: the batch evaluator relies on that
//! to borrow its slices without copying.

use super::Reg;

/// Marks a value without a register (not yet taken, or released).
const NONE: u32 = u32::MAX;

/// Registers of values numbered in evaluation order.
pub(crate) struct Registers {
    /// `reg_of[i]`: value `i`'s register, or [`NONE`].
    reg_of: Vec<u32>,
    /// `last_use[i]`: the last value that reads value `i` (or `u32::MAX`).
    last_use: Vec<u32>,
    free: Vec<Reg>,
    next: usize,
}

impl Registers {
    /// An allocator for values `0..last_use.len()`, value `i` read for the
    /// last time by value `last_use[i]` (`u32::MAX` if never read).
    pub fn new(last_use: Vec<u32>) -> Self {
        Registers {
            reg_of: vec![NONE; last_use.len()],
            last_use,
            free: Vec::new(),
            next: 0,
        }
    }

    /// Takes a register for value `id` (before its inputs are released);
    /// `None` when all 65 536 registers are in use.
    pub fn take(&mut self, id: usize) -> Option<Reg> {
        let reg = match self.free.pop() {
            Some(r) => r,
            None => {
                let r = Reg::try_from(self.next).ok()?;
                self.next += 1;
                r
            }
        };
        self.reg_of[id] = u32::from(reg);
        Some(reg)
    }

    /// The register of value `id`, taken and not yet released.
    pub fn of(&self, id: usize) -> Reg {
        let r = self.reg_of[id];
        debug_assert_ne!(r, NONE, "value {id} has no register");
        r as Reg
    }

    /// Frees the registers of the inputs that value `id` reads for the last time.
    pub fn release(&mut self, id: usize, inputs: impl IntoIterator<Item = usize>) {
        for input in inputs {
            if self.last_use[input] as usize == id && self.reg_of[input] != NONE {
                self.free.push(self.reg_of[input] as Reg);
                self.reg_of[input] = NONE;
            }
        }
    }

    /// Registers used in all (at least 1).
    pub fn count(&self) -> usize {
        self.next.max(1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn outputs_never_alias_inputs_and_registers_are_reused() {
        // v0, v1 inputs; v2 = v0 + v1 (last use of both); v3 = v2 * v2.
        let mut r = Registers::new(vec![2, 2, 3, u32::MAX]);
        let a = r.take(0).unwrap();
        let b = r.take(1).unwrap();
        let c = r.take(2).unwrap();
        assert!(c != a && c != b);
        r.release(2, [0, 1]);
        let d = r.take(3).unwrap();
        assert!(d != c && (d == a || d == b), "a freed register is reused");
        r.release(3, [2, 2]);
        assert_eq!(r.count(), 3);
        let mut free = r.free.clone();
        free.sort_unstable();
        free.dedup();
        assert_eq!(free.len(), 2, "{:?}: a value read twice is released once", r.free);
        assert_eq!(r.free.len(), 2);
    }
}
