//! The goal tasks: episode ranges, an oracle that follows the geodesic succeeds under both
//! rules, random actions mostly fail, Habitat's stop rule, determinism, auto-reset and errors.

use std::sync::{Arc, OnceLock};
use vmsr_runtime::pose::Pose;
use vmsr_runtime::Action;
use vmsr_sim::tasks::{GoalEnv, GoalEnvConfig, RewardKind, Scoring, Task, TaskError, VecEnv};
use vmsr_sim::{splits, Building, OccupancyGrid, Region, RegionKind, CELL_M};

fn test_building() -> Arc<Building> {
    static B: OnceLock<Arc<Building>> = OnceLock::new();
    Arc::clone(B.get_or_init(|| Arc::new(splits::building("test").unwrap())))
}

fn config(task: &str, scoring: Scoring) -> GoalEnvConfig {
    let mut c = GoalEnvConfig::new(Task::parse(task).unwrap());
    c.scoring = scoring;
    c
}

struct Buffers {
    frame: Vec<u8>,
    goal: [f32; 2],
}

fn buffers(c: &GoalEnvConfig) -> Buffers {
    Buffers {
        frame: vec![0; c.frame_len()],
        goal: [0.0; 2],
    }
}

/// Where `action` takes the robot, as the simulator moves it (no noise).
fn simulate(env: &GoalEnv, p: Pose, action: Action) -> Pose {
    let r = &env.config().robot;
    match action {
        Action::Stay => p,
        Action::Left => Pose::new(p.x, p.y, p.heading + r.turn_deg.to_radians()),
        Action::Right => Pose::new(p.x, p.y, p.heading - r.turn_deg.to_radians()),
        Action::Forward => {
            let to = p.ahead(r.step_m);
            if env
                .building()
                .segment_is_free((p.x, p.y), (to.x, to.y), r.radius_m)
            {
                p.moved_to(to)
            } else {
                p
            }
        }
    }
}

/// How far from done a pose is: Euclidean to a PointGoal goal once close (the success test
/// is Euclidean), else geodesic down the goal's field.
fn remaining(env: &mut GoalEnv, p: Pose) -> f32 {
    let geodesic = env.distance_to_goal(p.x, p.y);
    match env.episode().goal {
        Some((gx, gy)) if geodesic < 1.0 => (p.x - gx).hypot(p.y - gy),
        _ => geodesic,
    }
}

/// The robot is where the scoring rule counts the goal reached.
fn at_goal(env: &GoalEnv, p: Pose, radius: f32) -> bool {
    match env.episode().goal {
        Some((gx, gy)) => (p.x - gx).hypot(p.y - gy) <= radius,
        None => env
            .building()
            .region_at_point(p.x, p.y)
            .is_some_and(|r| r.kind == RegionKind::Washroom),
    }
}

/// Follows the geodesic downhill: the first move of the best sequence of up to five turns and
/// steps (seven near the goal, where the last few centimetres need a finer search; a small
/// per-move cost prefers short ones; a turn is never undone at once); STOP once at the goal.
fn oracle(env: &mut GoalEnv, radius: f32) -> Action {
    let here = env.pose();
    if at_goal(env, here, radius) {
        return Action::Stay;
    }
    let max_depth = if remaining(env, here) < 1.0 { 7 } else { 5 };
    let moves = [Action::Forward, Action::Left, Action::Right];
    let mut best = (f32::INFINITY, Action::Forward);
    let mut stack = vec![(here, 0u32, Action::Stay, Action::Stay)];
    while let Some((p, depth, first, last)) = stack.pop() {
        if depth > 0 {
            let score = remaining(env, p) + 0.02 * depth as f32;
            if score < best.0 {
                best = (score, first);
            }
        }
        if depth < max_depth {
            for a in moves {
                let undo = matches!(
                    (last, a),
                    (Action::Left, Action::Right) | (Action::Right, Action::Left)
                );
                if undo {
                    continue;
                }
                let q = simulate(env, p, a);
                if a == Action::Forward && q == p {
                    continue;
                }
                stack.push((q, depth + 1, if depth == 0 { a } else { first }, a));
            }
        }
    }
    best.1
}

