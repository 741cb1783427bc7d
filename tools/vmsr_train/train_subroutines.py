"""Stage 2: learn K subroutines from pseudo-labelled walks: encoder f and policy π jointly (paper 3.2).

    python -m vmsr_train.train_subroutines --walks RUN/walks --labels RUN/labels.npy \
        --psi RUN/checkpoints/psi.pt --out-pi RUN/checkpoints/pi.pt --out-f RUN/checkpoints/f.pt

Each clip (T=10 pseudo-actions, stride 5) is encoded by f into logits e over K subroutines;
z = hard Gumbel-softmax(e, τ=1) (one-hot forward, soft gradient backward: straight-through),
and π, a GRU on frame features ⊕ z ⊕ previous action, is trained with cross-entropy to predict
the clip's pseudo-actions, teacher-forced. Because the only way f can help π is through z,
z comes to name the kind of behaviour in the clip.

z prior (`--z-prior`): "balance" subtracts β·H(mean_batch softmax(e)), which rewards using all
K subroutines across a batch without forcing any one clip to be uncertain; "alpha" adds
w·max(KL(q(z|clip) || α(z|o_1)), free bits), with α (the affordance net) trained jointly as z's
learned prior from the clip's first frame, and saved for the affordance stage; "none" adds
nothing. z usage entropy is reported (nats; log K is perfectly even).

π's previous-action input at a clip's first step (`--clip-start-prev`) is "stay", as the
runtime feeds it at every subroutine switch (and the paper's code trains it), or "episode":
the action before the clip.
"""

from __future__ import annotations

import json
import sys
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn
from tqdm import tqdm

from . import cliargs, distributed
from .checkpoints import load_checkpoint, save_checkpoint
from .data import CLIP_KINDS, Clips, DatasetError, EpisodeFrames, open_dataset, slice_clips
from .nets import (
    NUM_ACTIONS,
    STAY,
    AffordanceModel,
    InverseModel,
    ModelSpec,
    SubroutinePolicy,
    TrajectoryEncoder,
    normalise,
)


@dataclass
class SubroutineArgs:
    walks: str  # walks dataset folder
    labels: str  # pseudo-labels .npy u8 [episodes, L] from `vmsr label`
    psi: str  # ψ checkpoint: image size and pixel normalisation are shared with it
    out_pi: str
    out_f: str
    subroutines: int = 4  # K
    clip_length: int = 10  # T
    clip_stride: int = 5
    hidden: int = 128
    steps: int = 2000
    batch: int = 32  # clips per step (x T frames)
    lr: float = 1e-3
    tau: float = 1.0
    clip_start_prev: Literal["stay", "episode"] = "stay"  # π's a_prev at a clip's first step
    encoder: Literal["positional", "pooled"] = "pooled"  # f: flattened over time, or max over time
    f_input: Literal["onehot", "probs"] = "onehot"  # what f reads; π's targets stay the pseudo-labels
    probs: str = ""  # ψ's softmax f32 [episodes, L, 4] from `vmsr label --probs`, for f_input=probs
    z_prior: Literal["balance", "alpha", "none"] = "balance"
    entropy_bonus: float = 0.1  # β on the batch-average z distribution (z_prior=balance)
    prior_weight: float = 0.05  # w on KL(q || α) (z_prior=alpha)
    free_bits: float = 0.0  # the batch-mean KL is clamped from below at this many nats
    out_alpha: str = ""  # z_prior=alpha: where α goes (default: alpha-joint.pt next to out_pi)
    val_fraction: float = 0.1  # walks held out (by episode) for the reported accuracy
    seed: int = 0
    threads: int = 2
    eval_every: int = 250
    device: str = "auto"

    def __post_init__(self):
        cliargs.check_choices(self)


