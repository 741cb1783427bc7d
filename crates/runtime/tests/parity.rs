//! The shipped models give the same decisions on every machine the robot binary runs on: the
//! exploration agent (α every L steps, π every step, actions sampled with a fixed seed) over
//! eight recorded frames (`tests/fixtures/parity/frame-K.png`: the model-size frame of `vmsr
//! sim view --building test --seed K`), step by step against the trace in
//! `parity-trace.json`, made on x86-64. CI runs it on x86-64 and, cross-built, under
//! `qemu-aarch64` (a Raspberry Pi's Cortex-A72): chosen subroutines and actions must be
//! identical, probabilities within 1e-4. After the shipped models change, re-make the trace
//! with `VMSR_PARITY_WRITE=1 cargo test --release -p vmsr-runtime --test parity`; without a
//! trace the test fails.

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use vmsr_runtime::config::{ActionMode, PrevAction, ZMode};
use vmsr_runtime::control::Preprocessor;
use vmsr_runtime::executor::{AgentSettings, ExploreAgent, MAX_HIDDEN};
use vmsr_runtime::nets::{self, Affordance, Subroutine};

/// Steps traced: six subroutine choices at the shipped L = 10.
const STEPS: usize = 60;
/// Probabilities may differ this much between machines (kernels sum in other orders).
const TOLERANCE: f32 = 1e-4;

#[derive(Debug, Serialize, Deserialize)]
struct Step {
    z: usize,
    action: String,
    action_probs: Vec<f32>,
    /// α's softmax, on the steps that drew z.
    affordance_probs: Option<Vec<f32>>,
}

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/parity")
}

fn trace() -> Vec<Step> {
    let models = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models");
    let [_, affordance, subroutine] = nets::model_paths(&models);
    let settings = AgentSettings {
        z: ZMode::Affordance,
        action: ActionMode::Sample,
        prev_action: PrevAction::Chosen,
        seed: 7,
    };
    let mut agent = ExploreAgent::new(
        Affordance::load(&affordance, 1).unwrap(),
        Subroutine::load(&subroutine, 1, MAX_HIDDEN).unwrap(),
        settings,
    )
    .unwrap();
    let frames: Vec<image::RgbImage> = (1..=8)
        .map(|k| {
            let path = fixtures().join(format!("frame-{k}.png"));
            image::open(&path)
                .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
                .to_rgb8()
        })
        .collect();
    let pre = Preprocessor::new(agent.input_spec());
    agent.reset();
    (0..STEPS)
        .map(|step| {
            pre.write(&frames[step % frames.len()], agent.frame_mut().unwrap())
                .unwrap();
            let d = agent.step().unwrap();
            Step {
                z: d.z,
                action: format!("{:?}", d.action),
                action_probs: d.action_probs.to_vec(),
                affordance_probs: agent.chooser_probs().map(<[f32]>::to_vec),
            }
        })
        .collect()
}

#[test]
fn the_shipped_models_decide_as_they_did_on_x86_64() {
    let ours = trace();
    let path = fixtures().join("parity-trace.json");
    if std::env::var_os("VMSR_PARITY_WRITE").is_some() {
        let text = serde_json::to_string_pretty(&ours).unwrap();
        std::fs::write(&path, text + "\n").unwrap();
    }
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| {
        panic!(
            "{}: {e}; make it on x86-64 with VMSR_PARITY_WRITE=1 (see this file's header)",
            path.display()
        )
    });
    let reference: Vec<Step> = serde_json::from_str(&text).unwrap();
    assert_eq!(reference.len(), STEPS, "{}", path.display());
    let mut worst = 0f32;
    for (k, (a, b)) in ours.iter().zip(&reference).enumerate() {
        assert_eq!(
            (a.z, &a.action),
            (b.z, &b.action),
            "step {k}: {a:?} vs {b:?}"
        );
        let pairs = [
            (Some(&a.action_probs), Some(&b.action_probs)),
            (a.affordance_probs.as_ref(), b.affordance_probs.as_ref()),
        ];
        for pair in pairs {
            match pair {
                (Some(x), Some(y)) => {
                    assert_eq!(x.len(), y.len(), "step {k}");
                    for (p, q) in x.iter().zip(y) {
                        worst = worst.max((p - q).abs());
                    }
                }
                (None, None) => {}
                _ => panic!("step {k}: α ran on one machine only: {a:?} vs {b:?}"),
            }
        }
    }
    assert!(
        worst <= TOLERANCE,
        "probabilities differ by up to {worst:e}"
    );
    // The trace is worth comparing: more than one subroutine ran.
    let zs: std::collections::BTreeSet<usize> = ours.iter().map(|s| s.z).collect();
    assert!(zs.len() >= 2, "one subroutine only: {zs:?}");
    println!("{STEPS} steps identical, probabilities within {worst:e}");
}
