//! The simulated robot: collision semantics, turns, noise and determinism.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::sync::Arc;
use vmsr_runtime::config::RobotConfig;
use vmsr_runtime::hal::{Base, Outcome};
use vmsr_runtime::{Action, Pose};
use vmsr_sim::robot::read_pose;
use vmsr_sim::{random_free_pose, Building, OccupancyGrid, Region, RegionKind, SimRobot};

/// A 4 m x 2 m room (walls one cell thick) with nothing in it.
fn room() -> Arc<Building> {
    let (w, h) = (80, 40);
    let region = Region {
        id: 0,
        kind: RegionKind::Room,
        name: "room".into(),
    };
    let mut g = OccupancyGrid::new(w, h, 0.05, (0.0, 0.0), vec![region]);
    for j in 1..h - 1 {
        for i in 1..w - 1 {
            g.set_free(i, j, true);
        }
    }
    Arc::new(Building::new("box", g, 7))
}

fn config(noise: f32) -> RobotConfig {
    RobotConfig {
        radius_m: 0.18,
        step_m: 0.4,
        turn_deg: 30.0,
        noise,
    }
}

fn close(a: f32, b: f32) -> bool {
    (a - b).abs() < 1e-4
}

#[test]
fn forward_moves_one_step_and_turns_rotate() {
    let mut robot = SimRobot::new(room(), &config(0.0), Pose::new(1.0, 1.0, 0.0), 0);
    assert_eq!(robot.execute(Action::Forward).unwrap(), Outcome::Moved);
    let p = robot.pose().unwrap();
    assert!(close(p.x, 1.4) && close(p.y, 1.0), "{p:?}");
    assert_eq!(robot.execute(Action::Left).unwrap(), Outcome::Turned);
    assert!(close(robot.pose().unwrap().heading, 30f32.to_radians()));
    assert_eq!(robot.execute(Action::Right).unwrap(), Outcome::Turned);
    assert_eq!(robot.execute(Action::Right).unwrap(), Outcome::Turned);
    assert!(close(robot.pose().unwrap().heading, -30f32.to_radians()));
    assert_eq!(robot.execute(Action::Stay).unwrap(), Outcome::Stayed);
    assert!(close(robot.pose().unwrap().x, 1.4));
}

#[test]
fn blocked_forward_stays_in_place_and_reports_a_collision() {
    // Facing the east wall (inner face at x = 3.95): from x = 3.5 the disc would reach 4.08.
    let start = Pose::new(3.5, 1.0, 0.0);
    let mut robot = SimRobot::new(room(), &config(0.0), start, 0);
    assert_eq!(robot.execute(Action::Forward).unwrap(), Outcome::Collided);
    assert_eq!(robot.pose().unwrap(), start);
    assert_eq!(robot.collisions(), 1);
    // A step that ends just clear of the wall succeeds: 3.36 + 0.4 + 0.18 = 3.95 - 0.01.
    robot.set_pose(Pose::new(3.36, 1.0, 0.0));
    assert_eq!(robot.execute(Action::Forward).unwrap(), Outcome::Moved);
    // Turning next to a wall never collides.
    for _ in 0..12 {
        assert_eq!(robot.execute(Action::Left).unwrap(), Outcome::Turned);
    }
}

#[test]
fn swept_disc_catches_a_thin_wall_the_endpoints_miss() {
    // A one-cell wall across the room at x = 2.0 .. 2.05; both ends of the step are clear of it.
    let mut b = (*room()).clone();
    for j in 0..40 {
        b.grid.set_free(40, j, false);
    }
    assert!(b.disc_is_free(1.6, 1.0, 0.18) && b.disc_is_free(2.45, 1.0, 0.18));
    let cfg = RobotConfig {
        step_m: 0.85,
        ..config(0.0)
    };
    let mut robot = SimRobot::new(Arc::new(b), &cfg, Pose::new(1.6, 1.0, 0.0), 0);
    assert_eq!(robot.execute(Action::Forward).unwrap(), Outcome::Collided);
    assert!(close(robot.pose().unwrap().x, 1.6));
}

#[test]
fn pose_handle_follows_the_robot() {
    let mut robot = SimRobot::new(room(), &config(0.0), Pose::new(1.0, 1.0, 0.0), 0);
    let handle = robot.pose_handle();
    robot.execute(Action::Forward).unwrap();
    assert!(close(read_pose(&handle).x, 1.4));
    robot.set_pose(Pose::new(2.0, 1.5, 1.0));
    assert_eq!(read_pose(&handle), Pose::new(2.0, 1.5, 1.0));
}

#[test]
fn noise_is_bounded_seeded_and_varies() {
    let run = |seed: u64| {
        let mut robot = SimRobot::new(room(), &config(0.2), Pose::new(0.5, 1.0, 0.0), seed);
        let mut moves = Vec::new();
        for _ in 0..6 {
            let before = robot.pose().unwrap();
            assert_eq!(robot.execute(Action::Forward).unwrap(), Outcome::Moved);
            moves.push(robot.pose().unwrap().x - before.x);
            robot.set_pose(before);
        }
        moves
    };
    let a = run(3);
    assert_eq!(a, run(3), "same seed, same moves");
    assert_ne!(a, run(4));
    // Truncated at 2σ = 40 % of the step.
    assert!(
        a.iter()
            .all(|d| (0.4 * 0.6 - 1e-4..=0.4 * 1.4 + 1e-4).contains(d)),
        "{a:?}"
    );
    assert!(a.iter().any(|d| !close(*d, 0.4)));
    let f = vmsr_sim::robot::truncated_normal_factor;
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let draws: Vec<f32> = (0..2000).map(|_| f(0.2, &mut rng)).collect();
    assert!(draws.iter().all(|x| (0.6..=1.4).contains(x)));
    let mean = draws.iter().sum::<f32>() / draws.len() as f32;
    assert!((mean - 1.0).abs() < 0.02, "{mean}");
}

#[test]
fn random_free_pose_fits_the_disc_and_is_seeded() {
    let b = room();
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let poses: Vec<Pose> = (0..50)
        .map(|_| random_free_pose(&b, 0.18, &mut rng).unwrap())
        .collect();
    assert!(poses.iter().all(|p| b.disc_is_free(p.x, p.y, 0.18)));
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    assert_eq!(poses[0], random_free_pose(&b, 0.18, &mut rng).unwrap());
    // A disc bigger than the room is refused by name.
    let e = random_free_pose(&b, 1.5, &mut rng).unwrap_err().to_string();
    assert!(e.contains("box") && e.contains("1.5"), "{e}");
}