def load_labels(path: str, episodes: int, steps: int) -> np.ndarray:
    """Pseudo-labels [episodes, L] u8, checked against the walks dataset they label."""
    p = Path(path)
    if not p.is_file():
        raise DatasetError(f"{p}: missing pseudo-labels (run `vmsr label` on the walks first)")
    labels = np.load(p, mmap_mode="r")
    if labels.shape != (episodes, steps):
        raise DatasetError(f"{p}: shape {list(labels.shape)}, expected [{episodes}, {steps}] from the walks manifest")
    if labels.dtype != np.uint8:
        raise DatasetError(f"{p}: dtype {labels.dtype}, expected uint8")
    labels = np.asarray(labels)
    if labels.size and int(labels.max()) >= NUM_ACTIONS:
        raise DatasetError(f"{p}: action index {int(labels.max())} >= {NUM_ACTIONS}")
    return labels


def load_probs(path: str, episodes: int, steps: int) -> np.ndarray:
    """ψ's softmax [episodes, L, 4] f32 (`vmsr label --probs`), checked like the labels."""
    p = Path(path) if path else None
    if p is None or not p.is_file():
        raise DatasetError(f"{p}: missing ψ probabilities (f_input=probs needs `vmsr label --probs`)")
    probs = np.load(p, mmap_mode="r")
    if probs.shape != (episodes, steps, NUM_ACTIONS):
        raise DatasetError(f"{p}: shape {list(probs.shape)}, expected [{episodes}, {steps}, {NUM_ACTIONS}] "
                           f"from the walks manifest")
    if probs.dtype != np.float32:
        raise DatasetError(f"{p}: dtype {probs.dtype}, expected float32")
    probs = np.asarray(probs)
    if not np.isfinite(probs).all() or probs.min(initial=0.0) < 0 or np.abs(probs.sum(-1) - 1).max(initial=0.0) > 1e-3:
        raise DatasetError(f"{p}: not probabilities (negative, non-finite, or rows not summing to 1)")
    return probs


def encoder_input(clips: Clips, idx: np.ndarray, probs: np.ndarray | None) -> torch.Tensor:
    """f's input for clips `idx`, [B, T, 4]: one-hot pseudo-labels, or ψ's probabilities at those steps."""
    if probs is None:
        return F.one_hot(torch.from_numpy(clips.actions[idx]), NUM_ACTIONS).float()
    steps = clips.start[idx][:, None] + np.arange(clips.actions.shape[1])
    return torch.from_numpy(probs[clips.ep[idx][:, None], steps])


