//! The Table 1 protocols on a small generated floor with the tiny fixture models: the same seed
//! gives the same rollouts whatever the thread count; the paper code's starts are in rooms,
//! share a heading and are scored over the union of their rollouts; bad settings are refused
//! by name.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use vmsr_runtime::config::{Config, PrevAction};
use vmsr_sim::building::generate;
use vmsr_sim::eval::explore::{
    paper_horizon, run_protocol, ExploreError, Method, Protocol, ProtocolSettings, StartPool,
};
use vmsr_sim::eval::table;
use vmsr_sim::{Building, FloorSize};

fn config() -> Config {
    Config::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("firmware_config/sim.toml")).unwrap()
}

fn small_floor() -> Arc<Building> {
    Arc::new(generate(
        "eval-small",
        3,
        FloorSize {
            width_m: 10.0,
            height_m: 10.0,
        },
    ))
}

fn settings(starts: usize, jobs: usize) -> ProtocolSettings {
    ProtocolSettings {
        protocol: Protocol::PaperText,
        starts,
        rollouts: 2,
        steps: 12,
        seed: 9,
        jobs,
        models: tiny(),
        methods: Method::CORE.to_vec(),
        baselines: None,
        prev_action: PrevAction::Chosen,
    }
}

fn tiny() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/tiny")
}

