//! Fault switches for the emulator, flipped at runtime from any thread (a test, a CLI) while
//! the emulator runs: each is an atomic (or a small mutex), read by the runner every loop.
//!
//! Byte faults (drop, duplicate, corrupt) act on what the robot sends, because that is what a
//! driver must survive; they draw from the emulator's seeded generator, so a seed repeats a
//! run's pattern of faults for the same byte sequence.

use super::robot::Hazards;
use rand::Rng;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicU8, Ordering};
use std::sync::{Arc, Mutex, PoisonError};

/// The Clean button's bit in packet 18 (and [`Faults::set_buttons`]).
pub const CLEAN: u8 = 1;

#[derive(Debug, Default)]
struct Switches {
    /// Probabilities stored as f64 bits.
    drop: AtomicU64,
    duplicate: AtomicU64,
    corrupt: AtomicU64,
    text: Mutex<Vec<u8>>,
    silence: AtomicBool,
    hang_up: AtomicBool,
    force_passive: AtomicBool,
    cliff: [AtomicBool; 4],
    wheel_drop: [AtomicBool; 2],
    buttons: AtomicU8,
    mode_off_by_one: AtomicBool,
}

/// The switches; cheap to clone, every clone flips the same ones. All off by default.
#[derive(Clone, Debug, Default)]
pub struct Faults {
    s: Arc<Switches>,
}

fn probability(p: f64) -> u64 {
    if p.is_finite() {
        p.clamp(0.0, 1.0)
    } else {
        0.0
    }
    .to_bits()
}

impl Faults {
    pub fn new() -> Faults {
        Faults::default()
    }

    /// Each byte the robot sends is lost with probability `p` (clamped to 0..=1).
    pub fn set_drop_probability(&self, p: f64) {
        self.s.drop.store(probability(p), Ordering::Relaxed);
    }

    /// Each byte the robot sends goes out twice with probability `p`.
    pub fn set_duplicate_probability(&self, p: f64) {
        self.s.duplicate.store(probability(p), Ordering::Relaxed);
    }

    /// Each byte the robot sends has one random bit flipped with probability `p`.
    pub fn set_corrupt_probability(&self, p: f64) {
        self.s.corrupt.store(probability(p), Ordering::Relaxed);
    }

    /// ASCII text sent before every stream frame (None: none), as firmware chatter would be.
    pub fn set_text_between_frames(&self, text: Option<&str>) {
        let mut t = self.s.text.lock().unwrap_or_else(PoisonError::into_inner);
        t.clear();
        t.extend_from_slice(text.unwrap_or("").as_bytes());
    }

    /// While on, nothing at all is sent (the robot still runs and its output is discarded).
    pub fn set_silence(&self, on: bool) {
        self.s.silence.store(on, Ordering::Relaxed);
    }

    /// Trigger: close the pseudo-terminal and open a new one (the link is re-pointed), as an
    /// unplugged and replugged USB cable would. The robot keeps its state.
    pub fn hang_up(&self) {
        self.s.hang_up.store(true, Ordering::Relaxed);
    }

    /// Trigger: drop from Safe or Full to Passive, as the firmware does on a charger.
    pub fn force_passive(&self) {
        self.s.force_passive.store(true, Ordering::Relaxed);
    }

    /// Cliff sensors left, front-left, front-right, right (in Safe mode: stop, to Passive).
    pub fn set_cliffs(&self, cliffs: [bool; 4]) {
        for (a, v) in self.s.cliff.iter().zip(cliffs) {
            a.store(v, Ordering::Relaxed);
        }
    }

    /// Wheel drops left, right (in Safe mode: stop, to Passive).
    pub fn set_wheel_drops(&self, left: bool, right: bool) {
        self.s.wheel_drop[0].store(left, Ordering::Relaxed);
        self.s.wheel_drop[1].store(right, Ordering::Relaxed);
    }

    /// The robot's buttons held down, packet 18's bits (bit 0 Clean, [`CLEAN`]); 0 releases
    /// them all.
    pub fn set_buttons(&self, buttons: u8) {
        self.s.buttons.store(buttons, Ordering::Relaxed);
    }

    pub fn buttons(&self) -> u8 {
        self.s.buttons.load(Ordering::Relaxed)
    }

    /// Report OI mode one too high in packet 35, as some 600-series firmware does.
    pub fn set_mode_off_by_one(&self, on: bool) {
        self.s.mode_off_by_one.store(on, Ordering::Relaxed);
    }