def split_clips(clips: Clips, episodes: int, val_fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Clip indices for train / val, split by whole episodes so val frames are unseen."""
    rng = np.random.default_rng(seed)
    n_val = int(round(episodes * val_fraction)) if episodes > 1 else 0
    val_eps = set(rng.permutation(episodes)[:n_val].tolist())
    is_val = np.array([e in val_eps for e in clips.ep.tolist()], dtype=bool)
    return np.flatnonzero(~is_val), np.flatnonzero(is_val)


def clip_batch(frames: EpisodeFrames, clips: Clips, idx: np.ndarray, spec: ModelSpec, device,
               start_prev: str = "stay", probs: np.ndarray | None = None):
    """(obs [B,T,3,H,W], actions [B,T], prev one-hot [B,T,4], f's input [B,T,4]).

    prev at a clip's first step: stay (what π sees at every subroutine switch at run time),
    or, with start_prev="episode", the action before the clip."""
    t = clips.actions.shape[1]
    obs = normalise(torch.from_numpy(frames.batch(clips.ep[idx], clips.start[idx], t)), spec).to(device)
    actions = torch.from_numpy(clips.actions[idx]).to(device)
    first = torch.from_numpy(clips.prev[idx]) if start_prev == "episode" else torch.full((len(idx),), STAY)
    prev = torch.cat([first.to(device)[:, None], actions[:, :-1]], dim=1)
    return obs, actions, F.one_hot(prev, NUM_ACTIONS).float(), encoder_input(clips, idx, probs).to(device)


def usage_entropy(z_index: np.ndarray, k: int) -> tuple[float, list[float]]:
    """Entropy (nats) of how often each subroutine is chosen, and the usage fractions."""
    counts = np.bincount(z_index, minlength=k).astype(np.float64)
    p = counts / max(counts.sum(), 1.0)
    return float(0.0 - (p[p > 0] * np.log(p[p > 0])).sum()) + 0.0, p.tolist()


def clip_diagnostics(q: np.ndarray, actions: np.ndarray, turn_deg: float = 30.0) -> dict:
    """What z says about the clips: I(z; clip) in nats (H of the mean q minus the mean per-clip
    H(q)), the per-clip max q, and per z (argmax q) its action histogram at each clip position
    and the mean signed net turn of its clips (left minus right moves, counter-clockwise +)."""
    q = np.asarray(q, dtype=np.float64)
    n, k = q.shape
    ent = lambda p: -(p * np.log(np.clip(p, 1e-12, None))).sum(-1)  # noqa: E731
    z = q.argmax(1) if n else np.zeros(0, dtype=np.int64)
    per_z = []
    for j in range(k):
        mine = actions[z == j]
        hist = [np.bincount(mine[:, t], minlength=NUM_ACTIONS) / max(len(mine), 1)
                for t in range(actions.shape[1])] if len(mine) else []
        turns = ((mine == 1).sum(1) - (mine == 2).sum(1)) * turn_deg if len(mine) else np.zeros(0)
        per_z.append({
            "z": j,
            "clips": int(len(mine)),
            "actions_by_position": [h.tolist() for h in hist],
            "mean_net_turn_deg": float(turns.mean()) if len(turns) else None,
            "forward_fraction": float((mine == 3).mean()) if len(mine) else None,
        })
    return {
        "information_nats": float(ent(q.mean(0)) - ent(q).mean()) if n else 0.0,
        "max_q_mean": float(q.max(1).mean()) if n else None,
        "max_q_quartiles": np.quantile(q.max(1), [0.25, 0.5, 0.75]).tolist() if n else None,
        "per_z": per_z,
    }


@torch.no_grad()
def evaluate(f, pi, frames, clips: Clips, idx: np.ndarray, spec: ModelSpec, device, seed: int,
             batch: int = 64, progress: str | None = None, start_prev: str = "stay",
             probs: np.ndarray | None = None) -> dict:
    """π's action accuracy on clips `idx` with z = argmax f(clip), and with a random z for contrast."""
    f.eval()
    pi.eval()
    rng = torch.Generator().manual_seed(seed)
    k = spec.num_subroutines
    right = right_random = total = 0
    confusion = np.zeros((NUM_ACTIONS, NUM_ACTIONS), dtype=np.int64)
    zs = []
    for i in tqdm(range(0, len(idx), batch), desc=progress, leave=False, disable=progress is None):
        obs, actions, prev, f_in = clip_batch(frames, clips, idx[i : i + batch], spec, device, start_prev, probs)
        z_index = f(f_in).argmax(1)
        zs.append(z_index.cpu().numpy())
        pred = pi.unroll(obs, F.one_hot(z_index, k).float(), prev).argmax(-1)
        z_rand = torch.randint(0, k, (len(z_index),), generator=rng).to(device)
        pred_rand = pi.unroll(obs, F.one_hot(z_rand, k).float(), prev).argmax(-1)
        right += int((pred == actions).sum())
        right_random += int((pred_rand == actions).sum())
        total += actions.numel()
        np.add.at(confusion, (actions.cpu().numpy().ravel(), pred.cpu().numpy().ravel()), 1)
    f.train()
    pi.train()
    z_all = np.concatenate(zs) if zs else np.zeros(0, dtype=np.int64)
    ent, usage = usage_entropy(z_all, k)
    return {
        "clips": int(len(idx)),
        "action_accuracy": right / total if total else None,
        "action_accuracy_random_z": right_random / total if total else None,
        "per_class": {
            name: float(confusion[a, a] / confusion[a].sum()) if confusion[a].sum() else None
            for a, name in ((1, "left"), (2, "right"), (3, "forward"))
        },
        "confusion": confusion.tolist(),
        "z_entropy": ent,
        "z_entropy_max": math.log(k),
        "z_usage": usage,
    }


class ClipModel(nn.Module):
    """f, π (and α when it is z's prior) as one module, so one DDP wrapper synchronises them
    and the gradient path clip -> f -> e -> Gumbel z -> π -> loss stays inside one forward call."""

    def __init__(self, f: TrajectoryEncoder, pi: SubroutinePolicy, tau: float, alpha: AffordanceModel | None = None):
        super().__init__()
        self.f, self.pi, self.tau, self.alpha = f, pi, tau, alpha

    def forward(self, f_in, obs, prev):
        """-> (f's logits e, π's logits, α's logits on each clip's first frame or None)."""
        e = self.f(f_in)
        z = F.gumbel_softmax(e, tau=self.tau, hard=True)  # one-hot forward, soft gradient back
        prior = self.alpha(obs[:, 0]) if self.alpha is not None else None
        return e, self.pi.unroll(obs, z, prev), prior


def z_prior_term(e: torch.Tensor, prior_logits: torch.Tensor | None, args: SubroutineArgs):
    """The loss term on q = softmax(e) that keeps z informative, and its batch stats."""
    log_q = F.log_softmax(e, 1)
    mean_q = log_q.exp().mean(0)
    batch_entropy = -(mean_q * torch.log(mean_q + 1e-8)).sum()
    stats = {"batch_z_entropy": batch_entropy.item()}
    if args.z_prior == "balance":
        return -args.entropy_bonus * batch_entropy, stats
    if args.z_prior == "none":
        return e.new_zeros(()), stats
    # Learned prior (VAE-style): KL(q(z|clip) || α(z|o_1)) trains f towards z that α can
    # predict from the first view, and α towards f's z. Free bits: the batch-mean KL is
    # clamped from below, so below `free_bits` nats nothing pushes q onto the prior.
    kl = (log_q.exp() * (log_q - F.log_softmax(prior_logits, 1))).sum(1).mean()
    stats["prior_kl"] = kl.item()
    return args.prior_weight * kl.clamp(min=args.free_bits), stats


def train(args: SubroutineArgs) -> dict:
    proc = distributed.setup(args.threads, args.seed, args.device)
    _, psi_spec, _ = load_checkpoint(args.psi, InverseModel)
    spec = ModelSpec(
        image_height=psi_spec.image_height, image_width=psi_spec.image_width,
        num_subroutines=args.subroutines, hidden_size=args.hidden, subroutine_length=args.clip_length,
        backbone=psi_spec.backbone, feature_size=psi_spec.feature_size,
        pixel_mean=psi_spec.pixel_mean, pixel_std=psi_spec.pixel_std,
    )
    walks = open_dataset(args.walks, kind=CLIP_KINDS, image_size=(spec.image_height, spec.image_width))
    labels = load_labels(args.labels, walks.episodes, walks.steps)
    probs = load_probs(args.probs, walks.episodes, walks.steps) if args.f_input == "probs" else None
    clips = slice_clips(labels, args.clip_length, args.clip_stride)
    train_idx, val_idx = split_clips(clips, walks.episodes, args.val_fraction, args.seed)
    if len(train_idx) == 0:
        raise DatasetError(f"{args.walks}: no training clips (episodes {walks.episodes}, val fraction {args.val_fraction})")
    frames = EpisodeFrames(walks)

    torch.manual_seed(args.seed)
    # π first, then f, then α: π's initial weights do not depend on the encoder or z prior chosen
    pi = SubroutinePolicy(spec)
    f = TrajectoryEncoder(spec, args.encoder)
    alpha = AffordanceModel(spec) if args.z_prior == "alpha" else None
    model = distributed.wrap(ClipModel(f, pi, args.tau, alpha), proc)
    f, pi, alpha = distributed.unwrap(model).f, distributed.unwrap(model).pi, distributed.unwrap(model).alpha
    clip_kw = {"start_prev": args.clip_start_prev, "probs": probs}
    opt = torch.optim.Adam(model.parameters(), lr=args.lr)
    rng = np.random.default_rng([args.seed, proc.rank])

    curve = []
    seen, t0, eval_s = 0, time.perf_counter(), 0.0  # eval time is left out of throughput
    bar = tqdm(range(1, args.steps + 1), desc="f + π subroutines", disable=not proc.main)
    for step in bar:
        idx = train_idx[rng.integers(0, len(train_idx), args.batch)]
        obs, actions, prev, f_in = clip_batch(frames, clips, idx, spec, proc.device, **clip_kw)
        e, logits, prior = model(f_in, obs, prev)
        ce = F.cross_entropy(logits.reshape(-1, NUM_ACTIONS), actions.reshape(-1))
        term, stats = z_prior_term(e, prior, args)
        loss = ce + term
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        seen += obs.shape[0] * obs.shape[1]
        acc = (logits.argmax(-1) == actions).float().mean().item()
        point = {"step": step, "loss": ce.item(), "train_acc": acc, **stats}
        if proc.main and len(val_idx) and (step % args.eval_every == 0 or step == args.steps):
            te = time.perf_counter()
            ev = evaluate(f, pi, frames, clips, val_idx[:512], spec, proc.device, args.seed, **clip_kw)
            point["val_acc"] = ev["action_accuracy"]
            point["val_z_entropy"] = ev["z_entropy"]
            eval_s += time.perf_counter() - te
        curve.append(point)
        bar.set_postfix(ce=f"{point['loss']:.3f}", acc=f"{acc:.2f}", Hz=f"{point['batch_z_entropy']:.2f}")
    elapsed = time.perf_counter() - t0 - eval_s
    f_net, pi_net = f, pi
    label_counts = np.bincount(labels.ravel(), minlength=NUM_ACTIONS)
    result = {
        "stage": "subroutines",
        "args": asdict(args),
        "spec": spec.to_dict(),
        "clips_train": int(len(train_idx)),
        "clips_val": int(len(val_idx)),
        "pseudo_label_fractions": (label_counts / max(label_counts.sum(), 1)).tolist(),
        "seconds": elapsed,
        "frames_per_s": seen * proc.world / elapsed,
        "world": proc.world,
    }
    if proc.main:
        if len(val_idx):
            result["val"] = evaluate(f_net, pi_net, frames, clips, val_idx, spec, proc.device, args.seed,
                                     progress="π on held-out walks", **clip_kw)
        result["train_z"] = evaluate_usage(f_net, clips, train_idx, spec, proc.device, probs)
        producer = (f"train_subroutines seed={args.seed} steps={args.steps} K={args.subroutines} "
                    f"T={args.clip_length} walks={walks.manifest.get('split')}:{walks.episodes}x{walks.steps}")
        save_checkpoint(args.out_f, f_net, spec, {"producer": producer, "result": result})
        save_checkpoint(args.out_pi, pi_net, spec, {"producer": producer, "result": result})
        if alpha is not None:  # the affordance stage can start from it (alpha_init=joint)
            save_checkpoint(joint_alpha_path(args), alpha, spec, {"producer": producer, "result": result})
        Path(args.out_pi).with_suffix(".json").write_text(json.dumps({**result, "curve": curve}, indent=1))
    distributed.teardown(proc)
    return {**result, "curve": curve}


def joint_alpha_path(args: SubroutineArgs) -> Path:
    return Path(args.out_alpha) if args.out_alpha else Path(args.out_pi).with_name("alpha-joint.pt")


@torch.no_grad()
def evaluate_usage(f, clips: Clips, idx: np.ndarray, spec: ModelSpec, device, probs: np.ndarray | None = None) -> dict:
    """z usage over the training clips (f only: cheap), and what z says about them."""
    q = torch.cat([F.softmax(f(encoder_input(clips, idx[i : i + 4096], probs).to(device)), 1)
                   for i in range(0, len(idx), 4096)]).cpu().numpy()
    ent, usage = usage_entropy(q.argmax(1), spec.num_subroutines)
    return {"z_entropy": ent, "z_entropy_max": math.log(spec.num_subroutines), "z_usage": usage,
            "diagnostics": clip_diagnostics(q, clips.actions[idx])}


def main(argv: list[str] | None = None) -> None:
    try:
        r = train(cliargs.parse(SubroutineArgs, argv, __doc__))
    except (DatasetError, ValueError) as e:
        sys.exit(f"error: {e}")
    if "val" in r:
        v = r["val"]
        print(f"π held-out action accuracy {v['action_accuracy']:.3f} (random z {v['action_accuracy_random_z']:.3f}), "
              f"z entropy {v['z_entropy']:.3f} / {v['z_entropy_max']:.3f} nats, usage {np.round(v['z_usage'], 3)}")
    print(f"f + π training: {r['frames_per_s']:.1f} frames/s")


if __name__ == "__main__":
    main()
