"""Export round trip: contract names, shapes, metadata, dynamic batch, onnxruntime == PyTorch."""

from __future__ import annotations

import numpy as np
import onnx
import onnxruntime as ort
import pytest
import torch

from vmsr_train.export import ExportMismatch, example_inputs, export_fresh, export_role, parity_error, read_metadata
from vmsr_train.nets import ModelSpec, SubroutinePolicy, build_models

SPEC = ModelSpec(image_height=24, image_width=32, num_subroutines=3, hidden_size=16, subroutine_length=6,
                 feature_size=24, pixel_mean=(0.4, 0.5, 0.6), pixel_std=(0.2, 0.25, 0.3))


def _dims(value_info):
    return [d.dim_param or d.dim_value for d in value_info.type.tensor_type.shape.dim]


def test_fresh_export_matches_the_contract(tmp_path):
    errs = export_fresh(tmp_path, SPEC, seed=3)
    assert set(errs) == {"inverse", "affordance", "subroutine"}
    assert all(e < 1e-4 for e in errs.values())
    want_io = {
        "inverse": ({"obs_t": ["N", 3, 24, 32], "obs_next": ["N", 3, 24, 32]}, {"action_logits": ["N", 4]}),
        "affordance": ({"obs": ["N", 3, 24, 32]}, {"subroutine_logits": ["N", 3]}),
        "subroutine": (
            {"obs": ["N", 3, 24, 32], "z": ["N", 3], "prev_action": ["N", 4], "h": ["N", 16]},
            {"action_logits": ["N", 4], "h_next": ["N", 16]},
        ),
    }
    for role, (inputs, outputs) in want_io.items():
        m = onnx.load(str(tmp_path / f"{role}.onnx"))
        assert {i.name: _dims(i) for i in m.graph.input} == inputs
        assert {o.name: _dims(o) for o in m.graph.output} == outputs
        assert m.opset_import[0].version == 17
        ops = {n.op_type for n in m.graph.node}
        assert ops <= {"Conv", "Relu", "Gemm", "Flatten", "Concat", "Add", "Mul", "Sub", "Sigmoid", "Tanh", "Slice",
                       "Constant"}, ops
        meta = read_metadata(tmp_path / f"{role}.onnx")
        assert meta["vmsr.role"] == role and meta["vmsr.contract"] == "1"
        assert (meta["vmsr.image_height"], meta["vmsr.image_width"]) == ("24", "32")
        assert meta["vmsr.pixel_mean"] == "0.4,0.5,0.6" and meta["vmsr.pixel_std"] == "0.2,0.25,0.3"
        assert meta["vmsr.actions"] == "stay,left,right,forward"
        assert "seed=3" in meta["vmsr.producer"]
        if role != "inverse":
            assert meta["vmsr.num_subroutines"] == "3" and meta["vmsr.subroutine_length"] == "6"
        if role == "subroutine":
            assert meta["vmsr.hidden_size"] == "16"


def test_onnxruntime_matches_pytorch_over_several_steps(tmp_path):
    """π unrolled through onnxruntime (h fed back by hand, as the runtime does) equals PyTorch."""
    _, _, pi = build_models(SPEC, seed=1)
    export_role(pi, "subroutine", SPEC, tmp_path / "subroutine.onnx")
    sess = ort.InferenceSession(str(tmp_path / "subroutine.onnx"), providers=["CPUExecutionProvider"])
    x = example_inputs("subroutine", SPEC, n=3, seed=9)
    h_ort = np.zeros((3, SPEC.hidden_size), np.float32)
    h_pt = torch.zeros(3, SPEC.hidden_size)
    for _ in range(4):
        logits_ort, h_ort = sess.run(None, {"obs": x["obs"], "z": x["z"], "prev_action": x["prev_action"], "h": h_ort})
        with torch.no_grad():
            logits_pt, h_pt = pi(torch.from_numpy(x["obs"]), torch.from_numpy(x["z"]), torch.from_numpy(x["prev_action"]), h_pt)
        np.testing.assert_allclose(logits_ort, logits_pt.numpy(), atol=1e-4)
        np.testing.assert_allclose(h_ort, h_pt.numpy(), atol=1e-5)
    assert not np.allclose(h_ort, 0.0)


def test_gru_step_equals_torch_grucell():
    pi = SubroutinePolicy(SPEC)
    cell = torch.nn.GRUCell(pi.gru.ih.in_features, SPEC.hidden_size)
    with torch.no_grad():
        cell.weight_ih.copy_(pi.gru.ih.weight)
        cell.bias_ih.copy_(pi.gru.ih.bias)
        cell.weight_hh.copy_(pi.gru.hh.weight)
        cell.bias_hh.copy_(pi.gru.hh.bias)
        x, h = torch.randn(5, pi.gru.ih.in_features), torch.randn(5, SPEC.hidden_size)
        torch.testing.assert_close(pi.gru(x, h), cell(x, h))


def test_parity_check_catches_a_wrong_file(tmp_path):
    psi, alpha, _ = build_models(SPEC, seed=0)
    export_role(alpha, "affordance", SPEC, tmp_path / "affordance.onnx")
    other = build_models(SPEC, seed=1)[1]
    assert parity_error(other, "affordance", SPEC, tmp_path / "affordance.onnx") > 1e-3
    with pytest.raises(ExportMismatch, match="onnxruntime differs from PyTorch"):
        export_role(psi, "inverse", SPEC, tmp_path / "inverse.onnx", atol=-1.0)
    assert not (tmp_path / "inverse.onnx").exists()


def test_resnet18_backbone_exports(tmp_path):
    spec = ModelSpec(image_height=32, image_width=32, backbone="resnet18", feature_size=32, hidden_size=16)
    errs = export_fresh(tmp_path, spec, seed=0)
    assert all(e < 1e-3 for e in errs.values())


def test_annotating_counts_changes_the_metadata_and_nothing_else(tmp_path):
    from vmsr_train.export import main

    spec = ModelSpec(image_height=24, image_width=32, num_subroutines=4, hidden_size=16, subroutine_length=3,
                     feature_size=16)
    export_fresh(tmp_path, spec, seed=3)
    before = {n: onnx.load(str(tmp_path / f"{n}.onnx")) for n in ("inverse", "affordance", "subroutine")}
    main(["--annotate", str(tmp_path), "--interaction-samples", "30000", "--video-frames", "205000"])
    main(["--annotate", str(tmp_path), "--interaction-samples", "45000"])  # again: replaced, not doubled
    for name, old in before.items():
        new = onnx.load(str(tmp_path / f"{name}.onnx"))
        assert new.graph.SerializeToString() == old.graph.SerializeToString()
        meta = read_metadata(tmp_path / f"{name}.onnx")
        assert meta["vmsr.interaction_samples"] == "45000" and meta["vmsr.video_frames"] == "205000"
        assert [p.key for p in new.metadata_props].count("vmsr.interaction_samples") == 1
        counts = ("vmsr.interaction_samples", "vmsr.video_frames")
        assert {k: v for k, v in meta.items() if k not in counts} == {p.key: p.value for p in old.metadata_props}
    with pytest.raises(SystemExit):
        main(["--annotate", str(tmp_path / "nothing")])
