//! Contract checks on good and bad models. The good models are the tiny fixtures written by
//! `tools/make_fixtures.py` (the training tools' own exporter); the bad ones are derived here
//! by editing the ONNX proto: truncated, renamed tensors, wrong shapes, wrong role, ...

use prost::Message;
use std::path::{Path, PathBuf};
use tract_onnx::pb::ModelProto;
use vmsr_runtime::nets::{
    self, Affordance, GoalTask, Inverse, Meta, NetError, Nets, Role, Subroutine,
};

fn fixture_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/tiny")
}

fn fixture(name: &str) -> (PathBuf, Vec<u8>) {
    let path = fixture_dir().join(name);
    let bytes = std::fs::read(&path)
        .unwrap_or_else(|e| panic!("{}: {e} (run tools/make_fixtures.py)", path.display()));
    (path, bytes)
}

/// The fixture `name` with `edit` applied to its proto.
fn edited(name: &str, edit: impl FnOnce(&mut ModelProto)) -> (PathBuf, Vec<u8>) {
    let (path, bytes) = fixture(name);
    let mut proto = ModelProto::decode(&bytes[..]).unwrap();
    edit(&mut proto);
    (path, proto.encode_to_vec())
}

fn set_meta(proto: &mut ModelProto, key: &str, value: &str) {
    let entry = proto
        .metadata_props
        .iter_mut()
        .find(|p| p.key == key)
        .unwrap_or_else(|| panic!("fixture lacks {key}"));
    entry.value = value.to_string();
}

/// Renames a graph input or output everywhere it is referenced.
fn rename_tensor(proto: &mut ModelProto, from: &str, to: &str) {
    let graph = proto.graph.as_mut().unwrap();
    for v in graph.input.iter_mut().chain(graph.output.iter_mut()) {
        if v.name == from {
            v.name = to.to_string();
        }
    }
    for node in &mut graph.node {
        for n in node.input.iter_mut().chain(node.output.iter_mut()) {
            if n == from {
                *n = to.to_string();
            }
        }
    }
}

fn message(e: NetError) -> String {
    e.to_string()
}

#[test]
fn good_models_load_with_their_contract_and_run() {
    let nets = Nets::load(&fixture_dir(), 1, 512).unwrap();
    let c = nets.subroutine.model().contract();
    assert_eq!(c.role, Role::Subroutine);
    assert_eq!((c.input.height, c.input.width), (24, 32));
    assert_eq!(c.num_subroutines, Some(4));
    assert_eq!(c.hidden_size, Some(32));
    assert_eq!(c.subroutine_length, Some(3));
    assert_eq!(c.input.mean, [0.5; 3]);
    assert!(c.producer.as_deref().unwrap_or("").contains("fresh"));
    let mut aff = nets.affordance;
    aff.obs_mut().unwrap().fill(0.3);
    let logits = aff.run().unwrap();
    assert_eq!(logits.len(), 4);
    assert!(logits.iter().all(|v| v.is_finite()));
}

#[test]
fn batch_size_is_a_load_argument() {
    let (path, bytes) = fixture("inverse.onnx");
    let mut inv = Inverse::from_bytes(&bytes, &path, 5).unwrap();
    assert_eq!(inv.obs_t_mut().unwrap().len(), 5 * 3 * 24 * 32);
    let frame = 3 * 24 * 32;
    for (i, v) in inv.obs_t_mut().unwrap().iter_mut().enumerate() {
        *v = (i / frame) as f32 * 0.5 - 1.0;
    }
    inv.obs_next_mut().unwrap().fill(0.1);
    let logits = inv.run().unwrap().to_vec();
    assert_eq!(logits.len(), 5 * 4);
    assert_ne!(
        logits[0..4],
        logits[16..20],
        "batch rows must see their own inputs"
    );
}

#[test]
fn truncated_bytes_are_refused_naming_the_file() {
    let (path, bytes) = fixture("affordance.onnx");
    for len in [0usize, 10, bytes.len() / 2, bytes.len() - 3] {
        let e = message(Affordance::from_bytes(&bytes[..len], &path, 1).unwrap_err());
        assert!(
            e.contains("affordance.onnx") && e.contains("affordance"),
            "{e}"
        );
    }
    let garbage: Vec<u8> = (0..5000u32).map(|i| (i * 7919 % 251) as u8).collect();
    let e = message(Affordance::from_bytes(&garbage, &path, 1).unwrap_err());
    assert!(e.contains("affordance.onnx"), "{e}");
}

#[test]
fn missing_file_is_a_read_error() {
    let e = Inverse::load(Path::new("/nonexistent/inverse.onnx"), 1).unwrap_err();
    assert!(matches!(e, NetError::Read { .. }), "{e}");
}

