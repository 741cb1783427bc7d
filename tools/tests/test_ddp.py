"""Multi-process training through torchrun: every stage with 2 CPU processes on gloo."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import torch

from conftest import TOOLS
from synth import write_dataset
from vmsr_train.checkpoints import load_checkpoint
from vmsr_train.data import open_dataset
from vmsr_train.nets import InverseModel


def _torchrun(module: str, *args: str) -> None:
    env = dict(os.environ, PYTHONPATH=str(TOOLS), OMP_NUM_THREADS="1")
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node=2",
           "-m", f"vmsr_train.{module}", *args, "--threads", "1", "--device", "cpu"]
    r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]


def test_torchrun_two_gloo_processes(tmp_path):
    data = write_dataset(tmp_path / "interact", shards=(4, 4), steps=6, h=24, w=32, seed=5)
    walks = write_dataset(tmp_path / "walks", kind="walks", shards=(4, 4), steps=20, h=24, w=32, seed=6)
    labels = tmp_path / "labels.npy"
    np.save(labels, open_dataset(walks).concat("expert"))
    psi = tmp_path / "psi.pt"
    _torchrun("train_inverse", "--data", str(data), "--out", str(psi), "--steps", "4", "--batch", "8",
              "--feature-size", "16")
    result = json.loads(psi.with_suffix(".json").read_text())
    assert result["world"] == 2 and len(result["curve"]) == 4
    net, spec, _ = load_checkpoint(psi, InverseModel)
    torch.manual_seed(0)
    fresh = InverseModel(spec)  # the seeded initial weights every rank started from
    assert any(not torch.equal(a, b) for a, b in zip(net.state_dict().values(), fresh.state_dict().values()))

    _torchrun("train_subroutines", "--walks", str(walks), "--labels", str(labels), "--psi", str(psi),
              "--out-pi", str(tmp_path / "pi.pt"), "--out-f", str(tmp_path / "f.pt"), "--steps", "3",
              "--batch", "2", "--hidden", "8", "--val-fraction", "0.25", "--z-prior", "alpha")
    result = json.loads((tmp_path / "pi.json").read_text())
    assert result["world"] == 2 and result["val"]["clips"] > 0 and "prior_kl" in result["curve"][0]
    # α from the jointly trained prior; early stopping's decision is rank 0's on every rank
    _torchrun("train_affordance", "--walks", str(walks), "--labels", str(labels), "--f", str(tmp_path / "f.pt"),
              "--out", str(tmp_path / "alpha.pt"), "--steps", "6", "--batch", "4", "--val-fraction", "0.25",
              "--alpha-init", "joint", "--eval-every", "1", "--patience", "1")
    result = json.loads((tmp_path / "alpha.json").read_text())
    assert result["world"] == 2 and result["init_from"].endswith("alpha-joint.pt")