    /// Every switch off, triggers forgotten.
    pub fn clear(&self) {
        for p in [&self.s.drop, &self.s.duplicate, &self.s.corrupt] {
            p.store(0f64.to_bits(), Ordering::Relaxed);
        }
        self.set_text_between_frames(None);
        self.set_silence(false);
        self.s.hang_up.store(false, Ordering::Relaxed);
        self.s.force_passive.store(false, Ordering::Relaxed);
        self.set_cliffs([false; 4]);
        self.set_wheel_drops(false, false);
        self.set_buttons(0);
        self.set_mode_off_by_one(false);
    }

    pub fn is_silent(&self) -> bool {
        self.s.silence.load(Ordering::Relaxed)
    }

    pub fn mode_off_by_one(&self) -> bool {
        self.s.mode_off_by_one.load(Ordering::Relaxed)
    }

    /// The cliff and wheel-drop switches as the robot sees them.
    pub fn hazards(&self) -> Hazards {
        Hazards {
            cliff: std::array::from_fn(|k| self.s.cliff[k].load(Ordering::Relaxed)),
            wheel_drop: std::array::from_fn(|k| self.s.wheel_drop[k].load(Ordering::Relaxed)),
        }
    }

    /// Copies the text between frames into `out` (cleared first).
    pub fn text_between_frames(&self, out: &mut Vec<u8>) {
        out.clear();
        out.extend_from_slice(&self.s.text.lock().unwrap_or_else(PoisonError::into_inner));
    }

    /// True once per [`Faults::hang_up`] call.
    pub fn take_hang_up(&self) -> bool {
        self.s.hang_up.swap(false, Ordering::Relaxed)
    }

    /// True once per [`Faults::force_passive`] call.
    pub fn take_force_passive(&self) -> bool {
        self.s.force_passive.swap(false, Ordering::Relaxed)
    }

    /// Applies drop / duplicate / corrupt to `bytes`, appending what goes on the wire to `out`.
    pub fn mangle(
        &self,
        bytes: &[u8],
        rng: &mut impl Rng,
        out: &mut Vec<u8>,
        counts: &mut ByteFaultCounts,
    ) {
        let load = |a: &AtomicU64| f64::from_bits(a.load(Ordering::Relaxed));
        let (drop, dup, corrupt) = (
            load(&self.s.drop),
            load(&self.s.duplicate),
            load(&self.s.corrupt),
        );
        if drop <= 0.0 && dup <= 0.0 && corrupt <= 0.0 {
            out.extend_from_slice(bytes);
            return;
        }
        for &b in bytes {
            if drop > 0.0 && rng.random_bool(drop) {
                counts.dropped += 1;
                continue;
            }
            let b = if corrupt > 0.0 && rng.random_bool(corrupt) {
                counts.corrupted += 1;
                b ^ (1 << rng.random_range(0..8))
            } else {
                b
            };
            out.push(b);
            if dup > 0.0 && rng.random_bool(dup) {
                counts.duplicated += 1;
                out.push(b);
            }
        }
    }
}

/// Bytes the byte faults touched.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct ByteFaultCounts {
    pub dropped: u64,
    pub duplicated: u64,
    pub corrupted: u64,
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn byte_faults_do_what_they_say() {
        let f = Faults::new();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let bytes = [7u8; 1000];
        let (mut out, mut c) = (Vec::new(), ByteFaultCounts::default());
        f.mangle(&bytes, &mut rng, &mut out, &mut c);
        assert_eq!(out, bytes, "no faults: bytes pass untouched");
        f.set_drop_probability(0.5);
        out.clear();
        f.mangle(&bytes, &mut rng, &mut out, &mut c);
        assert!((300..700).contains(&out.len()), "{}", out.len());
        assert_eq!(out.len() as u64 + c.dropped, 1000);
        f.clear();
        f.set_corrupt_probability(1.0);
        out.clear();
        f.mangle(&bytes, &mut rng, &mut out, &mut c);
        assert!(out.iter().all(|&b| b != 7 && (b ^ 7).count_ones() == 1));
        f.clear();
        f.set_duplicate_probability(1.0);
        out.clear();
        f.mangle(&[1, 2], &mut rng, &mut out, &mut c);
        assert_eq!(out, [1, 1, 2, 2]);
    }

    #[test]
    fn triggers_fire_once() {
        let f = Faults::new();
        f.hang_up();
        assert!(f.take_hang_up());
        assert!(!f.take_hang_up());
        f.set_cliffs([false, true, false, false]);
        assert!(f.hazards().any());
        f.clear();
        assert!(!f.hazards().any());
    }
}
