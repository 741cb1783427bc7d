"""The whole pipeline at toy size, end to end, on the real `vmsr` binary.

Real simulator data (`vmsr dataset`), real training steps, real export, pseudo-labels from
`vmsr label`, and the exported files accepted by `vmsr check-models`. A second run with one
changed setting must skip every stage upstream of it and redo the ones downstream.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np

from conftest import TOOLS
from vmsr_train.export import read_metadata

UPSTREAM = ["interact", "interact-val", "inverse", "walks", "label"]
DOWNSTREAM = ["subroutines", "affordance", "export", "report"]


def _pipeline(out, vmsr, *extra):
    env = dict(os.environ, PYTHONPATH=str(TOOLS))
    cmd = [sys.executable, "-m", "vmsr_train.pipeline", "--preset", "toy", "--out", str(out), "--vmsr", str(vmsr), *extra]
    r = subprocess.run(cmd, cwd=TOOLS, env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-4000:]
    return r.stdout


def test_toy_pipeline_end_to_end_and_resume(tmp_path, vmsr_binary):
    out = tmp_path / "run"
    _pipeline(out, vmsr_binary)

    models = out / "models"
    for role in ("inverse", "affordance", "subroutine"):
        meta = read_metadata(models / f"{role}.onnx")
        assert meta["vmsr.role"] == role and meta["vmsr.contract"] == "1"
        assert (meta["vmsr.image_height"], meta["vmsr.image_width"]) == ("60", "80")
        assert "vmsr_train.pipeline" in meta["vmsr.producer"]
    assert json.loads((out / "parity.json").read_text())["subroutine"] < 1e-4
    manifest = json.loads((out / "walks" / "manifest.json").read_text())
    labels = np.load(out / "labels.npy")
    assert labels.shape == (manifest["episodes"], manifest["steps"]) and labels.dtype == np.uint8
    assert np.load(out / "label-probs.npy").shape == labels.shape + (4,)
    report = json.loads((out / "report.json").read_text())
    s = report["summary"]
    assert 0.0 <= s["pseudo_label_accuracy_vs_expert"] <= 1.0
    assert 0.0 <= s["inverse_val_accuracy"] <= 1.0
    # The runtime (tract) and PyTorch run the same ψ, so their labels agree (ties aside).
    assert s["runtime_vs_pytorch_label_agreement"] > 0.95
    assert (models / "README.md").read_text().count("%") > 5
    assert (models / "curves.png").stat().st_size > 10_000

    log = _pipeline(out, vmsr_binary, "--subroutine-steps", "12")
    for stage in UPSTREAM:
        assert f"== {stage}: up to date, skipped" in log, log
    for stage in DOWNSTREAM:
        assert f"== {stage}: done" in log, log
    assert json.loads((out / "report.json").read_text())["settings"]["subroutine_steps"] == 12
