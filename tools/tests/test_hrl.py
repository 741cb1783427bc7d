"""Hierarchical RL for goal tasks (train_hrl, hrl): initialisations, the recurrent re-scoring
PPO relies on, a tiny end-to-end run on the real simulator, export of the meta role, and the
sample-efficiency arithmetic."""

from __future__ import annotations

import json

import numpy as np
import onnx
import pytest
import torch

from vmsr_train.checkpoints import save_checkpoint
from vmsr_train.export import read_metadata
from vmsr_train.hrl import rolling, steps_to_target
from vmsr_train.nets import STAY, AffordanceModel, InverseModel, MetaController, ModelSpec, SubroutinePolicy
from vmsr_train.train_hrl import (
    HrlArgs,
    Rollouts,
    build_policy,
    copy_subroutine_policy,
    match_feature_scale,
    rescore,
    train,
    trunk_from_inverse,
)

pytest.importorskip("vmsr_env")

SPEC = ModelSpec(image_height=24, image_width=32, num_subroutines=4, hidden_size=16, subroutine_length=3, feature_size=16)


@pytest.fixture
def checkpoints(tmp_path):
    """psi.pt, alpha.pt, pi.pt as the pipeline writes them, from seeded untrained nets."""
    torch.manual_seed(5)
    d = tmp_path / "ckpt"
    for name, cls in (("psi", InverseModel), ("alpha", AffordanceModel), ("pi", SubroutinePolicy)):
        save_checkpoint(d / f"{name}.pt", cls(SPEC), SPEC, {"producer": "test"})
    return d


def test_inverse_trunk_on_one_frame_equals_psi_on_the_pair():
    torch.manual_seed(0)
    psi, mu = InverseModel(SPEC), MetaController(SPEC)
    trunk_from_inverse(mu.trunk, psi)
    x = torch.randn(3, 3, 24, 32)
    with torch.no_grad():
        assert torch.allclose(mu.trunk(x), psi.trunk(torch.cat([x, x], 1)), atol=1e-5)


def test_feature_scale_is_matched_and_only_the_scale_changes():
    torch.manual_seed(1)
    a, b = MetaController(SPEC).trunk, MetaController(SPEC).trunk
    x = torch.randn(8, 3, 24, 32)
    with torch.no_grad():
        before = b(x).clone()
        c = match_feature_scale(b, a, x)
        rms = lambda t: t.pow(2).mean().sqrt()  # noqa: E731
        assert torch.allclose(rms(b(x)), rms(a(x)), rtol=1e-4)
        assert torch.allclose(b(x), before * c, atol=1e-6)


def test_a_flat_policy_becomes_every_subroutine(tmp_path):
    """The curiosity initialisation: a K = 1 policy copied into K = 4 acts as it whatever z;
    a K = 4 one (DIAYN) is copied as it is."""
    torch.manual_seed(2)
    flat_spec = ModelSpec(**{**SPEC.__dict__, "num_subroutines": 1})
    flat, many = SubroutinePolicy(flat_spec), SubroutinePolicy(SPEC)
    copy_subroutine_policy(flat, many)
    x, prev, h = torch.randn(2, 3, 24, 32), torch.eye(4)[[0, 3]], torch.randn(2, SPEC.hidden_size)
    with torch.no_grad():
        want = flat(x, torch.ones(2, 1), prev, h)
        for z in range(4):
            got = many(x, torch.eye(4)[[z, z]], prev, h)
            assert torch.allclose(got[0], want[0], atol=1e-5) and torch.allclose(got[1], want[1], atol=1e-5)
    other = SubroutinePolicy(SPEC)
    copy_subroutine_policy(many, other)
    assert all(torch.equal(a, b) for a, b in zip(many.state_dict().values(), other.state_dict().values()))


def test_learned_baseline_inits_need_their_models(checkpoints, tmp_path):
    args = HrlArgs(out=str(tmp_path / "r"), init="diayn", checkpoints=str(checkpoints),
                   baselines=str(tmp_path / "none"))
    with pytest.raises(SystemExit, match="diayn"):
        build_policy(args)


def test_meta_from_alpha_starts_as_alpha(checkpoints, tmp_path):
    mu, pi, _, _, _ = build_policy(HrlArgs(out=str(tmp_path), init="ours", checkpoints=str(checkpoints)))
    alpha = AffordanceModel(SPEC)
    alpha.load_state_dict(torch.load(checkpoints / "alpha.pt", weights_only=True)["state_dict"])
    x, goal = torch.randn(4, 3, 24, 32), torch.tensor([[3.0, 0.5], [1.0, -2.0], [0.0, 0.0], [7.0, 3.1]])
    with torch.no_grad():
        assert torch.allclose(mu(x, goal), alpha(x), atol=1e-6)
        # ...but the goal can move it once the goal path learns (it is wired in, not ignored)
        torch.nn.init.normal_(mu.goal_out.weight)
        assert not torch.allclose(mu(x, goal), alpha(x), atol=1e-3)
    random_mu, _, _, _, _ = build_policy(HrlArgs(out=str(tmp_path), init="random", checkpoints=str(checkpoints)))
    assert not torch.allclose(random_mu.trunk.fc.weight, mu.trunk.fc.weight)