#[test]
fn wrong_role_is_refused_with_expected_and_found() {
    let (path, bytes) = fixture("affordance.onnx");
    let e = message(Inverse::from_bytes(&bytes, &path, 1).unwrap_err());
    assert!(
        e.contains("vmsr.role") && e.contains("\"inverse\"") && e.contains("\"affordance\""),
        "{e}"
    );
}

#[test]
fn bad_metadata_is_refused_by_key() {
    let cases: [(&str, &str, &str); 5] = [
        ("vmsr.contract", "2", "vmsr.contract"),
        ("vmsr.pixel_std", "0.25,0,0.25", "vmsr.pixel_std"),
        ("vmsr.pixel_mean", "0.5,0.5", "vmsr.pixel_mean"),
        ("vmsr.actions", "stay,forward,left,right", "vmsr.actions"),
        ("vmsr.num_subroutines", "four", "vmsr.num_subroutines"),
    ];
    for (key, value, named) in cases {
        let (path, bytes) = edited("affordance.onnx", |p| set_meta(p, key, value));
        let e = message(Affordance::from_bytes(&bytes, &path, 1).unwrap_err());
        assert!(e.contains(named) && e.contains(value), "{key}: {e}");
    }
    let (path, bytes) = edited("affordance.onnx", |p| {
        p.metadata_props
            .retain(|e| e.key != "vmsr.subroutine_length")
    });
    let e = message(Affordance::from_bytes(&bytes, &path, 1).unwrap_err());
    assert!(
        e.contains("vmsr.subroutine_length") && e.contains("no such key"),
        "{e}"
    );
}

#[test]
fn renamed_tensors_are_refused() {
    let (path, bytes) = edited("subroutine.onnx", |p| {
        rename_tensor(p, "prev_action", "a_prev")
    });
    let e = message(Subroutine::from_bytes(&bytes, &path, 1, 512).unwrap_err());
    assert!(
        e.contains("prev_action") && e.contains("a_prev") && e.contains("input"),
        "{e}"
    );
    let (path, bytes) = edited("affordance.onnx", |p| {
        rename_tensor(p, "subroutine_logits", "logits")
    });
    let e = message(Affordance::from_bytes(&bytes, &path, 1).unwrap_err());
    assert!(
        e.contains("subroutine_logits") && e.contains("output"),
        "{e}"
    );
}

#[test]
fn wrong_shapes_are_refused() {
    // Metadata says a larger image than the graph declares.
    let (path, bytes) = edited("affordance.onnx", |p| {
        set_meta(p, "vmsr.image_height", "30")
    });
    let e = message(Affordance::from_bytes(&bytes, &path, 1).unwrap_err());
    assert!(e.contains("[N,3,30,32]") && e.contains("24"), "{e}");
    // Metadata says K = 5 but the graph's z is [N,4].
    let (path, bytes) = edited("subroutine.onnx", |p| {
        set_meta(p, "vmsr.num_subroutines", "5")
    });
    let e = message(Subroutine::from_bytes(&bytes, &path, 1, 512).unwrap_err());
    assert!(e.contains("`z`") && e.contains("[N,5]"), "{e}");
    // Metadata says Hd = 40 but the graph's h is [N,32].
    let (path, bytes) = edited("subroutine.onnx", |p| set_meta(p, "vmsr.hidden_size", "40"));
    let e = message(Subroutine::from_bytes(&bytes, &path, 1, 512).unwrap_err());
    assert!(e.contains("`h`") && e.contains("[N,40]"), "{e}");
}

#[test]
fn undeclared_output_shape_is_checked_after_typing() {
    // With no declared output shape, the shape tract computes must still match the metadata:
    // K = 6 claimed, the graph computes 4 logits.
    let (path, bytes) = edited("affordance.onnx", |p| {
        set_meta(p, "vmsr.num_subroutines", "6");
        let g = p.graph.as_mut().unwrap();
        for v in &mut g.output {
            if let Some(tract_onnx::pb::type_proto::Value::TensorType(t)) =
                v.r#type.as_mut().and_then(|t| t.value.as_mut())
            {
                t.shape = None;
            }
        }
    });
    let e = message(Affordance::from_bytes(&bytes, &path, 1).unwrap_err());
    assert!(
        e.contains("computed output `subroutine_logits`") && e.contains("[1, 6]"),
        "{e}"
    );
}

