//! A fixed-capacity ring of recurrent hidden states, on the stack (no heap after start-up).
//!
//! The executor reads the newest state as π's `h` and pushes `h_next`; when full, the oldest
//! state is dropped. Older states stay readable for inspection and logging. The slot width
//! `MAX_H` is a compile-time maximum; the actual hidden size is fixed at construction and a
//! larger one is refused, so a model with a wider state is rejected when it is loaded.

use heapless::Deque;

/// Why the ring refused a state.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RingError {
    #[error("hidden size {hidden} exceeds the ring's maximum of {max}")]
    HiddenTooLarge { hidden: usize, max: usize },
    #[error("hidden state of {found} values pushed into a ring of hidden size {expected}")]
    WrongLength { expected: usize, found: usize },
}

/// One stored state: the first `hidden_size` values of `values` are meaningful.
#[derive(Clone, Copy)]
struct Slot<const MAX_H: usize> {
    values: [f32; MAX_H],
}

/// A ring of up to `CAP` hidden states of up to `MAX_H` values each.
pub struct HiddenRing<const CAP: usize, const MAX_H: usize> {
    hidden_size: usize,
    slots: Deque<Slot<MAX_H>, CAP>,
}

impl<const CAP: usize, const MAX_H: usize> HiddenRing<CAP, MAX_H> {
    /// Largest hidden size this ring type can hold.
    pub const MAX_HIDDEN: usize = MAX_H;

    /// An empty ring for states of `hidden_size` values.
    pub fn new(hidden_size: usize) -> Result<Self, RingError> {
        if hidden_size > MAX_H {
            return Err(RingError::HiddenTooLarge {
                hidden: hidden_size,
                max: MAX_H,
            });
        }
        Ok(HiddenRing {
            hidden_size,
            slots: Deque::new(),
        })
    }

    pub fn hidden_size(&self) -> usize {
        self.hidden_size
    }

    pub fn capacity(&self) -> usize {
        CAP
    }

    pub fn len(&self) -> usize {
        self.slots.len()
    }

    pub fn is_empty(&self) -> bool {
        self.slots.is_empty()
    }

    /// Forgets every state.
    pub fn clear(&mut self) {
        self.slots.clear();
    }

    /// Pushes an all-zero state (a subroutine start), dropping the oldest if full.
    pub fn push_zeros(&mut self) {
        self.push_slot(Slot {
            values: [0.0; MAX_H],
        });
    }

    /// Pushes a copy of `state`, dropping the oldest if full.
    pub fn push(&mut self, state: &[f32]) -> Result<(), RingError> {
        if state.len() != self.hidden_size {
            return Err(RingError::WrongLength {
                expected: self.hidden_size,
                found: state.len(),
            });
        }
        let mut slot = Slot {
            values: [0.0; MAX_H],
        };
        slot.values[..state.len()].copy_from_slice(state);
        self.push_slot(slot);
        Ok(())
    }

    fn push_slot(&mut self, slot: Slot<MAX_H>) {
        if self.slots.is_full() {
            self.slots.pop_front();
        }
        // Cannot fail: a slot was freed above if the ring was full (and CAP 0 holds nothing).
        let _ = self.slots.push_back(slot);
    }

    /// The most recently pushed state.
    pub fn newest(&self) -> Option<&[f32]> {
        self.slots.back().map(|s| &s.values[..self.hidden_size])
    }

    /// The state `age` pushes ago (0 = newest).
    pub fn get(&self, age: usize) -> Option<&[f32]> {
        let n = self.slots.len();
        if age >= n {
            return None;
        }
        self.slots
            .iter()
            .nth(n - 1 - age)
            .map(|s| &s.values[..self.hidden_size])
    }

    /// States from oldest to newest.
    pub fn iter(&self) -> impl Iterator<Item = &[f32]> + '_ {
        self.slots.iter().map(|s| &s.values[..self.hidden_size])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refuses_hidden_size_above_maximum() {
        assert_eq!(
            HiddenRing::<4, 8>::new(9).err(),
            Some(RingError::HiddenTooLarge { hidden: 9, max: 8 })
        );
        assert!(HiddenRing::<4, 8>::new(8).is_ok());
    }

    #[test]
    fn newest_is_last_pushed_and_oldest_drops_when_full() {
        let mut ring = HiddenRing::<3, 4>::new(2).unwrap();
        assert!(ring.newest().is_none());
        ring.push_zeros();
        assert_eq!(ring.newest(), Some(&[0.0, 0.0][..]));
        for i in 1..=4 {
            ring.push(&[i as f32, -(i as f32)]).unwrap();
        }
        assert_eq!(ring.len(), 3);
        assert_eq!(ring.newest(), Some(&[4.0, -4.0][..]));
        assert_eq!(ring.get(2), Some(&[2.0, -2.0][..]));
        assert_eq!(ring.get(3), None);
        let firsts: Vec<f32> = ring.iter().map(|s| s[0]).collect();
        assert_eq!(firsts, vec![2.0, 3.0, 4.0]);
    }

    #[test]
    fn refuses_state_of_wrong_length() {
        let mut ring = HiddenRing::<2, 4>::new(3).unwrap();
        assert_eq!(
            ring.push(&[1.0, 2.0]),
            Err(RingError::WrongLength {
                expected: 3,
                found: 2
            })
        );
        assert!(ring.is_empty());
        ring.push(&[1.0, 2.0, 3.0]).unwrap();
        ring.clear();
        assert!(ring.is_empty());
    }
}
