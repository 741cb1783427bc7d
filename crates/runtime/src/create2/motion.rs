//! Speed profiles for discrete moves, as functions of progress rather than time: the same
//! profile then holds at any emulator time scale and however late a frame arrives.

/// Wheel speed (mm/s) for a move that has covered `done` of its path with `remaining` to go:
/// accelerate from `min` at `accel`, cruise, and decelerate so as to arrive at `min`.
pub fn ramp_speed(done: f64, remaining: f64, cruise: f64, min: f64, accel: f64) -> f64 {
    let up = (min * min + 2.0 * accel * done.max(0.0)).sqrt();
    let down = (min * min + 2.0 * accel * remaining.max(0.0)).sqrt();
    up.min(down).min(cruise).max(min.min(cruise))
}

/// Wheel speeds (left, right) for a straight move at `speed` (negative: backwards) that keeps
/// both wheels' travel equal: `skew_mm` is right minus left travel so far.
pub fn straight(speed: f64, skew_mm: f64, gain: f64) -> (i16, i16) {
    let c = (gain * skew_mm).clamp(-0.2 * speed.abs(), 0.2 * speed.abs());
    (to_wheel(speed + c), to_wheel(speed - c))
}

/// Wheel speeds (left, right) for a spin in place, counter-clockwise for positive `speed`.
pub fn spin(speed: f64) -> (i16, i16) {
    (to_wheel(-speed), to_wheel(speed))
}

fn to_wheel(v: f64) -> i16 {
    let limit = super::opcode::MAX_SPEED_MM_S as f64;
    v.round().clamp(-limit, limit) as i16
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ramp_starts_and_ends_slow_and_cruises_between() {
        let v = |d, r| ramp_speed(d, r, 300.0, 40.0, 500.0);
        assert_eq!(v(0.0, 400.0), 40.0);
        assert_eq!(v(200.0, 200.0), 300.0);
        assert!((v(400.0, 0.0) - 40.0).abs() < 1e-9);
        assert!(v(10.0, 390.0) > 40.0 && v(10.0, 390.0) < 300.0);
    }

    #[test]
    fn speeds_stay_inside_the_wheel_limit() {
        assert_eq!(straight(900.0, 0.0, 1.0), (500, 500));
        assert_eq!(spin(-120.0), (120, -120));
        // Right wheel ahead: slow it down, speed the left up.
        let (l, r) = straight(200.0, 10.0, 2.0);
        assert!(l > 200 && r < 200);
    }
}
