//! The expert: exact length, pure moves in its own action space, never a collision, clear of
//! walls, reaches its goals, same seed same walk, and bad settings refused by name.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use vmsr_sim::building::{generate, FloorSize};
use vmsr_sim::expert::{self, ExpertPlanner, ExpertSettings};
use vmsr_sim::{Building, OccupancyGrid, Region, RegionKind};

fn floor() -> Building {
    generate(
        "expert-floor",
        11,
        FloorSize {
            width_m: 20.0,
            height_m: 18.0,
        },
    )
}

#[test]
fn walks_have_exact_length_pure_moves_and_never_collide() {
    let b = floor();
    for (n, (step, turn)) in [(0.3, 40.0), (0.6, 24.0), (0.9, 20.0)]
        .into_iter()
        .enumerate()
    {
        let settings = ExpertSettings::new(step, turn, 0.18);
        let mut rng = ChaCha8Rng::seed_from_u64(n as u64);
        let steps = expert::walk(&b, &settings, 80, &mut rng).unwrap();
        assert_eq!(steps.len(), 80);
        assert!(b.disc_is_free(steps[0].pose_before.x, steps[0].pose_before.y, 0.18));
        for (k, s) in steps.iter().enumerate() {
            if k > 0 {
                assert_eq!(
                    s.pose_before,
                    steps[k - 1].pose_after,
                    "move {k} starts where {} ended",
                    k - 1
                );
            }
            let p = s.pose_before;
            if s.forward_m > 0.0 {
                assert_eq!(s.turn_rad, 0.0);
                assert!((s.forward_m - step).abs() < 1e-6);
                let q = s.pose_after;
                assert!(((q.x - p.x).hypot(q.y - p.y) - step).abs() < 1e-4);
                assert!(
                    b.segment_is_free((p.x, p.y), (q.x, q.y), 0.18),
                    "move {k} collides"
                );
                assert_eq!(s.robot_action(), vmsr_runtime::Action::Forward);
            } else {
                assert!(
                    (s.turn_rad.abs() - f32::to_radians(turn)).abs() < 1e-4,
                    "move {k}: {}",
                    s.turn_rad
                );
                assert_eq!((s.pose_after.x, s.pose_after.y), (p.x, p.y));
            }
        }
        let forwards = steps.iter().filter(|s| s.forward_m > 0.0).count();
        assert!(
            forwards > 30,
            "an expert mostly walks: {forwards} forwards of 80"
        );
    }
}

#[test]
fn expert_reaches_its_goals() {
    let b = floor();
    let settings = ExpertSettings::new(0.6, 30.0, 0.18);
    let planner = ExpertPlanner::new(&b, &settings).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let (mut reached, mut aimed) = (0, 0);
    for _ in 0..3 {
        let w = planner.walk(200, &mut rng).unwrap();
        let last = w.steps.last().unwrap().pose_after;
        assert!(w.goals_reached >= 1, "reached none of {:?}", w.goals);
        reached += w.goals_reached;
        // Every goal but the last was either reached or given up; count the settled ones.
        aimed += w.goals.len() - 1;
        assert!(w.poses().len() == 201 && w.poses()[200] == last);
        for p in w.poses() {
            assert!(
                b.disc_is_free(p.x, p.y, 0.2),
                "the expert keeps clear of walls at {p:?}"
            );
        }
    }
    println!("reached {reached} of {aimed} settled goals");
    assert!(
        reached * 10 >= aimed * 9,
        "reached {reached} of {aimed} goals"
    );
}

#[test]
fn same_seed_same_walk() {
    let b = floor();
    let settings = ExpertSettings::sample_video(0.18, &mut ChaCha8Rng::seed_from_u64(1));
    assert!(expert::VIDEO_STEPS_M.contains(&settings.step_m));
    assert!(expert::VIDEO_TURNS_DEG.contains(&settings.turn_deg));
    let a = expert::walk(&b, &settings, 40, &mut ChaCha8Rng::seed_from_u64(2)).unwrap();
    let again = expert::walk(&b, &settings, 40, &mut ChaCha8Rng::seed_from_u64(2)).unwrap();
    let other = expert::walk(&b, &settings, 40, &mut ChaCha8Rng::seed_from_u64(3)).unwrap();
    assert_eq!(a, again);
    assert_ne!(a, other);
    let (h, pitch) = expert::sample_video_camera(&mut ChaCha8Rng::seed_from_u64(4));
    assert!((0.8..=1.6).contains(&h) && (-35.0..=-5.0).contains(&pitch));
}

#[test]
fn bad_settings_and_cramped_buildings_are_refused() {
    let b = floor();
    let e = expert::walk(
        &b,
        &ExpertSettings::new(0.0, 30.0, 0.18),
        10,
        &mut ChaCha8Rng::seed_from_u64(0),
    );
    assert!(e.unwrap_err().to_string().contains("expert.step_m"));
    let e = expert::walk(
        &b,
        &ExpertSettings::new(0.3, 300.0, 0.18),
        10,
        &mut ChaCha8Rng::seed_from_u64(0),
    );
    assert!(e.unwrap_err().to_string().contains("expert.turn_deg"));
    // A 1 m x 1 m cupboard has no room to walk in.
    let region = Region {
        id: 0,
        kind: RegionKind::Room,
        name: "cupboard".into(),
    };
    let mut g = OccupancyGrid::new(24, 24, 0.05, (0.0, 0.0), vec![region]);
    for j in 2..22 {
        for i in 2..22 {
            g.set_free(i, j, true);
        }
    }
    let cupboard = Building::new("cupboard", g, 0);
    let e = expert::walk(
        &cupboard,
        &ExpertSettings::new(0.3, 30.0, 0.18),
        10,
        &mut ChaCha8Rng::seed_from_u64(0),
    );
    let e = e.unwrap_err().to_string();
    assert!(e.contains("cupboard") && e.contains("m²"), "{e}");
}