/// Runs `episodes` oracle episodes; returns (success rate, mean SPL over successes).
fn run_oracle(task: &str, scoring: Scoring, episodes: usize) -> (f32, f32) {
    let c = config(task, scoring);
    let radius = match scoring {
        Scoring::Paper => c.scoring.point_radius_m(c.robot.step_m),
        Scoring::Habitat => vmsr_sim::tasks::scoring::HABITAT_RADIUS_M,
    };
    let mut b = buffers(&c);
    let mut env = GoalEnv::new(test_building(), c, 7).unwrap();
    let (mut successes, mut spl) = (0, 0.0);
    for _ in 0..episodes {
        env.reset(&mut b.frame, &mut b.goal).unwrap();
        loop {
            let a = oracle(&mut env, radius);
            let step = env.step(a, &mut b.frame, &mut b.goal).unwrap();
            if step.done {
                if step.info.success {
                    successes += 1;
                    spl += step.info.spl;
                } else if std::env::var_os("ORACLE_DEBUG").is_some() {
                    eprintln!(
                        "failed {task} {scoring:?}: {:?} at {:?} goal {:?}",
                        step.info,
                        env.pose(),
                        env.episode().goal
                    );
                }
                break;
            }
        }
    }
    let rate = successes as f32 / episodes as f32;
    (rate, spl / successes.max(1) as f32)
}

#[test]
fn episodes_start_in_the_papers_distance_ranges() {
    for (task, lo, hi) in [("pointgoal", 10.0, 17.0), ("areagoal", 10.0, 23.0)] {
        let c = config(task, Scoring::Paper);
        let mut b = buffers(&c);
        let mut env = GoalEnv::new(test_building(), c, 3).unwrap();
        for _ in 0..40 {
            env.reset(&mut b.frame, &mut b.goal).unwrap();
            let d = env.episode().geodesic_start;
            assert!(
                d >= lo * 0.4 - 1e-4 && d <= hi * 0.4 + 1e-4,
                "{task}: start {d} m"
            );
            let p = env.pose();
            assert!(env.building().disc_is_free(p.x, p.y, 0.18));
            match env.episode().goal {
                Some(_) => {
                    // The goal vector is the Euclidean view of a geodesic that is no shorter.
                    assert!(
                        b.goal[0] > 0.0 && b.goal[0] <= d + 0.1,
                        "{:?} vs {d}",
                        b.goal
                    );
                    assert!(b.goal[1].abs() <= std::f32::consts::PI);
                }
                None => assert_eq!(b.goal, [0.0, 0.0]),
            }
        }
    }
}

#[test]
fn goal_vector_follows_the_robot() {
    let c = config("pointgoal", Scoring::Paper);
    let mut b = buffers(&c);
    let mut env = GoalEnv::new(test_building(), c, 11).unwrap();
    env.reset(&mut b.frame, &mut b.goal).unwrap();
    let before = b.goal;
    env.step(Action::Left, &mut b.frame, &mut b.goal).unwrap();
    // A left turn of 30° leaves the distance and turns the goal 30° clockwise in view.
    assert!((b.goal[0] - before[0]).abs() < 1e-4);
    let turned = vmsr_runtime::pose::wrap_angle(before[1] - 30f32.to_radians());
    assert!(
        (b.goal[1] - turned).abs() < 1e-3,
        "{:?} {:?}",
        before,
        b.goal
    );
}

#[test]
fn oracle_succeeds_with_near_shortest_paths_under_both_rules() {
    for task in ["pointgoal", "areagoal"] {
        for scoring in [Scoring::Paper, Scoring::Habitat] {
            let (rate, spl) = run_oracle(task, scoring, 20);
            eprintln!("oracle {task} {scoring:?}: success {rate:.2}, SPL {spl:.3}");
            assert!(rate >= 0.9, "{task} {scoring:?}: success rate {rate}");
            assert!(spl >= 0.85, "{task} {scoring:?}: SPL {spl}");
        }
    }
}

