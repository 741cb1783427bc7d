//! The simulator's `hal::Camera`: renders the robot's true pose, read through the shared
//! [`PoseHandle`] at capture time, so the control loop sees exactly what the base did.

use crate::render::Renderer;
use crate::robot::{read_pose, PoseHandle};
use image::RgbImage;
use vmsr_runtime::hal::{Camera, ErrorType};

/// A camera riding on a [`crate::SimRobot`]: capture never fails.
pub struct SimCamera {
    renderer: Renderer,
    pose: PoseHandle,
}

impl SimCamera {
    /// `pose` is usually `SimRobot::pose_handle()`.
    pub fn new(renderer: Renderer, pose: PoseHandle) -> SimCamera {
        SimCamera { renderer, pose }
    }

    pub fn renderer(&self) -> &Renderer {
        &self.renderer
    }
}

impl ErrorType for SimCamera {
    type Error = std::convert::Infallible;
}

impl Camera for SimCamera {
    /// Renders into `frame`, resizing it to the camera's resolution first if it differs.
    fn capture(&mut self, frame: &mut RgbImage) -> Result<(), Self::Error> {
        let pose = read_pose(&self.pose);
        self.renderer.render(&pose, frame);
        Ok(())
    }
}