def test_rescore_reproduces_the_rollouts_log_probs(checkpoints, tmp_path):
    """PPO's ratio is 1 before any update only if the re-run GRU (reset at option starts) and
    μ's masked log-prob match what the rollout sampled with: checked over episode ends too."""
    args = HrlArgs(out=str(tmp_path), init="ours", checkpoints=str(checkpoints), envs=3, option_length=3)
    mu, pi, critic, spec, _ = build_policy(args)
    from vmsr_train.train_hrl import make_env

    roll = Rollouts(make_env(args, spec, 3, 0), mu, pi, critic, spec, 3, torch.Generator().manual_seed(0))
    h0 = roll.h.clone()
    steps, dones = [], []
    for _ in range(70):  # past a 50-step budget, so episodes end inside the rollout
        s = roll.act()
        _, d, _ = roll.step(s["action"])
        dones.append(d.astype(bool))
        steps.append(s)
    batch = {k: torch.stack([s[k] for s in steps]) for k in steps[0]}
    with torch.no_grad():
        logp, ent, value = rescore(mu, pi, critic, batch, h0, spec.num_subroutines)
    assert np.array(dones).any()
    # an option begins at an episode's first step and then every L = 3 steps, nowhere else
    for env in range(3):
        since = 0
        for t in range(70):
            first = t == 0 or dones[t - 1][env]
            since = 0 if first else since + 1
            assert bool(batch["new"][t, env]) == (since % 3 == 0), (env, t)
    assert torch.allclose(logp, batch["logp"], atol=1e-5)
    assert torch.allclose(value, batch["value"], atol=1e-5)
    assert (ent > 0).all()


@pytest.mark.parametrize("rule", ["stay", "episode"])
def test_prev_action_when_a_new_subroutine_starts(checkpoints, tmp_path, rule):
    """With "stay" π sees a_prev = stay whenever μ picks a new z and h is reset (as π was trained
    on clips, and as the runtime steps it); "episode" carries the last action over."""
    from vmsr_train.train_hrl import make_env

    args = HrlArgs(out=str(tmp_path), init="ours", checkpoints=str(checkpoints), envs=3, option_length=3,
                   clip_start_prev=rule)
    mu, pi, critic, spec, _ = build_policy(args)
    roll = Rollouts(make_env(args, spec, 3, 0), mu, pi, critic, spec, 3, torch.Generator().manual_seed(0), rule)
    steps = []
    for _ in range(30):
        steps.append(roll.act())
        roll.step(steps[-1]["action"])
    new, prev, action = (torch.stack([s[k] for s in steps]) for k in ("new", "prev", "action"))
    assert new[1:].any()
    assert ((prev[new] == STAY).all()) == (rule == "stay")
    inside = ~new[1:]
    assert torch.equal(prev[1:][inside], action[:-1][inside])  # within a subroutine: the last action


def test_tiny_run_is_deterministic_and_exports_the_meta_role(checkpoints, tmp_path):
    def run(name):
        args = HrlArgs(out=str(tmp_path / name), init="ours", checkpoints=str(checkpoints), steps=512, envs=4,
                       rollout=16, eval_episodes=4, option_length=4, export=True)
        return train(args)

    a, b = run("a"), run("b")
    assert (tmp_path / "a" / "episodes.jsonl").read_text() == (tmp_path / "b" / "episodes.jsonl").read_text()
    assert a["final"] == b["final"]
    rows = [json.loads(line) for line in (tmp_path / "a" / "episodes.jsonl").read_text().splitlines()]
    assert rows and all(r["steps"] <= 50 for r in rows)
    meta = read_metadata(tmp_path / "a" / "models" / "meta.onnx")
    assert meta["vmsr.role"] == "meta" and meta["vmsr.task"] == "pointgoal"
    assert meta["vmsr.subroutine_length"] == "4"  # the option length, not π's T
    assert read_metadata(tmp_path / "a" / "models" / "subroutine.onnx")["vmsr.subroutine_length"] == "3"
    m = onnx.load(str(tmp_path / "a" / "models" / "meta.onnx"))
    assert [i.name for i in m.graph.input] == ["obs", "goal"]
    assert [o.name for o in m.graph.output] == ["subroutine_logits"]


def test_steps_to_target_and_rolling_rate():
    steps = np.arange(1, 11) * 100
    success = np.array([0, 0, 0, 1, 0, 1, 1, 1, 1, 1], dtype=float)
    assert steps_to_target(steps, success, window=4, target=0.75) == 700  # episodes 4-7: 3 of 4
    assert steps_to_target(steps, success, window=4, target=1.0) == 900
    assert steps_to_target(steps, np.zeros(10), window=4, target=0.1) is None
    r = rolling(steps, success, 4, np.array([50, 300, 400, 1000]))
    assert np.isnan(r[0]) and np.isnan(r[1])  # no rate before a whole window has finished
    assert r[2] == 0.25 and r[3] == 1.0


def test_eval_hrl_replays_the_runs_final_evaluation(checkpoints, tmp_path, capsys):
    from vmsr_train import eval_hrl

    args = HrlArgs(out=str(tmp_path / "r"), init="ours", checkpoints=str(checkpoints), steps=256, envs=4,
                   rollout=16, eval_episodes=6, option_length=4)
    final = train(args)["final"]
    capsys.readouterr()
    eval_hrl.main(["--run", str(tmp_path / "r"), "--episodes", "6", "--seed", str(final["seed"])])
    assert json.loads(capsys.readouterr().out) == final
