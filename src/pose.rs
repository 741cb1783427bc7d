//! Planar robot pose in world coordinates.

use serde::{Deserialize, Serialize};

/// Position in metres and heading in radians, counter-clockwise from the world +x axis.
///
/// World frame: x to the east, y to the north, as in ROS maps (origin at the map's lower-left).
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

    /// Unit vector the robot faces.
    pub fn direction(&self) -> (f32, f32) {
        (self.heading.cos(), self.heading.sin())
    }

    /// Euclidean distance between two positions, ignoring heading.
    pub fn distance(&self, other: &Pose) -> f32 {
        ((self.x - other.x).powi(2) + (self.y - other.y).powi(2)).sqrt()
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
    use std::f32::consts::PI;

    #[test]
    fn wraps_into_half_open_interval() {
        assert!((wrap_angle(3.0 * PI) - PI).abs() < 1e-5);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-5);
        assert!((wrap_angle(0.5) - 0.5).abs() < 1e-6);
    }
}
