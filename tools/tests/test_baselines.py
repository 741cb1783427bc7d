"""The learned baselines of Table 1 (DIAYN, curiosity): the Explore task, training that
learns, resuming, export, and `vmsr eval explore` running them."""

from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest

from conftest import REPO


@pytest.fixture(scope="module")
def psi(tmp_path_factory):
    """ψ rebuilt from the shipped inverse.onnx (the baselines' frozen trunk)."""
    from vmsr_train.checkpoints import main as rebuild

    out = tmp_path_factory.mktemp("ckpt")
    rebuild(["--from-onnx", str(REPO / "models"), "--out", str(out)])
    return out / "psi.pt"


@pytest.fixture(scope="module")
def two_rooms(tmp_path_factory):
    """A ROS map of two 2 m x 2 m rooms joined by a 0.8 m door: two regions, two looks."""
    d = tmp_path_factory.mktemp("map")
    w, h = 88, 48  # 5 cm pixels, walls two pixels thick
    img = np.zeros((h, w), np.uint8)
    img[2:-2, 2:-2] = 254
    img[:, 43:45] = 0
    img[16:32, 43:45] = 254
    (d / "rooms.pgm").write_bytes(f"P5\n{w} {h}\n255\n".encode() + img.tobytes())
    (d / "rooms.yaml").write_text("image: rooms.pgm\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\n"
                                  "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n")
    return d / "rooms.yaml"


def test_explore_task_has_no_reward_and_ends_by_its_budget_only():
    from vmsr_env.gym import GoalVectorEnv

    env = GoalVectorEnv(num_envs=4, task="explore", building="train-inverse", budget=7, seed=3)
    assert env.vec_env.building == "train-inverse" and not env.vec_env.has_goal
    obs, _ = env.reset()
    assert obs.shape == (4, 60, 80, 3)
    rng = np.random.default_rng(0)
    for t in range(1, 15):
        obs, r, term, trunc, infos = env.step(rng.integers(0, 4, 4))
        assert (r == 0).all() and not term.any()
        assert trunc.all() == (t % 7 == 0) and trunc.any() == (t % 7 == 0)
    with pytest.raises(ValueError, match="building"):
        GoalVectorEnv(num_envs=2, task="explore", building="no-such-floor")


def test_diayn_learns_skills_a_discriminator_tells_apart(psi, two_rooms, tmp_path):
    """On a toy floor of two rooms with two looks, two skills held for a whole episode become
    distinguishable from single frames well above chance (1/2), from chance at the start: a
    DIAYN whose policy ignored z, or whose reward did not pay for telling skills apart, stays
    at chance, so a broken one cannot pass for one that collapses like the paper's."""
    from vmsr_train.train_diayn import main

    out = tmp_path / "diayn"
    main(["--out", str(out), "--psi", str(psi), "--map", str(two_rooms), "--steps", "40960",
          "--episode-steps", "16", "--skill-length", "0", "--num-skills", "2", "--envs", "8", "--rollout", "16",
          "--lr", "0.002", "--entropy", "0.003", "--checkpoint-every", "20480", "--seed", "1"])
    rows = [json.loads(line) for line in (out / "curves.jsonl").read_text().splitlines()]
    first = np.mean([r["disc_accuracy"] for r in rows[:20]])
    last = np.mean([r["disc_accuracy"] for r in rows[-40:]])
    assert first < 0.6, first
    assert last > 0.65, (first, last)
    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == ["policy-20480.pt", "policy-40960.pt"]
    assert (out / "curves.png").is_file()


def test_training_resumes_from_its_state(psi, tmp_path):
    from vmsr_train.train_curiosity import main

    out = tmp_path / "cur"
    args = ["--out", str(out), "--psi", str(psi), "--envs", "4", "--rollout", "8", "--checkpoint-every", "64",
            "--episode-steps", "20"]
    main(args + ["--steps", "64"])
    first = (out / "curves.jsonl").read_text().splitlines()
    summary = main(args + ["--steps", "128"])
    rows = [json.loads(line) for line in (out / "curves.jsonl").read_text().splitlines()]
    assert (out / "curves.jsonl").read_text().splitlines()[: len(first)] == first
    assert [r["env_step"] for r in rows] == [32 * (i + 1) for i in range(4)]
    assert summary["env_steps"] == 128 and {"forward_error", "inverse_accuracy"} <= set(rows[0])


