//! Renderer throughput: how many first-person frames one thread draws per second.
//!
//! Poses are drawn once, before timing, uniformly over the building's free space (seeded), so
//! the figure covers corridors, rooms and views into walls alike, and the timed loop does
//! nothing but render into one reused frame.

use crate::render::Renderer;
use crate::robot::random_free_pose;
use crate::SimError;
use image::RgbImage;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use std::time::{Duration, Instant};
use vmsr_runtime::map::Building;
use vmsr_runtime::pose::Pose;

/// What one benchmark run measured.
#[derive(Clone, Debug, Serialize)]
pub struct RenderBench {
    pub building: String,
    pub width: u32,
    pub height: u32,
    pub frames: u64,
    pub seconds: f64,
    pub frames_per_second: f64,
    /// CPU time this thread spent rendering (Linux schedstat), and frames per CPU second: on
    /// a shared machine the wall-clock rate also counts time other processes held the core.
    pub cpu_seconds: Option<f64>,
    pub frames_per_cpu_second: Option<f64>,
    pub nanoseconds_per_pixel: f64,
    /// Megabytes of RGB output per second.
    pub megabytes_per_second: f64,
}

/// `poses` distinct random free poses in `building` (radius 0.18 m), seeded.
pub fn bench_poses(building: &Building, count: usize, seed: u64) -> Result<Vec<Pose>, SimError> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..count)
        .map(|_| random_free_pose(building, 0.18, &mut rng))
        .collect()
}

/// Renders `poses` round robin for at least `min_time` (and at least one round) on this thread.
pub fn bench_render(
    building_name: &str,
    renderer: &Renderer,
    poses: &[Pose],
    min_time: Duration,
) -> RenderBench {
    let cam = *renderer.camera();
    let mut frame = RgbImage::new(cam.width, cam.height);
    // Warm caches and the scratch buffer outside the timed loop.
    for pose in poses.iter().take(16) {
        renderer.render(pose, &mut frame);
    }
    let cpu_start = thread_cpu_seconds();
    let start = Instant::now();
    let mut frames = 0u64;
    loop {
        for pose in poses {
            renderer.render(pose, &mut frame);
        }
        frames += poses.len() as u64;
        if start.elapsed() >= min_time || poses.is_empty() {
            break;
        }
    }
    std::hint::black_box(&frame);
    let seconds = start.elapsed().as_secs_f64().max(1e-9);
    let cpu_seconds = match (cpu_start, thread_cpu_seconds()) {
        (Some(a), Some(b)) if b > a => Some(b - a),
        _ => None,
    };
    let pixels = frames as f64 * cam.width as f64 * cam.height as f64;
    RenderBench {
        building: building_name.to_string(),
        width: cam.width,
        height: cam.height,
        frames,
        seconds,
        frames_per_second: frames as f64 / seconds,
        cpu_seconds,
        frames_per_cpu_second: cpu_seconds.map(|c| frames as f64 / c),
        nanoseconds_per_pixel: seconds * 1e9 / pixels.max(1.0),
        megabytes_per_second: pixels * 3.0 / seconds / 1e6,
    }
}

/// CPU time of the calling thread in seconds, from `/proc/thread-self/schedstat` (its first
/// field is nanoseconds on the CPU); `None` where that file does not exist.
pub fn thread_cpu_seconds() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    let ns: u64 = text.split_whitespace().next()?.parse().ok()?;
    Some(ns as f64 * 1e-9)
}
