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
import pytest

from conftest import REPO, TOOLS
from vmsr_train.export import read_metadata

UPSTREAM = ["interact", "interact-val", "inverse", "walks", "label"]
DOWNSTREAM = ["subroutines", "affordance", "heldout", "export", "report"]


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

    # α scored on the val building, which no stage trained on, and that figure in the report.
    held = json.loads((out / "heldout.json").read_text())
    assert held["building"] == "val" and held["alpha"]["clips"] > 0
    assert s["affordance_heldout_information_nats"]["clips"] == held["alpha"]["clips"]
    assert "which no stage trained on" in (models / "README.md").read_text()

    alpha = json.loads((out / "checkpoints" / "alpha.json").read_text())
    assert alpha["init_from"].endswith("pi.pt") and alpha["args"]["alpha_stride"] == 1
    pi = json.loads((out / "checkpoints" / "pi.json").read_text())["args"]
    assert (pi["encoder"], pi["clip_start_prev"], pi["z_prior"], pi["f_input"]) == ("pooled", "stay", "balance", "onehot")

    # The other side of every option, in the resume run (the downstream stages re-run anyway).
    options = ["--subroutine-steps", "12", "--z-prior", "alpha", "--alpha-init", "joint", "--f-input", "probs",
               "--encoder", "positional", "--clip-start-prev", "episode", "--alpha-stride", "2"]
    log = _pipeline(out, vmsr_binary, *options)
    for stage in UPSTREAM:
        assert f"== {stage}: up to date, skipped" in log, log
    for stage in DOWNSTREAM:
        assert f"== {stage}: done" in log, log
    settings = json.loads((out / "report.json").read_text())["settings"]
    assert settings["subroutine_steps"] == 12 and settings["z_prior"] == "alpha" and settings["f_input"] == "probs"
    assert json.loads((out / "checkpoints" / "alpha.json").read_text())["init_from"].endswith("alpha-joint.pt")
    assert "learned prior α" in (models / "README.md").read_text()


def test_pipeline_lists_the_options_and_refuses_a_joint_alpha_without_its_prior(tmp_path, capsys):
    from vmsr_train import pipeline

    with pytest.raises(SystemExit):
        pipeline.main(["--help"])
    text = capsys.readouterr().out
    for flag in ("--z-prior {balance,alpha,none}", "--encoder {positional,pooled}", "--f-input {onehot,probs}",
                 "--clip-start-prev {stay,episode}", "--alpha-init {pi_trunk,joint,scratch}", "--alpha-stride",
                 "--alpha-patience", "--clip-stride", "fast", "--randomise", "--interact", "--interact-val", "--videos",
                 "--video-every"):
        assert flag in text, flag
    with pytest.raises(SystemExit, match="--alpha-init joint starts α from the prior trained with --z-prior alpha"):
        pipeline.main(["--out", str(tmp_path / "run"), "--preset", "toy", "--alpha-init", "joint"])
    assert not (tmp_path / "run").exists()


def test_shipping_keeps_the_hand_written_ablations_section(tmp_path):
    from vmsr_train.pipeline import ABLATIONS, ship_models

    models, ship = tmp_path / "models", tmp_path / "ship"
    models.mkdir()
    for name in ("inverse.onnx", "affordance.onnx", "subroutine.onnx", "curves.png"):
        (models / name).write_bytes(b"new " + name.encode())
    (models / "README.md").write_text("# Shipped models\n\nnew note\n")
    ship.mkdir()
    (ship / "README.md").write_text(f"# Shipped models\n\nold note\n\n{ABLATIONS}\n\n| run | x |\n")
    ship_models(models, ship)
    note = (ship / "README.md").read_text()
    assert "new note" in note and "old note" not in note
    assert note.count(ABLATIONS) == 1 and note.endswith("| run | x |\n")
    assert (ship / "inverse.onnx").read_bytes() == b"new inverse.onnx"
    # Without a section to keep, the note is the new one as written.
    (ship / "README.md").write_text("old\n")
    ship_models(models, ship)
    assert (ship / "README.md").read_text() == "# Shipped models\n\nnew note\n"