#[test]
fn random_actions_mostly_fail() {
    for task in ["pointgoal", "areagoal"] {
        let c = config(task, Scoring::Paper);
        let mut env = VecEnv::new(test_building(), c, 8, 5).unwrap();
        env.reset().unwrap();
        let mut rng = 0x1234_5678u64;
        let (mut episodes, mut successes) = (0, 0);
        while episodes < 200 {
            let actions: Vec<u8> = (0..8)
                .map(|_| {
                    rng = rng
                        .wrapping_mul(6364136223846793005)
                        .wrapping_add(1442695040888963407);
                    (rng >> 62) as u8
                })
                .collect();
            env.step(&actions).unwrap();
            for (i, &d) in env.dones().iter().enumerate() {
                if d == 1 {
                    episodes += 1;
                    let info = env.last_episode()[i].unwrap();
                    successes += usize::from(info.success);
                    assert!(info.distance_left.is_finite(), "{info:?}");
                }
            }
        }
        let rate = successes as f32 / episodes as f32;
        eprintln!("random {task}: success {rate:.3} over {episodes}");
        assert!(rate < 0.2, "{task}: random success rate {rate}");
    }
}

#[test]
fn habitat_stop_far_fails_and_stop_near_succeeds() {
    let c = config("pointgoal", Scoring::Habitat);
    let mut b = buffers(&c);
    let mut env = GoalEnv::new(test_building(), c, 9).unwrap();
    env.reset(&mut b.frame, &mut b.goal).unwrap();
    let step = env.step(Action::Stay, &mut b.frame, &mut b.goal).unwrap();
    assert!(
        step.done && !step.info.success && step.info.spl == 0.0,
        "{step:?}"
    );
    assert!(matches!(
        env.step(Action::Forward, &mut b.frame, &mut b.goal),
        Err(TaskError::EpisodeOver)
    ));
    // Walk in, then stop: success, and the last reward carries the bonus.
    env.reset(&mut b.frame, &mut b.goal).unwrap();
    loop {
        let a = oracle(&mut env, vmsr_sim::tasks::scoring::HABITAT_RADIUS_M);
        let step = env.step(a, &mut b.frame, &mut b.goal).unwrap();
        if step.done {
            assert_eq!(a, Action::Stay, "{step:?}");
            assert!(step.info.success && step.info.spl > 0.5, "{step:?}");
            assert!(step.reward > 9.0, "{step:?}");
            break;
        }
    }
}

#[test]
fn dense_rewards_add_up_to_the_geodesic_progress() {
    let mut c = config("pointgoal", Scoring::Paper);
    c.reward = RewardKind::Dense;
    let mut b = buffers(&c);
    let mut env = GoalEnv::new(test_building(), c, 21).unwrap();
    env.reset(&mut b.frame, &mut b.goal).unwrap();
    let start = env.episode().geodesic_start;
    let (mut total, mut steps) = (0.0f32, 0);
    loop {
        let a = oracle(&mut env, 0.4);
        let step = env.step(a, &mut b.frame, &mut b.goal).unwrap();
        total += step.reward;
        steps += 1;
        if step.done {
            let expected = start - step.info.distance_left - 0.01 * steps as f32
                + if step.info.success { 10.0 } else { 0.0 };
            assert!((total - expected).abs() < 1e-3, "{total} vs {expected}");
            break;
        }
    }
}

#[test]
fn same_seed_same_frames_and_rewards() {
    let run = |seed: u64| {
        let mut env = VecEnv::new(
            test_building(),
            config("pointgoal", Scoring::Paper),
            4,
            seed,
        )
        .unwrap();
        env.reset().unwrap();
        let mut bytes = env.frames().to_vec();
        let mut numbers = Vec::new();
        for t in 0..150u32 {
            let actions: Vec<u8> = (0..4).map(|i| ((t * 7 + i * 3) % 4) as u8).collect();
            env.step(&actions).unwrap();
            bytes.extend_from_slice(env.frames());
            bytes.extend_from_slice(env.dones());
            numbers.extend_from_slice(env.rewards());
            numbers.extend_from_slice(env.goals());
        }
        (bytes, numbers)
    };
    let a = run(42);
    assert!(a == run(42), "same seed, different episodes");
    assert!(a.0 != run(43).0, "different seeds, same frames");
}

