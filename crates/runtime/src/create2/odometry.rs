//! Wheel odometry from the Create 2's encoder counts.
//!
//! Counts are signed 16-bit (0.4446 mm each), so a full cycle is 65,536 counts, about 29 m of
//! wheel travel; the step between two samples is the *wrapping* difference, which is right in
//! both directions as long as a wheel moves less than half a cycle (32,768 counts, ~14.6 m)
//! between frames: at 500 mm/s and 15 ms frames it moves 7.5 mm.
//!
//! An 8-bit checksum passes one damaged frame in 256 (a frame cut short whose last bytes are
//! the next frame's header can sum right). So a sample that jumps further than a wheel can
//! move is held back: if the next sample continues from it, the jump was real (a gap in the
//! stream) and is integrated; if the next continues from before it, it was a glitch and is
//! dropped. A lone bad value costs no odometry, a real gap costs one frame of delay.

use crate::pose::Pose;
use nalgebra::{Point2, UnitComplex, Vector2};

/// Counts a wheel can plausibly move between two consecutive samples: 500 mm/s for a few
/// frames (one lost frame included) is under 40; past this a sample is suspect.
pub const MAX_PLAUSIBLE_COUNTS: i32 = 64;

/// Create 2 geometry (OI spec): 72 mm wheels, 508.8 counts a revolution, 235 mm wheel base.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Geometry {
    pub mm_per_count: f64,
    pub wheel_base_mm: f64,
}

impl Default for Geometry {
    fn default() -> Self {
        Geometry {
            mm_per_count: 72.0 * std::f64::consts::PI / 508.8,
            wheel_base_mm: 235.0,
        }
    }
}

impl Geometry {
    /// The nominal geometry corrected by calibration (`vmsr create2 calibrate`): distances by
    /// `distance` (real wheel travel per count over the nominal: worn tyres, a soft floor),
    /// headings by `turn` (real rotation over what the nominal wheel base makes of the same
    /// counts: wheel slip on turns). Independent: the wheel base is scaled with `distance`
    /// too, so correcting distances leaves headings as they were.
    pub fn scaled(distance: f64, turn: f64) -> Geometry {
        let g = Geometry::default();
        Geometry {
            mm_per_count: g.mm_per_count * distance,
            wheel_base_mm: g.wheel_base_mm * distance / turn,
        }
    }
}

/// Dead-reckoned pose from successive encoder samples (double precision: small steps add up).
#[derive(Clone, Debug)]
pub struct Odometry {
    geometry: Geometry,
    last: Option<(i16, i16)>,
    /// A sample with an implausible jump, waiting for the next one to confirm it.
    suspect: Option<(i16, i16)>,
    /// Samples dropped as glitches.
    glitches: u64,
    /// Position in metres; the heading is kept unwrapped beside it (turns compare against it).
    position: Point2<f64>,
    heading: f64,
    /// Total wheel travel in mm (left, right), signed.
    travel_mm: (f64, f64),
}

impl Odometry {
    /// Odometry starting at `start`; the first sample only sets the reference counts.
    pub fn new(geometry: Geometry, start: Pose) -> Odometry {
        Odometry {
            geometry,
            last: None,
            suspect: None,
            glitches: 0,
            position: Point2::new(start.x as f64, start.y as f64),
            heading: start.heading as f64,
            travel_mm: (0.0, 0.0),
        }
    }

    /// Forgets the reference counts (after a reconnect the robot may have been power-cycled),
    /// keeping the pose.
    pub fn rebase(&mut self) {
        self.last = None;
        self.suspect = None;
    }

    /// Samples dropped as glitches so far.
    pub fn glitches(&self) -> u64 {
        self.glitches
    }

    /// Takes one encoder sample; returns the (left, right) wheel travel in mm it integrated.
    pub fn update(&mut self, left: i16, right: i16) -> (f64, f64) {
        let Some(last) = self.last else {
            self.last = Some((left, right));
            return (0.0, 0.0);
        };
        let near = |a: (i16, i16), b: (i16, i16)| {
            (a.0.wrapping_sub(b.0) as i32).abs() <= MAX_PLAUSIBLE_COUNTS
                && (a.1.wrapping_sub(b.1) as i32).abs() <= MAX_PLAUSIBLE_COUNTS
        };
        let now = (left, right);
        if let Some(suspect) = self.suspect.take() {
            if near(now, suspect) && !near(now, last) {
                // The jump was real: integrate it, then this sample.
                let a = self.integrate(last, suspect);
                let b = self.integrate(suspect, now);
                return (a.0 + b.0, a.1 + b.1);
            }
            if !near(now, last) {
                // Two unrelated jumps in a row: trust the newest as a new reference.
                self.glitches += 1;
                self.last = Some(now);
                return (0.0, 0.0);
            }
            self.glitches += 1;
        } else if !near(now, last) {
            self.suspect = Some(now);
            return (0.0, 0.0);
        }
        self.integrate(last, now)
    }

    fn integrate(&mut self, (l0, r0): (i16, i16), (left, right): (i16, i16)) -> (f64, f64) {
        self.last = Some((left, right));
        let dl = left.wrapping_sub(l0) as f64 * self.geometry.mm_per_count;
        let dr = right.wrapping_sub(r0) as f64 * self.geometry.mm_per_count;
        let d_m = (dl + dr) / 2000.0;
        let dtheta = (dr - dl) / self.geometry.wheel_base_mm;
        // Midpoint heading: exact for arcs to first order, and exact for the straight lines and
        // spins discrete actions make.
        let mid = self.heading + dtheta / 2.0;
        self.position += UnitComplex::new(mid) * Vector2::new(d_m, 0.0);
        self.heading += dtheta;
        self.travel_mm.0 += dl;
        self.travel_mm.1 += dr;
        (dl, dr)
    }

