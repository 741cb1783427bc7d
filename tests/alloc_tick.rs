//! No heap allocation per tick outside tract's own `run`: a counting global allocator shows
//! that a whole control-loop tick (capture, preprocess, α every T steps, π, base, the base's
//! telemetry and the low-battery check, run log) allocates exactly as often as the bare tract
//! plans it runs, built and run directly.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use tract_onnx::prelude::*;
use vmsr_runtime::config::{ActionMode, PrevAction, ZMode};
use vmsr_runtime::control::{ControlLoop, RunLog};
use vmsr_runtime::executor::{AgentSettings, ExploreAgent};
use vmsr_runtime::mock::{CameraTx, MockBase, MockCamera};
use vmsr_runtime::nets::{Affordance, Subroutine};
use vmsr_runtime::telemetry::{BaseEvent, Battery, EventCounts, Telemetry};
use vmsr_runtime::Pose;

struct Counting;

thread_local! {
    static ALLOCS: Cell<u64> = const { Cell::new(0) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCS.with(|c| c.set(c.get() + 1));
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        ALLOCS.with(|c| c.set(c.get() + 1));
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCS.with(|c| c.set(c.get() + 1));
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations made on this thread while `f` runs.
fn count<R>(f: impl FnOnce() -> R) -> (R, u64) {
    let before = ALLOCS.with(|c| c.get());
    let r = f();
    (r, ALLOCS.with(|c| c.get()) - before)
}

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/tiny")
        .join(name)
}

/// Allocations of one bare tract run of a fixture (same loading chain, N = 1), after warm-up.
fn bare_tract_run_allocs(name: &str, shapes: &[&[usize]]) -> u64 {
    let mut model = onnx().model_for_path(fixture(name)).unwrap();
    for (i, s) in shapes.iter().enumerate() {
        model
            .set_input_fact(i, InferenceFact::dt_shape(f32::datum_type(), s.to_vec()))
            .unwrap();
    }
    let plan = model.into_optimized().unwrap().into_runnable().unwrap();
    let mut state = TypedSimpleState::new(&plan).unwrap();
    let inputs: Vec<Arc<Tensor>> = shapes
        .iter()
        .map(|s| Arc::new(Tensor::zero::<f32>(s).unwrap()))
        .collect();
    let mut run = || {
        let tv: TVec<TValue> = inputs
            .iter()
            .map(|t| TValue::from_const(Arc::clone(t)))
            .collect();
        state.run(tv).unwrap()
    };
    for _ in 0..3 {
        drop(run());
    }
    let counts: Vec<u64> = (0..5).map(|_| count(|| drop(run())).1).collect();
    assert!(
        counts.iter().all(|c| *c == counts[0]),
        "tract's own allocations vary run to run: {counts:?}"
    );
    counts[0]
}

/// The same frame every tick.
fn still_camera() -> MockCamera {
    MockCamera::repeat(CameraTx::Frame(90))
}

/// A base that accepts every move and stays where it is (so a far goal runs the budget),
/// reporting telemetry as a robot's driver does: a stall every fifth action (so some log
/// lines carry events) and a battery well above the loop's minimum.
fn still_base() -> MockBase {
    MockBase::obedient()
        .with_pose(Some(Pose::new(1.0, 2.0, 0.5)))
        .with_telemetry(robot_telemetry)
}

fn robot_telemetry(actions: u32) -> Telemetry {
    let mut events = EventCounts::default();
    events.set(BaseEvent::Stall, u64::from(actions / 5));
    Telemetry {
        events,
        battery: Some(Battery::new(
            2000 - (actions % 100) as u16,
            2696,
            Some(15_500),
        )),
    }
}

#[test]
fn a_tick_allocates_only_inside_tract_run() {
    let image: &[usize] = &[1, 3, 24, 32];
    let tract_alpha = bare_tract_run_allocs("affordance.onnx", &[image]);
    let tract_pi = bare_tract_run_allocs("subroutine.onnx", &[image, &[1, 4], &[1, 4], &[1, 32]]);

    let aff = Affordance::load(&fixture("affordance.onnx"), 1).unwrap();
    let sub = Subroutine::load(
        &fixture("subroutine.onnx"),
        1,
        vmsr_runtime::executor::MAX_HIDDEN,
    )
    .unwrap();
    let t = sub.subroutine_length() as u32;
    let settings = AgentSettings {
        z: ZMode::Affordance,
        action: ActionMode::Sample,
        prev_action: PrevAction::Chosen,
        seed: 1,
    };
    let mut agent = ExploreAgent::new(aff, sub, settings).unwrap();
    let mut control = ControlLoop::new(still_camera(), still_base(), &agent, (32, 24), 1.0)
        .with_low_battery_stop(15.0);
    let mut log = RunLog::new(std::io::sink());
    // Warm up, then measure episodes of 2T and 6T ticks: the difference is 4T ticks, free of
    // the per-episode set-up (the pose track's one allocation).
    control.run_episode(&mut agent, 2 * t, &mut log).unwrap();
    let (_, short) = count(|| control.run_episode(&mut agent, 2 * t, &mut log).unwrap());
    let (_, long) = count(|| control.run_episode(&mut agent, 6 * t, &mut log).unwrap());
    let per_period = (long - short) / 4;
    let tract_per_period = tract_alpha + t as u64 * tract_pi;
    assert!(tract_pi > 0, "the counter must see tract's own allocations");
    assert_eq!(
        (long - short) % 4,
        0,
        "allocations per subroutine period must be constant"
    );
    assert_eq!(
        per_period, tract_per_period,
        "one subroutine period (α once, π {t} times) allocated {per_period} times, \
         bare tract runs allocate {tract_per_period} (α {tract_alpha}, π {tract_pi})"
    );
}

#[test]
fn a_goal_tick_allocates_only_inside_tract_run() {
    use vmsr_runtime::control::PointGoal;
    use vmsr_runtime::executor::{GoalAgent, GoalSettings};
    let image: &[usize] = &[1, 3, 24, 32];
    let tract_mu = bare_tract_run_allocs("meta.onnx", &[image, &[1, 2]]);
    let tract_pi = bare_tract_run_allocs("subroutine.onnx", &[image, &[1, 4], &[1, 4], &[1, 32]]);
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/tiny");
    let settings = GoalSettings {
        action: ActionMode::Sample,
        seed: 1,
    };
    let mut agent = GoalAgent::load(&dir, settings).unwrap();
    let l = agent.subroutine_length() as u32;
    let mut control = ControlLoop::new(still_camera(), still_base(), &agent, (32, 24), 1.0)
        .with_low_battery_stop(15.0);
    let mut log = RunLog::new(std::io::sink());
    // The goal is farther than the budget can take the base.
    let goal = |budget| PointGoal {
        x: 40.0,
        y: -3.0,
        radius_m: 0.4,
        budget,
    };
    control
        .run_to_goal(&mut agent, &goal(2 * l), &mut log)
        .unwrap();
    let (_, short) = count(|| {
        control
            .run_to_goal(&mut agent, &goal(2 * l), &mut log)
            .unwrap()
    });
    let (_, long) = count(|| {
        control
            .run_to_goal(&mut agent, &goal(6 * l), &mut log)
            .unwrap()
    });
    // The reports' pose tracks differ in capacity, not in number of allocations.
    assert_eq!(
        (long - short) % 4,
        0,
        "allocations per option must be constant"
    );
    let per_option = (long - short) / 4;
    let tract_per_option = tract_mu + l as u64 * tract_pi;
    assert_eq!(
        per_option, tract_per_option,
        "one option (μ once, π {l} times) allocated {per_option} times, \
         bare tract runs allocate {tract_per_option} (μ {tract_mu}, π {tract_pi})"
    );
}
