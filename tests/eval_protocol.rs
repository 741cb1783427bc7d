//! The Table 1 protocol on a small generated floor with the tiny fixture models: the same seed
//! gives the same rollouts whatever the thread count, and bad settings are refused by name.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use vmsr_runtime::config::Config;
use vmsr_sim::building::generate;
use vmsr_sim::eval::explore::{run_protocol, ExploreError, Method, ProtocolSettings};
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
        starts,
        rollouts: 2,
        steps: 12,
        seed: 9,
        jobs,
        models: PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/tiny"),
    }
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
    assert_eq!(one.results.len(), Method::ALL.len());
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
    for m in 1..Method::ALL.len() {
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
