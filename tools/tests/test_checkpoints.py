"""Checkpoints rebuilt from exported ONNX models are the nets that were exported."""

from __future__ import annotations

import onnx
import pytest
import torch

from vmsr_train.checkpoints import checkpoints_from_onnx, load_checkpoint
from vmsr_train.export import export_fresh
from vmsr_train.nets import AffordanceModel, InverseModel, ModelSpec, SubroutinePolicy, build_models

SPEC = ModelSpec(image_height=24, image_width=32, num_subroutines=3, hidden_size=16, subroutine_length=6,
                 feature_size=24, pixel_mean=(0.4, 0.5, 0.6), pixel_std=(0.2, 0.25, 0.3))


def test_rebuilt_checkpoints_are_the_exported_nets(tmp_path):
    export_fresh(tmp_path / "models", SPEC, seed=3)
    diffs = checkpoints_from_onnx(tmp_path / "models", tmp_path / "ck")
    assert set(diffs) == {"psi", "alpha", "pi"} and max(diffs.values()) < 1e-4
    nets = dict(zip(("psi", "alpha", "pi"), build_models(SPEC, seed=3)))
    for role, cls in (("psi", InverseModel), ("alpha", AffordanceModel), ("pi", SubroutinePolicy)):
        net, spec, info = load_checkpoint(tmp_path / "ck" / f"{role}.pt", cls)
        assert spec.to_dict() == SPEC.to_dict()
        want = nets[role].state_dict()
        assert set(net.state_dict()) == set(want)
        for k, v in net.state_dict().items():
            assert torch.equal(v, want[k]), (role, k)
        assert "rebuilt from" in info["producer"] and "seed=3" in info["producer"]


def test_a_model_missing_a_weight_is_refused_by_name(tmp_path):
    export_fresh(tmp_path, SPEC, seed=0)
    path = tmp_path / "affordance.onnx"
    m = onnx.load(str(path))
    kept = [t for t in m.graph.initializer if t.name != "head.bias"]
    del m.graph.initializer[:]
    m.graph.initializer.extend(kept)
    onnx.save(m, str(path))
    with pytest.raises(SystemExit, match="head.bias"):
        checkpoints_from_onnx(tmp_path, tmp_path / "ck")