#[test]
fn auto_reset_returns_the_first_frame_of_the_next_episode() {
    let mut c = config("pointgoal", Scoring::Paper);
    c.budget = Some(5);
    let mut env = VecEnv::new(test_building(), c.clone(), 3, 0).unwrap();
    env.reset().unwrap();
    let frame_len = c.frame_len();
    for t in 1..=5 {
        env.step(&[1, 2, 0]).unwrap();
        let done = t == 5;
        assert_eq!(env.dones(), &[u8::from(done); 3][..], "step {t}");
    }
    let renderer = vmsr_sim::render::Renderer::new(test_building(), c.camera).unwrap();
    let mut frame = vec![0; frame_len];
    for (i, e) in env.envs().iter().enumerate() {
        let last = env.last_episode()[i].expect("finished episode kept");
        assert_eq!(last.steps, 5);
        assert!(!last.success);
        // The env is at the start of a new episode, and that is what the buffers show.
        assert_eq!(e.info().steps, 0);
        assert_eq!(e.pose(), e.episode().start);
        renderer.render_into(&e.pose(), &mut frame).unwrap();
        assert!(frame == env.frames()[i * frame_len..(i + 1) * frame_len]);
        assert_eq!(
            env.goals()[i * 2..i * 2 + 2],
            e.episode().goal_vector(&e.pose())
        );
    }
    // The next step is the new episode's first.
    env.step(&[3, 3, 3]).unwrap();
    assert!(env.envs().iter().all(|e| e.info().steps == 1));
}

/// A closed 3 m x 3 m room with nothing else in it.
fn tiny_building(kind: RegionKind) -> Arc<Building> {
    let cells = (3.0 / CELL_M) as usize;
    let region = Region {
        id: 0,
        kind,
        name: "room".into(),
    };
    let mut grid = OccupancyGrid::new(cells, cells, CELL_M, (0.0, 0.0), vec![region]);
    for j in 2..cells - 2 {
        for i in 2..cells - 2 {
            grid.set_free(i, j, true);
        }
    }
    Arc::new(Building::new("tiny", grid, 1))
}

#[test]
fn bad_inputs_are_refused_by_name() {
    let e = Task::parse("objectgoal").unwrap_err().to_string();
    assert!(
        e.contains("task `objectgoal`") && e.contains("pointgoal"),
        "{e}"
    );
    let e = Scoring::parse("gym").unwrap_err().to_string();
    assert!(e.contains("scoring `gym`") && e.contains("habitat"), "{e}");
    let e = RewardKind::parse("shaped").unwrap_err().to_string();
    assert!(e.contains("reward `shaped`"), "{e}");

    let c = config("pointgoal", Scoring::Paper);
    let mut env = VecEnv::new(test_building(), c.clone(), 2, 0).unwrap();
    env.reset().unwrap();
    let before = env.frames().to_vec();
    let e = env.step(&[0, 4]).unwrap_err().to_string();
    assert!(e.contains("env 1") && e.contains("action 4"), "{e}");
    assert!(before == env.frames(), "a refused step moved something");
    let e = env.step(&[0]).unwrap_err().to_string();
    assert!(e.contains("1 given for 2"), "{e}");

    let e = VecEnv::new(test_building(), c.clone(), 0, 0)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("`n` = 0"), "{e}");
    let mut zero = c.clone();
    zero.budget = Some(0);
    let e = GoalEnv::new(test_building(), zero, 0)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("`budget`"), "{e}");

    let e = GoalEnv::new(
        tiny_building(RegionKind::Room),
        config("areagoal", Scoring::Paper),
        0,
    )
    .err()
    .unwrap()
    .to_string();
    assert!(
        e.contains("no washroom region") && e.contains("tiny"),
        "{e}"
    );

    let mut env = GoalEnv::new(tiny_building(RegionKind::Room), c.clone(), 0).unwrap();
    let mut b = buffers(&c);
    let e = env
        .reset(&mut b.frame, &mut b.goal)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("no pointgoal episode") && e.contains("tries"),
        "{e}"
    );

    let mut env = GoalEnv::new(test_building(), c.clone(), 0).unwrap();
    let e = env
        .reset(&mut [0u8; 10], &mut b.goal)
        .unwrap_err()
        .to_string();
    assert!(e.contains("frame buffer of 10"), "{e}");
}

