//! `vmsr bench tick --json`: the per-tick figures and the executor's schedule (α every T
//! steps, π every step), on the small fixture models so the test stays quick.

#[path = "support/hil.rs"]
mod hil;
use hil::{root, vmsr};

#[test]
fn bench_tick_reports_the_tick_and_the_executor_s_mean_step() {
    let out = vmsr()
        .args([
            "bench", "tick", "--json", "--ticks", "60", "--warmup", "5", "--models",
        ])
        .arg(root().join("tests/fixtures/tiny"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let ms = |k: &str| r[k].as_f64().unwrap_or_else(|| panic!("no {k}: {r}"));
    for key in [
        "tick_p50_ms",
        "tick_mean_ms",
        "preprocess_p50_ms",
        "affordance_p50_ms",
        "subroutine_p50_ms",
    ] {
        assert!(ms(key) > 0.0, "{key}: {r}");
    }
    let period = r["subroutine_length"].as_u64().unwrap();
    assert!(period >= 1, "{r}");
    // α runs on one step in T: a mean step costs π's and preprocessing's and a T-th of α's,
    // far from two whole ticks however noisy the machine.
    let step = ms("step_mean_ms");
    assert!(step > 0.0 && step < 2.0 * ms("tick_mean_ms"), "{r}");
}