#[test]
fn hidden_size_too_large_is_refused_at_load() {
    let (path, bytes) = fixture("subroutine.onnx");
    let e = Subroutine::from_bytes(&bytes, &path, 1, 16).unwrap_err();
    assert!(
        matches!(
            e,
            NetError::HiddenTooLarge {
                hidden: 32,
                max: 16,
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("subroutine.onnx"));
}

#[test]
fn non_finite_outputs_are_an_error_not_an_action() {
    let (path, bytes) = edited("affordance.onnx", |p| {
        let g = p.graph.as_mut().unwrap();
        let bias = g
            .initializer
            .iter_mut()
            .find(|t| t.name == "head.bias")
            .unwrap();
        let nan = f32::NAN.to_le_bytes();
        if bias.raw_data.is_empty() {
            bias.float_data.iter_mut().for_each(|v| *v = f32::NAN);
        } else {
            bias.raw_data = nan
                .iter()
                .copied()
                .cycle()
                .take(bias.raw_data.len())
                .collect();
        }
    });
    let mut aff = Affordance::from_bytes(&bytes, &path, 1).unwrap();
    let e = aff.run().unwrap_err();
    assert!(
        matches!(
            e,
            NetError::NonFinite {
                output: "subroutine_logits",
                ..
            }
        ),
        "{e}"
    );
}

#[test]
fn models_that_disagree_are_refused_together() {
    let (apath, abytes) = fixture("affordance.onnx");
    let (spath, sbytes) = edited("subroutine.onnx", |p| {
        set_meta(p, "vmsr.subroutine_length", "7")
    });
    let aff = Affordance::from_bytes(&abytes, &apath, 1).unwrap();
    let sub = Subroutine::from_bytes(&sbytes, &spath, 1, 512).unwrap();
    let e = nets::check_agree(aff.model(), sub.model())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("vmsr.subroutine_length") && e.contains("7"),
        "{e}"
    );
}

#[test]
fn passing_a_different_h_changes_pi_and_no_state_hides_in_tract() {
    let (path, bytes) = fixture("subroutine.onnx");
    let mut pi = Subroutine::from_bytes(&bytes, &path, 1, 512).unwrap();
    pi.obs_mut().unwrap().fill(0.2);
    pi.set_z_and_prev_action(1, vmsr_runtime::Action::Forward)
        .unwrap();
    let mut run_with_h = |value: f32| {
        pi.h_mut().unwrap().fill(value);
        let (logits, h_next) = pi.run().unwrap();
        (logits.to_vec(), h_next.to_vec())
    };
    let zero_a = run_with_h(0.0);
    let ones = run_with_h(0.9);
    let zero_b = run_with_h(0.0);
    assert_ne!(zero_a.0, ones.0, "π's logits must depend on h");
    assert_ne!(zero_a.1, ones.1, "h_next must depend on h");
    assert_eq!(
        zero_a, zero_b,
        "same inputs, same outputs: no state kept inside tract"
    );
}

#[test]
fn a_meta_controller_loads_with_its_task_and_reads_the_goal() {
    let (path, bytes) = fixture("meta.onnx");
    let mut mu = Meta::from_bytes(&bytes, &path, 1).unwrap();
    let c = mu.model().contract();
    assert_eq!(c.role, Role::Meta);
    assert_eq!(c.task, Some(GoalTask::PointGoal));
    assert_eq!((c.input.height, c.input.width), (24, 32));
    assert_eq!((mu.num_subroutines(), mu.subroutine_length()), (4, 3));
    assert_eq!(c.hidden_size, None);
    let text = c.to_string();
    assert!(
        text.contains("task: pointgoal") && text.contains("input  goal [N,2]"),
        "{text}"
    );
    let frame = vec![0.2f32; 3 * 24 * 32];
    let near = mu.logits(&frame, [0.5, 0.0]).unwrap().to_vec();
    let far = mu.logits(&frame, [6.0, -2.0]).unwrap().to_vec();
    assert_eq!(near.len(), 4);
    assert_ne!(near, far, "μ's logits must depend on the goal");
    assert_eq!(near, mu.logits(&frame, [0.5, 0.0]).unwrap());
    let e = message(mu.logits(&frame[1..], [0.5, 0.0]).unwrap_err());
    assert!(e.contains("`obs`") && e.contains("2303"), "{e}");
    let (spath, sbytes) = fixture("subroutine.onnx");
    let pi = Subroutine::from_bytes(&sbytes, &spath, 1, 512).unwrap();
    nets::check_meta_agree(mu.model(), pi.model()).unwrap();
}

#[test]
fn meta_metadata_is_checked_by_key() {
    let (path, bytes) = fixture("affordance.onnx");
    let e = message(Meta::from_bytes(&bytes, &path, 1).unwrap_err());
    assert!(
        e.contains("vmsr.role") && e.contains("\"meta\"") && e.contains("\"affordance\""),
        "{e}"
    );
    let (path, bytes) = fixture("meta.onnx");
    let e = message(Affordance::from_bytes(&bytes, &path, 1).unwrap_err());
    assert!(e.contains("vmsr.role") && e.contains("\"meta\""), "{e}");
    let (path, bytes) = edited("meta.onnx", |p| {
        p.metadata_props.retain(|e| e.key != "vmsr.task")
    });
    let e = message(Meta::from_bytes(&bytes, &path, 1).unwrap_err());
    assert!(
        e.contains("vmsr.task") && e.contains("no such key") && e.contains("meta.onnx"),
        "{e}"
    );
    let (path, bytes) = edited("meta.onnx", |p| set_meta(p, "vmsr.task", "objectgoal"));
    let e = message(Meta::from_bytes(&bytes, &path, 1).unwrap_err());
    assert!(
        e.contains("vmsr.task") && e.contains("objectgoal") && e.contains("pointgoal"),
        "{e}"
    );
    let (path, bytes) = edited("meta.onnx", |p| set_meta(p, "vmsr.task", "areagoal"));
    let mu = Meta::from_bytes(&bytes, &path, 1).unwrap();
    assert_eq!(mu.task(), GoalTask::AreaGoal);
    let (path, bytes) = edited("meta.onnx", |p| rename_tensor(p, "goal", "target"));
    let e = message(Meta::from_bytes(&bytes, &path, 1).unwrap_err());
    assert!(e.contains("goal") && e.contains("target"), "{e}");
}

#[test]
fn meta_and_pi_must_agree_on_k_and_the_image_but_not_on_t() {
    let (spath, sbytes) = fixture("subroutine.onnx");
    let pi = Subroutine::from_bytes(&sbytes, &spath, 1, 512).unwrap();
    // L = 7 against π's T = 3 is fine: L is how long μ lets each choice run.
    let (path, bytes) = edited("meta.onnx", |p| set_meta(p, "vmsr.subroutine_length", "7"));
    let mu = Meta::from_bytes(&bytes, &path, 1).unwrap();
    assert_eq!(mu.subroutine_length(), 7);
    nets::check_meta_agree(mu.model(), pi.model()).unwrap();
    // A μ over K = 5 subroutines (its heads grown by a zero row) with π's K = 4.
    let (path, bytes) = edited("meta.onnx", |p| {
        set_meta(p, "vmsr.num_subroutines", "5");
        let g = p.graph.as_mut().unwrap();
        for t in g.initializer.iter_mut() {
            if [
                "head.weight",
                "head.bias",
                "goal_out.weight",
                "goal_out.bias",
            ]
            .contains(&t.name.as_str())
            {
                let row: usize = t.dims[1..].iter().product::<i64>() as usize;
                t.dims[0] += 1;
                if t.raw_data.is_empty() {
                    t.float_data.extend(std::iter::repeat_n(0.0, row));
                } else {
                    t.raw_data.extend(std::iter::repeat_n(0u8, 4 * row));
                }
            }
        }
        for v in &mut g.output {
            if let Some(tract_onnx::pb::type_proto::Value::TensorType(t)) =
                v.r#type.as_mut().and_then(|t| t.value.as_mut())
            {
                if let Some(shape) = t.shape.as_mut() {
                    shape.dim[1].value =
                        Some(tract_onnx::pb::tensor_shape_proto::dimension::Value::DimValue(5));
                }
            }
        }
    });
    let mut mu5 = Meta::from_bytes(&bytes, &path, 1).unwrap();
    assert_eq!(mu5.num_subroutines(), 5);
    assert_eq!(
        mu5.logits(&vec![0.1; 3 * 24 * 32], [1.0, 0.2])
            .unwrap()
            .len(),
        5
    );
    let e = nets::check_meta_agree(mu5.model(), pi.model())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("vmsr.num_subroutines")
            && e.contains(" 5")
            && e.contains(" 4")
            && !e.contains("Some("),
        "{e}"
    );
    // Another normalisation cannot share π's frame either.
    let (mpath, mbytes) = fixture("meta.onnx");
    let mu = Meta::from_bytes(&mbytes, &mpath, 1).unwrap();
    let (spath2, sbytes2) = edited("subroutine.onnx", |p| {
        set_meta(p, "vmsr.pixel_std", "0.5,0.5,0.5")
    });
    let pi_other = Subroutine::from_bytes(&sbytes2, &spath2, 1, 512).unwrap();
    let e = nets::check_meta_agree(mu.model(), pi_other.model())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("normalisation") && e.contains("meta.onnx"),
        "{e}"
    );
}