def test_exported_baselines_run_in_the_exploration_table(psi, tmp_path, vmsr_binary):
    from vmsr_train.export import main as export
    from vmsr_train.export import read_metadata
    from vmsr_train.train_curiosity import main as curiosity
    from vmsr_train.train_diayn import main as diayn

    for name, train in (("diayn", diayn), ("curiosity", curiosity)):
        run = tmp_path / name
        train(["--out", str(run), "--psi", str(psi), "--envs", "4", "--rollout", "8", "--steps", "64",
               "--checkpoint-every", "64"])
        export(["--policy", str(run / "checkpoints" / "policy-64.pt"), "--out", str(tmp_path / "baselines" / name)])
    meta = read_metadata(tmp_path / "baselines" / "curiosity" / "subroutine.onnx")
    assert meta["vmsr.num_subroutines"] == "1" and meta["vmsr.subroutine_length"] == "100000"
    assert meta["vmsr.interaction_samples"] == "64" and meta["vmsr.video_frames"] == "0"
    assert read_metadata(tmp_path / "baselines" / "diayn" / "subroutine.onnx")["vmsr.num_subroutines"] == "4"
    out = tmp_path / "eval"
    subprocess.run([str(vmsr_binary), "eval", "explore", "--building", "val", "--starts", "5", "--rollouts", "2",
                    "--steps", "30", "--baselines", str(tmp_path / "baselines"), "--out", str(out),
                    "--consistency-starts", "1", "--consistency-rollouts", "2", "--consistency-steps", "10"],
                   check=True, cwd=REPO, stdout=subprocess.DEVNULL)
    table = {r["method"]: r for r in json.loads((out / "results.json").read_text())["table"]}
    assert list(table) == ["random", "forward-bias", "always-forward", "always-forward (paper code)", "curiosity",
                           "skills (DIAYN)", "subroutines (uniform z)", "subroutines (ours)"]
    assert table["curiosity"]["interaction_samples"] == 64 and table["random"]["interaction_samples"] == 0
    assert "| curiosity |" in (out / "table.md").read_text()
    bad = subprocess.run([str(vmsr_binary), "eval", "explore", "--building", "val", "--methods", "diayn",
                          "--baselines", str(tmp_path / "nothing-here"), "--out", str(tmp_path / "e2")],
                         cwd=REPO, capture_output=True, text=True)
    assert bad.returncode != 0 and "nothing-here" in bad.stderr


def test_the_checkpoint_is_picked_on_val_and_exported(psi, tmp_path, vmsr_binary):
    from vmsr_train.export import read_metadata
    from vmsr_train.select_baseline import main as select
    from vmsr_train.train_curiosity import main as curiosity

    run = tmp_path / "cur"
    curiosity(["--out", str(run), "--psi", str(psi), "--envs", "4", "--rollout", "8", "--steps", "64",
               "--checkpoint-every", "32"])
    out = tmp_path / "picked"
    summary = select(["--run", str(run), "--method", "curiosity", "--out", str(out), "--vmsr", str(vmsr_binary),
                      "--starts", "2", "--rollouts", "1"])
    assert [r["env_steps"] for r in summary["checkpoints"]] == [32, 64]
    best = min(summary["checkpoints"], key=lambda r: r["adt_m"])
    assert summary["chosen"] == best and "val" in summary["rule"]
    assert read_metadata(out / "subroutine.onnx")["vmsr.interaction_samples"] == str(best["env_steps"])
    assert json.loads((out / "selection.json").read_text())["chosen"] == best
    with pytest.raises(SystemExit, match="no checkpoints"):
        select(["--run", str(tmp_path / "empty"), "--method", "diayn", "--out", str(tmp_path / "x")])