/// What bounding the PointGoal field saves: one goal field per episode at several bounds
/// (`cargo test --release --test tasks_goal -- --ignored --nocapture`).
#[test]
#[ignore]
fn measure_goal_field_bounds() {
    use std::time::Instant;
    use vmsr_runtime::map::geodesic::WeightedSearch;
    let b = test_building();
    let mut search = WeightedSearch::new(&b.grid, &[]);
    let free = b.free_cells();
    let goals: Vec<(i64, i64)> = (0..50).map(|k| free[k * 7919 % free.len()]).collect();
    for limit in [6.8f32, 8.8, 10.8, 26.8, f32::INFINITY] {
        let start = Instant::now();
        let mut settled = 0;
        for &g in &goals {
            search.run(&[g], limit, None);
            settled += search.settled().len();
        }
        let ms = start.elapsed().as_secs_f64() * 1e3 / goals.len() as f64;
        eprintln!(
            "bound {limit:5.1} m: {ms:.3} ms per field, {} cells",
            settled / goals.len()
        );
    }
}

#[test]
fn a_bounded_pointgoal_field_grows_to_exact_values_far_away() {
    let c = config("pointgoal", Scoring::Paper);
    let mut b = buffers(&c);
    let mut env = GoalEnv::new(test_building(), c, 13).unwrap();
    env.reset(&mut b.frame, &mut b.goal).unwrap();
    let (gx, gy) = env.episode().goal.unwrap();
    let building = test_building();
    let g = &building.grid;
    let exact = vmsr_sim::GeodesicField::from_sources(g, &[g.cell_of(gx, gy)]);
    // The farthest reachable cell is far outside the first bound (17 steps + 2 m).
    let ((i, j), far) = exact.farthest().unwrap();
    assert!(far > 20.0, "{far}");
    assert!(!env
        .field()
        .expect("a goal field")
        .distance(i, j)
        .is_finite());
    let (x, y) = g.centre_of(i, j);
    assert_eq!(env.distance_to_goal(x, y), far);
    // Values near the goal are unchanged by the growth.
    let s = env.episode().start;
    assert_eq!(env.distance_to_goal(s.x, s.y), env.episode().geodesic_start);
}

#[test]
fn explore_has_no_goal_no_reward_and_ends_with_its_budget_in_every_floor_of_a_split() {
    let floors: Vec<Arc<Building>> = splits::buildings_in("train-inverse")
        .unwrap()
        .iter()
        .map(|n| Arc::new(splits::building(n).unwrap()))
        .collect();
    let mut c = config("explore", Scoring::Habitat);
    c.budget = Some(6);
    let mut env = VecEnv::across(&floors, c, 8, 5).unwrap();
    env.reset().unwrap();
    for (i, e) in env.envs().iter().enumerate() {
        assert_eq!(e.building().name, floors[i % floors.len()].name);
        assert!(e.field().is_none());
    }
    // Stay is habitat's STOP, but Explore has nothing to stop at.
    for t in 1..=12u32 {
        let actions: Vec<u8> = (0..8).map(|i| ((i + t) % 4) as u8).collect();
        env.step(&actions).unwrap();
        assert!(env.rewards().iter().all(|&r| r == 0.0));
        assert!(env.goals().iter().all(|&g| g == 0.0));
        assert!(!env.terminated().iter().any(|&x| x));
        assert!(
            env.truncated().iter().all(|&x| x == (t % 6 == 0)),
            "step {t}"
        );
    }
    assert!(env
        .last_episode()
        .iter()
        .all(|e| e.is_some_and(|e| e.steps == 6 && !e.success)));
    assert!(matches!(
        VecEnv::across(&[], config("explore", Scoring::Paper), 2, 0),
        Err(TaskError::Setting {
            key: "buildings",
            ..
        })
    ));
}