def test_the_pipeline_trains_on_recorded_interaction_and_a_folder_of_videos(tmp_path, vmsr_binary):
    """`--interact DIR`, `--interact-val DIR` and `--videos DIR` in place of the simulator's data:
    ψ trained and scored on recorded interaction, the walks the frames `vmsr label` picked from
    real video files (here filmed by `vmsr sim video`), and the labels judged on the simulated
    `val` walks."""
    rec, rec_val, videos = tmp_path / "rec", tmp_path / "rec-val", tmp_path / "videos"
    videos.mkdir()
    subprocess.run([str(vmsr_binary), "dataset", "interact", "--split", "train-inverse", "--starts", "6",
                    "--steps", "10", "--out", str(rec), "--quiet"], check=True, capture_output=True)
    subprocess.run([str(vmsr_binary), "record", "interact", "--config", str(REPO / "firmware_config" / "sim.toml"),
                    "--steps", "20", "--episode-steps", "10", "--out", str(rec_val), "--quiet"],
                   check=True, capture_output=True)
    sources = ("--interact", str(rec), "--interact-val", str(rec_val), "--videos", str(videos), "--video-every", "10")
    for seed, moves in ((0, 45), (1, 25)):
        subprocess.run([str(vmsr_binary), "sim", "video", "--seed", str(seed), "--moves", str(moves),
                        "--width", "160", "--height", "90", "--out", str(videos / f"walk{seed}.mp4"),
                        "--truth", str(tmp_path / f"walk{seed}-moves.npy")], check=True, capture_output=True)
    out = tmp_path / "run"
    log = _pipeline(out, vmsr_binary, *sources)
    assert not (out / "interact").exists() and not (out / "interact-val").exists(), "recordings are read in place"
    manifest = json.loads((out / "walks" / "manifest.json").read_text())
    # Toy episodes are 20 moves: 45 moves make 2 episodes, 25 make 1.
    assert manifest["kind"] == "videos" and manifest["episodes"] == 3 and manifest["steps"] == 20
    assert manifest["buildings"] == ["walk0.mp4", "walk1.mp4"]
    assert np.load(out / "labels.npy").shape == (3, 20)
    psi = json.loads((out / "checkpoints" / "psi.json").read_text())
    assert psi["train_samples"] == 60 and psi["args"]["val_data"] == str(rec_val.resolve())
    report = json.loads((out / "report.json").read_text())
    assert report["pseudo_labels"]["judged_on"] == "walks-val"
    assert report["sources"] == {"interact": str(rec), "interact_val": str(rec_val), "videos": str(videos)}
    assert report["summary"]["data"]["interact_val_samples"] == psi.get("val_usable", psi["val"])["n"] > 0
    note = (out / "models" / "README.md").read_text()
    assert f"recorded, `{rec}`" in note and f"frames of videos (`{videos}`)" in note
    assert f"recorded, `{rec_val}`" in note and "ψ accuracy, recorded val interaction, moves that did not bump" in note
    # A new video re-runs everything from the labels on; nothing upstream of them.
    subprocess.run([str(vmsr_binary), "sim", "video", "--seed", "2", "--moves", "21", "--width", "160",
                    "--height", "90", "--out", str(videos / "walk2.mp4"), "--truth", str(tmp_path / "m2.npy")],
                   check=True, capture_output=True)
    log = _pipeline(out, vmsr_binary, *sources)
    for stage in ("interact", "interact-val", "inverse"):
        assert f"== {stage}: up to date, skipped" in log, log
    for stage in ("walks", "label", *DOWNSTREAM):
        assert f"== {stage}: done" in log, log
    assert json.loads((out / "walks" / "manifest.json").read_text())["episodes"] == 4


def test_recorded_sources_that_cannot_train_are_refused_up_front(tmp_path, vmsr_binary):
    env = dict(os.environ, PYTHONPATH=str(TOOLS))

    def run(*extra):
        cmd = [sys.executable, "-m", "vmsr_train.pipeline", "--preset", "toy", "--out", str(tmp_path / "run"),
               "--vmsr", str(vmsr_binary), *extra]
        return subprocess.run(cmd, cwd=TOOLS, env=env, capture_output=True, text=True, timeout=300)

    (tmp_path / "empty").mkdir()
    r = run("--videos", str(tmp_path / "empty"))
    assert r.returncode != 0 and "no video files" in r.stderr, r.stderr[-2000:]
    r = run("--interact", str(tmp_path / "empty"))
    assert r.returncode != 0 and "--interact" in r.stderr and "manifest.json" in r.stderr, r.stderr[-2000:]
    r = run("--interact-val", str(tmp_path / "empty"))
    assert r.returncode != 0 and "--interact-val" in r.stderr and "manifest.json" in r.stderr, r.stderr[-2000:]
    r = run("--video-every", "10")
    assert r.returncode != 0 and "no --videos was given" in r.stderr, r.stderr[-2000:]