#[test]
fn a_learned_baseline_joins_the_table_and_changes_no_other_method() {
    let (b, c) = (small_floor(), config());
    let dir = std::env::temp_dir().join(format!("vmsr-eval-baselines-{}", std::process::id()));
    std::fs::create_dir_all(dir.join("diayn")).unwrap();
    std::fs::copy(
        tiny().join("subroutine.onnx"),
        dir.join("diayn/subroutine.onnx"),
    )
    .unwrap();
    let core = run_protocol(&b, &c, &settings(5, 1), &|_| {}).unwrap();
    let mut s = settings(5, 1);
    s.methods = Method::ALL
        .into_iter()
        .filter(|&m| m != Method::Curiosity)
        .collect();
    s.baselines = Some(dir.clone());
    let all = run_protocol(&b, &c, &s, &|_| {}).unwrap();
    assert_eq!(all.methods.len(), 7);
    let d = all
        .methods
        .iter()
        .position(|&m| m == Method::Diayn)
        .unwrap();
    assert_eq!(all.results[d].len(), 5);
    for (m, method) in core.methods.iter().enumerate() {
        let i = all.methods.iter().position(|x| x == method).unwrap();
        for (ra, rb) in core.results[m]
            .iter()
            .flatten()
            .zip(all.results[i].iter().flatten())
        {
            assert_eq!(ra.poses, rb.poses, "{method:?}");
        }
    }
    // Hand-made baselines learned from nothing; the fixture's nets say nothing.
    assert_eq!(all.samples[0].interaction, Some(0));
    assert_eq!(all.samples[d].interaction, None);
    let rows = table::summarise(&all, 9);
    let core_rows = table::summarise(&core, 9);
    let find = |rows: &[table::MethodSummary], name: &str| {
        rows.iter().find(|r| r.method == name).unwrap().adt_m.lo
    };
    assert_eq!(
        find(&rows, "always-forward"),
        find(&core_rows, "always-forward")
    );
    // The curiosity model is not in the folder: refused, naming the file.
    s.methods = vec![Method::Curiosity];
    let e = run_protocol(&b, &c, &s, &|_| {}).unwrap_err();
    assert!(matches!(e, ExploreError::NoBaseline { .. }), "{e}");
    assert!(e.to_string().contains("curiosity"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn same_seed_same_results_whatever_the_thread_count() {
    let (b, c) = (small_floor(), config());
    let done = std::sync::atomic::AtomicU64::new(0);
    let count = |n: u64| {
        done.fetch_add(n, std::sync::atomic::Ordering::SeqCst);
    };
    // 7 starts: two units, the second one short (padded batch rows).
    let one = run_protocol(&b, &c, &settings(7, 1), &count).unwrap();
    let two = run_protocol(&b, &c, &settings(7, 2), &|_| {}).unwrap();
    assert_eq!(
        done.into_inner(),
        7 * 2 * 5,
        "progress counts every rollout"
    );
    assert_eq!(one.starts, two.starts);
    assert_eq!(one.results.len(), Method::CORE.len());
    for (m, (a, b)) in one.results.iter().zip(&two.results).enumerate() {
        assert_eq!(a.len(), 7);
        for (ra, rb) in a.iter().flatten().zip(b.iter().flatten()) {
            assert_eq!(ra.metrics, rb.metrics, "method {m}");
            assert_eq!(ra.poses, rb.poses, "method {m}");
            assert_eq!(ra.poses.len(), 13);
            assert_eq!(ra.metrics.steps, 12);
        }
    }
    // Every method starts each rollout from the same pose; rollouts of a start differ in heading.
    for m in 1..Method::CORE.len() {
        assert_eq!(one.results[m][3][1].poses[0], one.results[0][3][1].poses[0]);
    }
    assert_ne!(one.results[0][3][0].poses[0], one.results[0][3][1].poses[0]);
    // The methods behave differently (always-forward walks forward from its first step).
    let af = &one.results[2][0][0].metrics;
    assert!(af.forwards >= 1);
    let rows = table::summarise(&one, 9);
    assert_eq!(rows.len(), 5);
    assert_eq!(
        table::markdown(&rows),
        table::markdown(&table::summarise(&two, 9))
    );
}

#[test]
fn the_paper_codes_always_forward_turns_apart_then_rotates_only_when_all_are_blocked() {
    let (b, c) = (small_floor(), config());
    let mut s = settings(5, 1);
    s.protocol = Protocol::PaperCode;
    s.rollouts = 5;
    s.steps = 120;
    s.methods = vec![Method::AlwaysForward, Method::AlwaysForwardPaperCode];
    let r = run_protocol(&b, &c, &s, &|_| {}).unwrap();
    let turn = c.robot.turn_deg.to_radians();
    let heading = |p: &vmsr_runtime::Pose| p.heading;
    let turned = |a: f32, b: f32| (b - a).sin().atan2((b - a).cos());
    // Rollout i of 5 first turns 0, 3 left, 6 left, 3 right, 0 (30° each, on a 30° robot);
    // all start at the start's shared pose.
    assert!((turn - 30f32.to_radians()).abs() < 1e-6);
    for start in &r.results[1] {
        let p0 = start[1].poses[0];
        for (i, want) in [(1usize, 3i32), (2, 6), (3, -3)] {
            let poses = &start[i].poses;
            let n = want.unsigned_abs() as usize;
            let total = turned(heading(&poses[0]), heading(&poses[n]));
            assert!((poses[n].x - p0.x).abs() < 1e-4 && (poses[n].y - p0.y).abs() < 1e-4);
            let want_rad = want as f32 * turn;
            assert!(
                turned(total, want_rad).abs() < 1e-3,
                "rollout {i}: {total} vs {want_rad}"
            );
        }
    }
    // A rollout blocked alone is not told: the batch's bump flag needs every rollout blocked
    // on the same step, so the paper code's walker collides more.
    let rate = |m: usize| {
        let (c, f) = r.results[m].iter().flatten().fold((0, 0), |(c, f), x| {
            (c + x.metrics.collisions, f + x.metrics.forwards)
        });
        c as f64 / f.max(1) as f64
    };
    assert!(rate(1) > rate(0) + 0.1, "{} vs {}", rate(1), rate(0));
    let rows = table::summarise(&r, 9);
    assert_eq!(rows[1].method, "always-forward (paper code)");
}

#[test]
fn bad_settings_are_refused_by_name() {
    let (b, c) = (small_floor(), config());
    let mut s = settings(2, 1);
    s.steps = 0;
    let e = run_protocol(&b, &c, &s, &|_| {}).unwrap_err();
    assert!(matches!(e, ExploreError::Zero { field: "--steps" }), "{e}");
    let mut s = settings(2, 1);
    s.rollouts = 0;
    let e = run_protocol(&b, &c, &s, &|_| {}).unwrap_err();
    assert!(e.to_string().contains("--rollouts"), "{e}");
    let e = run_protocol(&b, &c, &settings(10_000_000, 1), &|_| {}).unwrap_err();
    let text = e.to_string();
    assert!(
        matches!(
            e,
            ExploreError::TooFewStarts {
                requested: 10_000_000,
                ..
            }
        ) && text.contains("eval-small")
            && text.contains("10000000"),
        "{text}"
    );
    let mut s = settings(2, 1);
    s.models = PathBuf::from("/nonexistent/models");
    let e = run_protocol(&b, &c, &s, &|_| {}).unwrap_err();
    assert!(e.to_string().contains("/nonexistent/models"), "{e}");
}

#[test]
fn the_paper_code_starts_in_rooms_shares_headings_and_scores_the_union() {
    let (b, c) = (small_floor(), config());
    let mut s = settings(6, 1);
    s.protocol = Protocol::PaperCode;
    let one = run_protocol(&b, &c, &s, &|_| {}).unwrap();
    assert_eq!(one.start_pool, StartPool::Rooms);
    let rooms = b.room_regions();
    assert!(!rooms.is_empty());
    for p in &one.starts {
        let (i, j) = b.grid.cell_of(p.x, p.y);
        assert!(
            rooms.contains(&b.grid.region_at(i, j)),
            "{p:?} is not in a room"
        );
    }
    for per_start in &one.results {
        for rollouts in per_start {
            assert_eq!(
                rollouts[0].poses[0], rollouts[1].poses[0],
                "one heading per start"
            );
        }
    }
    // The union of a start's rollouts leaves no cell farther than any one rollout does.
    for (m, unions) in one.union_adt_m.iter().enumerate() {
        assert_eq!(unions.len(), 6);
        for (u, rollouts) in unions.iter().zip(&one.results[m]) {
            for r in rollouts {
                assert!(
                    *u <= r.metrics.adt_m + 1e-4,
                    "method {m}: {u} > {}",
                    r.metrics.adt_m
                );
            }
        }
    }
    let rows = table::summarise(&one, 9);
    for (row, per_start) in rows.iter().zip(&one.results) {
        let mean_max = row
            .max_distance_rollout_mean_m
            .as_ref()
            .expect("paper code has it");
        assert!(
            row.max_distance_m.mean >= mean_max.mean - 1e-9,
            "max over rollouts >= mean"
        );
        for (fig, rollouts) in row.per_start.iter().zip(per_start) {
            let (c, f) = rollouts.iter().fold((0, 0), |(c, f), r| {
                (c + r.metrics.collisions, f + r.metrics.forwards)
            });
            let pooled = if f == 0 {
                0.0
            } else {
                100.0 * c as f64 / f as f64
            };
            assert!(
                (fig[2] - pooled).abs() < 1e-9,
                "collisions pooled over rollouts"
            );
        }
    }
    assert!(table::markdown(&rows).contains("rollout mean"));
    s.jobs = 2;
    let two = run_protocol(&b, &c, &s, &|_| {}).unwrap();
    assert_eq!(one.union_adt_m, two.union_adt_m);
    assert_eq!(
        table::markdown(&rows),
        table::markdown(&table::summarise(&two, 9))
    );
}

#[test]
fn the_horizon_follows_the_floor() {
    let room = Building::walled_room("room", 4.0, 3.0);
    let h = paper_horizon(&room, 0.18);
    // 80 x 60 free cells less a band of the radius (0.18 m: 4 cells) along the walls.
    assert_eq!(h.traversable_cells, 72 * 52, "{h:?}");
    assert_eq!(h.steps, (h.traversable_cells as f64).sqrt().floor() as u32);
    let bigger = paper_horizon(&Building::walled_room("hall", 8.0, 6.0), 0.18);
    assert!(bigger.steps > h.steps + h.steps / 2, "{bigger:?} vs {h:?}");
    // No room for the robot at all: a horizon of 0 (the CLI refuses it).
    assert_eq!(
        paper_horizon(&Building::walled_room("cupboard", 0.2, 0.2), 0.18).steps,
        0
    );
}

#[test]
fn too_few_room_cells_are_refused_by_name() {
    let (b, c) = (small_floor(), config());
    let mut s = settings(1_000_000, 1);
    s.protocol = Protocol::PaperCode;
    let e = run_protocol(&b, &c, &s, &|_| {}).unwrap_err().to_string();
    assert!(e.contains("room cells") && e.contains("1000000"), "{e}");
}

#[test]
fn places_are_rooms_corridors_junctions_and_doors() {
    use vmsr_sim::eval::pictures::{entropy_by_place, place_class};
    let b = generate(
        "places",
        5,
        FloorSize {
            width_m: 30.0,
            height_m: 30.0,
        },
    );
    let rooms = b.room_regions();
    let g = &b.grid;
    let mut seen = std::collections::BTreeSet::new();
    let mut samples = Vec::new();
    for (i, j) in b.free_cells().into_iter().step_by(7) {
        let (x, y) = g.centre_of(i, j);
        seen.insert(place_class(&b, &rooms, x, y));
        samples.push((vmsr_runtime::Pose::new(x, y, 0.0), 0.5));
    }
    for class in ["corridor", "junction", "door", "room"] {
        assert!(seen.contains(class), "no {class} among {seen:?}");
    }
    let by_place = entropy_by_place(&b, &samples);
    assert_eq!(
        by_place.iter().map(|p| p.samples).sum::<usize>(),
        samples.len()
    );
    assert!(by_place.iter().all(|p| (p.mean - 0.5).abs() < 1e-9));
}

#[test]
fn showing_the_move_that_happened_changes_only_the_subroutine_rows_and_counts_repeats() {
    let (b, c) = (small_floor(), config());
    let mut s = settings(6, 1);
    s.steps = 80;
    let chosen = run_protocol(&b, &c, &s, &|_| {}).unwrap();
    s.prev_action = PrevAction::Happened;
    let happened = run_protocol(&b, &c, &s, &|_| {}).unwrap();
    let mut changed = false;
    for (m, method) in chosen.methods.iter().enumerate() {
        let same = chosen.results[m]
            .iter()
            .flatten()
            .zip(happened.results[m].iter().flatten())
            .all(|(a, b)| a.poses == b.poses);
        match method {
            Method::Random | Method::ForwardBias | Method::AlwaysForward => {
                assert!(same, "{method:?} has no previous-action input")
            }
            _ => changed |= !same,
        }
        for r in chosen.results[m].iter().flatten() {
            assert!(r.metrics.repeat_collisions <= r.metrics.collisions);
        }
    }
    let collided = |m: usize| {
        chosen.results[m]
            .iter()
            .flatten()
            .map(|r| r.metrics.collisions)
            .sum::<u32>()
    };
    let ours = chosen
        .methods
        .iter()
        .position(|&m| m == Method::SubroutinesOurs)
        .unwrap();
    assert!(collided(ours) > 0, "the test needs π to bump");
    assert!(
        changed,
        "a blocked forward read as stay changes some subroutine rollout"
    );
    // Forward bias bumps into walls and tries again: some of its collisions are repeats.
    let rows = table::summarise(&chosen, 9);
    let fb = rows.iter().find(|r| r.method == "forward-bias").unwrap();
    assert!(fb.repeat_collisions_pct > 0.0 && fb.repeat_collisions_pct <= 100.0);
}
