"""The training options of f + π and α: π's previous action at a clip start, the pooled
encoder, the learned α prior of z, f on ψ's probabilities, and α's stride, init and early
stopping. Synthetic walks, a few steps each."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import torch.nn.functional as F

import vmsr_train.train_affordance as ta
from vmsr_train.checkpoints import load_checkpoint, save_checkpoint
from vmsr_train.data import DatasetError, EpisodeFrames, open_dataset, slice_clips
from vmsr_train.nets import NUM_ACTIONS, STAY, AffordanceModel, InverseModel, ModelSpec, SubroutinePolicy, TrajectoryEncoder
from vmsr_train.train_affordance import AffordanceArgs
from vmsr_train.train_subroutines import (
    ClipModel,
    SubroutineArgs,
    clip_batch,
    encoder_input,
    evaluate,
    load_probs,
    z_prior_term,
)
from vmsr_train.train_subroutines import train as train_pi

SPEC = ModelSpec(image_height=24, image_width=32, hidden_size=8, feature_size=16, subroutine_length=10)


def _args(**kw) -> SubroutineArgs:
    return SubroutineArgs(walks="", labels="", psi="", out_pi="", out_f="", **kw)


@pytest.fixture
def walks(walks_small, tmp_path):
    """(walks folder, its expert moves as pseudo-labels .npy, a ψ checkpoint at its image size)."""
    labels = tmp_path / "labels.npy"
    np.save(labels, open_dataset(walks_small).concat("expert"))
    torch.manual_seed(0)
    save_checkpoint(tmp_path / "ck" / "psi.pt", InverseModel(SPEC), SPEC, {"producer": "test"})
    return walks_small, labels, tmp_path / "ck"


def test_clip_start_prev_is_stay_or_the_action_before_the_clip(walks_small):
    ds = open_dataset(walks_small)
    labels = ds.concat("expert")
    clips = slice_clips(labels, 10, 5)
    idx, frames = np.arange(len(clips.ep)), EpisodeFrames(ds)
    before = np.where(clips.start > 0, labels[clips.ep, np.maximum(clips.start - 1, 0)], STAY)
    assert (before != STAY).any()  # the rules differ on these clips
    for rule, first in (("stay", np.full(len(idx), STAY)), ("episode", before)):
        _, actions, prev, _ = clip_batch(frames, clips, idx, SPEC, "cpu", rule)
        p = prev.argmax(-1).numpy()
        assert (p[:, 0] == first).all(), rule
        assert (p[:, 1:] == actions[:, :-1].numpy()).all()  # teacher forcing inside the clip

        class Spy(torch.nn.Module):  # π that records what evaluation feeds it at the clip start
            seen: list = []

            def unroll(self, obs, z, prev):
                self.seen.append(prev[:, 0].argmax(1))
                return torch.zeros(*prev.shape)

        spy = Spy()
        evaluate(TrajectoryEncoder(SPEC), spy, frames, clips, idx, SPEC, "cpu", 0, batch=8, start_prev=rule)
        assert (torch.cat(spy.seen[::2]).numpy() == first).all(), rule


def _behaviour_at(start: int | None, length: int = 20) -> torch.Tensor:
    """Forward moves with one left-left-right turn at `start` (None: no turn), one-hot [1, T, 4]."""
    a = torch.full((length,), 3)
    if start is not None:
        a[start : start + 3] = torch.tensor([1, 1, 2])
    return F.one_hot(a, NUM_ACTIONS).float()[None]


def test_pooled_encoder_finds_a_behaviour_wherever_it_falls(tmp_path):
    spec = ModelSpec(subroutine_length=20)
    torch.manual_seed(0)
    pooled, positional = TrajectoryEncoder(spec, "pooled"), TrajectoryEncoder(spec, "positional")
    with torch.no_grad():
        # away from the zero-padded edges (two 3-wide convs: 4 steps each side) max pooling is shift-invariant
        assert torch.allclose(pooled(_behaviour_at(5)), pooled(_behaviour_at(12)), atol=1e-6)
        assert not torch.allclose(pooled(_behaviour_at(5)), pooled(_behaviour_at(None)), atol=1e-4)
        assert not torch.allclose(positional(_behaviour_at(5)), positional(_behaviour_at(12)), atol=1e-4)
    # the encoder kind travels with the checkpoint
    save_checkpoint(tmp_path / "f.pt", pooled, spec, {})
    loaded, _, _ = load_checkpoint(tmp_path / "f.pt", TrajectoryEncoder)
    assert loaded.pooled and torch.equal(loaded(_behaviour_at(3)), pooled(_behaviour_at(3)))


def test_alpha_prior_is_finite_reaches_alpha_and_f_and_respects_free_bits():
    torch.manual_seed(0)
    model = ClipModel(TrajectoryEncoder(SPEC, "pooled"), SubroutinePolicy(SPEC), 1.0, AffordanceModel(SPEC))
    actions = torch.randint(1, 4, (6, 10))
    obs, prev = torch.randn(6, 10, 3, 24, 32), F.one_hot(torch.zeros(6, 10, dtype=torch.long), NUM_ACTIONS).float()
    e, _, prior = model(F.one_hot(actions, NUM_ACTIONS).float(), obs, prev)
    args = _args(z_prior="alpha", prior_weight=0.05)
    term, stats = z_prior_term(e, prior, args)
    assert torch.isfinite(term) and stats["prior_kl"] >= 0
    assert abs(term.item() - 0.05 * stats["prior_kl"]) < 1e-6
    term.backward()
    for net in (model.alpha, model.f):
        assert sum(float(p.grad.abs().sum()) for p in net.parameters()) > 0
    # below the free-bits floor the term is constant: no gradient
    model.zero_grad()
    e, _, prior = model(F.one_hot(actions, NUM_ACTIONS).float(), obs, prev)
    args.free_bits = stats["prior_kl"] + 1.0
    term, _ = z_prior_term(e, prior, args)
    assert abs(term.item() - 0.05 * args.free_bits) < 1e-6
    term.backward()
    assert all(p.grad is None or not p.grad.any() for p in model.alpha.parameters())
    # the other priors
    assert z_prior_term(e, None, _args(z_prior="none"))[0].item() == 0.0
    bal, st = z_prior_term(e, None, _args(z_prior="balance", entropy_bonus=0.1))
    assert abs(bal.item() + 0.1 * st["batch_z_entropy"]) < 1e-6
    with pytest.raises(ValueError, match="z_prior 'beta': expected one of balance, alpha, none"):
        _args(z_prior="beta")


def test_f_on_probs_reads_the_file_and_refuses_a_wrong_one(walks, tmp_path):
    walks_dir, labels, ck = walks
    ds = open_dataset(walks_dir)
    path = tmp_path / "label-probs.npy"
    np.save(path, np.full((ds.episodes, ds.steps, 3), 1 / 3, np.float32))
    with pytest.raises(DatasetError, match=r"label-probs.npy: shape \[7, 20, 3\], expected \[7, 20, 4\]"):
        load_probs(str(path), ds.episodes, ds.steps)
    kw = dict(walks=str(walks_dir), labels=str(labels), psi=str(ck / "psi.pt"), out_pi=str(ck / "pi.pt"),
              out_f=str(ck / "f.pt"), hidden=8, steps=2, batch=2, f_input="probs", probs=str(path))
    with pytest.raises(DatasetError, match="label-probs.npy: shape"):
        train_pi(SubroutineArgs(**kw))
    assert not (ck / "pi.pt").exists()
    np.save(path, np.full((ds.episodes, ds.steps, 4), 0.25, np.float64))
    with pytest.raises(DatasetError, match="label-probs.npy: dtype float64, expected float32"):
        load_probs(str(path), ds.episodes, ds.steps)
    np.save(path, np.full((ds.episodes, ds.steps, 4), 0.5, np.float32))
    with pytest.raises(DatasetError, match="label-probs.npy: not probabilities"):
        load_probs(str(path), ds.episodes, ds.steps)
    # a good file: f's input is ψ's probabilities at the clip's steps; π still learns the labels
    probs = np.random.default_rng(0).dirichlet(np.ones(4), (ds.episodes, ds.steps)).astype(np.float32)
    np.save(path, probs)
    clips = slice_clips(np.load(labels), 10, 5)
    got = encoder_input(clips, np.array([4]), load_probs(str(path), ds.episodes, ds.steps))
    assert torch.equal(got[0], torch.from_numpy(probs[clips.ep[4], clips.start[4] : clips.start[4] + 10]))
    r = train_pi(SubroutineArgs(**kw))
    assert r["args"]["f_input"] == "probs" and r["val"]["action_accuracy"] is not None


@pytest.fixture
def stage(walks):
    """f.pt, pi.pt and alpha-joint.pt from a 2-step f + π run with the α prior."""
    walks_dir, labels, ck = walks
    train_pi(SubroutineArgs(walks=str(walks_dir), labels=str(labels), psi=str(ck / "psi.pt"), out_pi=str(ck / "pi.pt"),
                            out_f=str(ck / "f.pt"), hidden=8, steps=2, batch=2, z_prior="alpha", val_fraction=0.2))
    assert (ck / "alpha-joint.pt").is_file()
    return walks_dir, labels, ck


def _alpha_args(stage, **kw) -> AffordanceArgs:
    walks_dir, labels, ck = stage
    return AffordanceArgs(walks=str(walks_dir), labels=str(labels), f=str(ck / "f.pt"), out=str(ck / "alpha.pt"),
                          batch=4, val_fraction=0.2, **kw)


def test_alpha_init_and_stride(stage):
    ck = stage[2]
    weights = lambda p, cls: load_checkpoint(p, cls)[0].state_dict()  # noqa: E731
    pi, joint = weights(ck / "pi.pt", SubroutinePolicy), weights(ck / "alpha-joint.pt", AffordanceModel)
    for init in ("pi_trunk", "joint", "scratch"):
        r = ta.train(_alpha_args(stage, steps=1, lr=0.0, alpha_init=init))  # lr 0: α stays at its start
        alpha = weights(ck / "alpha.pt", AffordanceModel)
        from_pi = all(torch.equal(alpha[k], pi[k]) for k in alpha if k.startswith("trunk."))
        assert from_pi == (init == "pi_trunk"), init
        assert all(torch.equal(alpha[k], joint[k]) for k in alpha) == (init == "joint"), init
    # 7 walks x 20 steps, one held out: α trains on every clip start of the other 6, and is
    # evaluated on the held-out walk's f + π clips (stride 5)
    assert (r["clips_train"], r["clips_val"]) == (6 * 11, 3)
    assert ta.train(_alpha_args(stage, steps=1, alpha_stride=5))["clips_train"] == 6 * 3
    (ck / "alpha-joint.pt").unlink()
    with pytest.raises(ValueError, match="alpha-joint.pt: missing, needed by alpha_init=joint"):
        ta.train(_alpha_args(stage, steps=1, alpha_init="joint"))


def test_alpha_early_stopping_on_a_flat_val_loss_keeps_the_best_state(stage, monkeypatch):
    real, states = ta.evaluate, []

    def flat(net, *a, **kw):  # held-out soft CE never improves after the first evaluation
        states.append({k: v.clone() for k, v in net.state_dict().items()})
        return {**real(net, *a, **kw), "soft_ce": 1.0}

    monkeypatch.setattr(ta, "evaluate", flat)
    r = ta.train(_alpha_args(stage, steps=100, eval_every=2, patience=2, lr=1e-2))
    assert (r["best_step"], r["stopped_step"], len(r["curve"])) == (2, 6, 6)
    assert len(states) == 4  # steps 2, 4, 6, then the final report on the restored state
    assert any(not torch.equal(states[0][k], states[2][k]) for k in states[0])  # it kept training
    saved = load_checkpoint(stage[2] / "alpha.pt", AffordanceModel)[0].state_dict()
    for s in (saved, states[3]):
        assert all(torch.equal(s[k], states[0][k]) for k in states[0])
