//! The tiny fixture models (`tests/fixtures/tiny`) as an exploring agent, for the control-loop
//! tests. Included with `#[path = "support/tiny.rs"] mod tiny;`.

use std::path::Path;
use vmsr_runtime::config::{ActionMode, PrevAction, ZMode};
use vmsr_runtime::executor::{AgentSettings, ExploreAgent, MAX_HIDDEN};
use vmsr_runtime::nets::{Affordance, Subroutine};

/// The tiny models' agent: affordance-chosen subroutines, sampled actions, `seed`.
pub fn agent(seed: u64) -> ExploreAgent {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/tiny");
    let aff = Affordance::load(&dir.join("affordance.onnx"), 1).unwrap();
    let sub = Subroutine::load(&dir.join("subroutine.onnx"), 1, MAX_HIDDEN).unwrap();
    let settings = AgentSettings {
        z: ZMode::Affordance,
        action: ActionMode::Sample,
        prev_action: PrevAction::Chosen,
        seed,
    };
    ExploreAgent::new(aff, sub, settings).unwrap()
}