    pub fn pose(&self) -> Pose {
        Pose::new(
            self.position.x as f32,
            self.position.y as f32,
            self.heading as f32,
        )
    }

    /// Heading in radians, not wrapped (closed-loop turns compare against it).
    pub fn heading_unwrapped(&self) -> f64 {
        self.heading
    }

    /// Signed total travel of (left, right) wheels in mm.
    pub fn travel_mm(&self) -> (f64, f64) {
        self.travel_mm
    }

    pub fn geometry(&self) -> Geometry {
        self.geometry
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distance_and_turn_scales_correct_one_thing_each() {
        let counts = 200i16;
        let run = |g: Geometry, l: i16, r: i16| {
            let mut o = Odometry::new(g, Pose::default());
            o.update(0, 0);
            // In small steps, as frames come.
            for k in 1..=20 {
                o.update(l / 20 * k, r / 20 * k);
            }
            (o.travel_mm(), o.heading_unwrapped())
        };
        let (plain, _) = run(Geometry::default(), counts, counts);
        let (scaled, _) = run(Geometry::scaled(1.1, 0.9), counts, counts);
        assert!((scaled.0 - 1.1 * plain.0).abs() < 1e-9);
        let (_, spin) = run(Geometry::default(), -counts, counts);
        let (_, spin_d) = run(Geometry::scaled(1.1, 1.0), -counts, counts);
        let (_, spin_t) = run(Geometry::scaled(1.1, 0.9), -counts, counts);
        assert!(
            (spin_d - spin).abs() < 1e-9,
            "a distance scale leaves turns"
        );
        assert!((spin_t - 0.9 * spin).abs() < 1e-9);
    }

    #[test]
    fn wrap_forward_and_backward_is_a_small_step() {
        let mut o = Odometry::new(Geometry::default(), Pose::default());
        o.update(32760, 32760);
        let (dl, dr) = o.update(-32766, -32766); // +10 counts across the wrap
        assert!((dl - 10.0 * o.geometry().mm_per_count).abs() < 1e-9);
        assert_eq!(dl, dr);
        let mut o = Odometry::new(Geometry::default(), Pose::default());
        o.update(-32766, -32766);
        let (dl, _) = o.update(32760, 32760); // backwards across the wrap
        assert!((dl + 10.0 * o.geometry().mm_per_count).abs() < 1e-9);
        assert!(o.pose().x < 0.0 && o.pose().x > -0.01);
    }

    #[test]
    fn a_lone_glitch_is_dropped_and_a_real_jump_is_kept() {
        let g = Geometry::default();
        let mut o = Odometry::new(g, Pose::default());
        o.update(0, 0);
        o.update(10, 10);
        // A checksum-passing frame whose right low byte is wrong by 200 counts.
        assert_eq!(o.update(20, 220), (0.0, 0.0));
        o.update(30, 30);
        assert_eq!(o.glitches(), 1);
        assert!((o.travel_mm().1 - 30.0 * g.mm_per_count).abs() < 1e-9);
        assert!(o.pose().heading.abs() < 1e-6);
        // A gap in the stream (say 300 counts) is confirmed by the next sample and kept.
        o.update(330, 330);
        o.update(340, 340);
        assert!((o.travel_mm().0 - 340.0 * g.mm_per_count).abs() < 1e-9);
        assert_eq!(o.glitches(), 1);
    }

    /// The isometry step gives the bits of the plain `x += d cos θ, y += d sin θ` it replaced.
    #[test]
    fn integration_matches_the_plain_trigonometry_bit_for_bit() {
        let g = Geometry::default();
        let mut o = Odometry::new(g, Pose::new(0.3, -1.2, 0.4));
        let (mut x, mut y, mut heading) = (0.3f32 as f64, -1.2f32 as f64, 0.4f32 as f64);
        let (mut l, mut r) = (0i16, 0i16);
        o.update(l, r);
        for k in 0..5_000i32 {
            let (dl, dr) = ((k * 7 % 23 - 9) as i16, (k * 5 % 19 - 6) as i16);
            (l, r) = (l.wrapping_add(dl), r.wrapping_add(dr));
            o.update(l, r);
            let (ml, mr) = (dl as f64 * g.mm_per_count, dr as f64 * g.mm_per_count);
            let d_m = (ml + mr) / 2000.0;
            let dtheta = (mr - ml) / g.wheel_base_mm;
            let mid = heading + dtheta / 2.0;
            x += d_m * mid.cos();
            y += d_m * mid.sin();
            heading += dtheta;
        }
        let p = o.pose();
        assert_eq!(p.x.to_bits(), (x as f32).to_bits());
        assert_eq!(p.y.to_bits(), (y as f32).to_bits());
        assert_eq!(o.heading_unwrapped().to_bits(), heading.to_bits());
    }

    #[test]
    fn spin_in_place_turns_without_moving() {
        let g = Geometry::default();
        let mut o = Odometry::new(g, Pose::default());
        o.update(0, 0);
        // A quarter turn CCW: each wheel travels π/4 · wheel base.
        let counts = (std::f64::consts::FRAC_PI_4 * g.wheel_base_mm / g.mm_per_count) as i16;
        for k in 1..=100 {
            let c = (counts as i32 * k / 100) as i16;
            o.update(-c, c);
        }
        let p = o.pose();
        assert!(
            (p.heading - std::f32::consts::FRAC_PI_2).abs() < 0.01,
            "{p:?}"
        );
        assert!(p.x.abs() < 1e-3 && p.y.abs() < 1e-3);
    }
}
