//! Planar robot pose in world coordinates, and the geometry done with it (nalgebra).
//!
//! A [`Pose`] keeps the three numbers the run log and the datasets store; every computation on
//! it goes through nalgebra's `Isometry2` (robot frame to world frame). The formulas are laid
//! out so that they give the same bits as the plain trigonometry they replaced, which keeps run
//! logs and datasets of a seed unchanged (tested below).

use nalgebra::{Isometry2, Point2, Vector2};
use serde::{Deserialize, Serialize};

/// Position in metres and heading in radians, counter-clockwise from the world +x axis.
///
/// World frame: x to the east, y to the north, as in ROS maps (origin at the map's lower-left).
/// Robot frame: x ahead, y to the left.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    pub x: f32,
    pub y: f32,
    pub heading: f32,
}

impl Pose {
    pub fn new(x: f32, y: f32, heading: f32) -> Pose {
        Pose {
            x,
            y,
            heading: wrap_angle(heading),
        }
    }

    /// The robot frame in the world: robot-frame points map to world points.
    pub fn isometry(&self) -> Isometry2<f32> {
        Isometry2::new(Vector2::new(self.x, self.y), self.heading)
    }

    /// The pose of a robot frame given in the world (heading wrapped to (-π, π]).
    pub fn from_isometry(iso: &Isometry2<f32>) -> Pose {
        let t = iso.translation.vector;
        Pose::new(t.x, t.y, iso.rotation.angle())
    }

    pub fn position(&self) -> Point2<f32> {
        Point2::new(self.x, self.y)
    }

    /// Unit vector the robot faces, in the world.
    pub fn direction(&self) -> Vector2<f32> {
        self.isometry().rotation * Vector2::x()
    }

    /// The world point `local` is at, `local` given in the robot frame (x ahead, y left).
    pub fn to_world(&self, local: Point2<f32>) -> Point2<f32> {
        self.isometry() * local
    }

    /// The world point `distance` metres straight ahead.
    pub fn ahead(&self, distance: f32) -> Point2<f32> {
        self.to_world(Point2::new(distance, 0.0))
    }

    /// The same position turned by `angle` radians (counter-clockwise), heading wrapped.
    pub fn turned(&self, angle: f32) -> Pose {
        Pose::new(self.x, self.y, self.heading + angle)
    }

    /// The same heading at another position.
    pub fn moved_to(&self, p: Point2<f32>) -> Pose {
        Pose::new(p.x, p.y, self.heading)
    }

    /// Euclidean distance between two positions, ignoring heading.
    pub fn distance(&self, other: &Pose) -> f32 {
        nalgebra::distance(&self.position(), &other.position())
    }

    /// A point goal as the goal tasks give it to the meta-controller: (distance in metres,
    /// bearing in radians counter-clockwise from the heading, in (-π, π]).
    pub fn goal_vector(&self, goal: Point2<f32>) -> [f32; 2] {
        let d = goal - self.position();
        [d.norm(), wrap_angle(d.y.atan2(d.x) - self.heading)]
    }
}

/// Wraps an angle to (-π, π].
pub fn wrap_angle(a: f32) -> f32 {
    use std::f32::consts::PI;
    let mut a = a % (2.0 * PI);
    if a <= -PI {
        a += 2.0 * PI;
    } else if a > PI {
        a -= 2.0 * PI;
    }
    a
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use std::f32::consts::{FRAC_PI_2, PI};

    #[test]
    fn wraps_into_half_open_interval() {
        assert!((wrap_angle(3.0 * PI) - PI).abs() < 1e-5);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-5);
        assert!((wrap_angle(0.5) - 0.5).abs() < 1e-6);
    }

    /// The isometry forms give the bits of the trigonometry they replaced (the simulator's
    /// forward step, the goal vector), so logs and datasets of a seed do not change.
    #[test]
    fn isometry_forms_match_the_plain_trigonometry_bit_for_bit() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        for _ in 0..100_000 {
            let p = Pose::new(
                rng.random_range(-50.0..50.0),
                rng.random_range(-50.0..50.0),
                rng.random_range(-PI..PI),
            );
            let d: f32 = rng.random_range(0.0..0.6);
            let a = p.ahead(d);
            let (c, s) = (p.heading.cos(), p.heading.sin());
            assert_eq!(a.x.to_bits(), (p.x + d * c).to_bits(), "{p:?} {d}");
            assert_eq!(a.y.to_bits(), (p.y + d * s).to_bits(), "{p:?} {d}");
            let g = Point2::new(rng.random_range(-50.0..50.0), rng.random_range(-50.0..50.0));
            let (dx, dy) = (g.x - p.x, g.y - p.y);
            let v = p.goal_vector(g);
            assert_eq!(v[0].to_bits(), (dx * dx + dy * dy).sqrt().to_bits());
            assert_eq!(
                v[1].to_bits(),
                wrap_angle(dy.atan2(dx) - p.heading).to_bits()
            );
            let dir = p.direction();
            assert_eq!(
                (dir.x.to_bits(), dir.y.to_bits()),
                (c.to_bits(), s.to_bits())
            );
        }
    }

    #[test]
    fn robot_frame_is_x_ahead_y_left() {
        let p = Pose::new(1.0, 2.0, FRAC_PI_2);
        let w = p.to_world(Point2::new(2.0, 1.0));
        assert!(
            (w.x - 0.0).abs() < 1e-6 && (w.y - 4.0).abs() < 1e-6,
            "{w:?}"
        );
        let back = Pose::from_isometry(&p.isometry());
        assert!((back.heading - p.heading).abs() < 1e-6 && back.x == p.x && back.y == p.y);
        let v = p.goal_vector(w);
        assert!((v[0] - 5f32.sqrt()).abs() < 1e-6 && v[1] > 0.0, "{v:?}");
    }
}
