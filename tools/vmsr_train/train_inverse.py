"""Stage 1: train the inverse model ψ(o_t, o_t+1) -> a_t on random interaction (paper 3.1).

    python -m vmsr_train.train_inverse --data RUN/interact --val-data RUN/interact-val --out RUN/checkpoints/psi.pt

Cross-entropy on the robot's own executed actions (uniform over left/right/forward; ψ keeps
four logits so its output is the runtime's action space, "stay" is simply never a target).
Adam, lr 1e-3, batch 64 (paper). Samples are (episode, t) pairs drawn uniformly with a seeded
generator straight out of the memory-mapped shards.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from tqdm import tqdm

from . import cliargs, distributed
from .checkpoints import save_checkpoint
from .data import DatasetError, Dataset, EpisodeFrames, open_dataset
from .nets import NUM_ACTIONS, InverseModel, ModelSpec, channel_stats, normalise


# How far (pixels) `shift_both` moves a pair.
SHIFT_PX = 4


@dataclass
class InverseArgs:
    data: str  # interact dataset (train-inverse buildings)
    out: str  # checkpoint path (psi.pt); a curve JSON is written next to it
    val_data: str = ""  # interact dataset from the val building (for the reported accuracy)
    steps: int = 3000  # optimiser steps
    batch: int = 64
    lr: float = 1e-3
    seed: int = 0
    threads: int = 2
    eval_every: int = 250
    eval_max: int = 4000  # val samples per evaluation (all of them at the end)
    backbone: str = "small"
    feature_size: int = 128
    device: str = "auto"
    # For small recorded datasets, which ψ would otherwise learn by heart: a pair mirrored
    # left-right (a left turn becomes a right one) half the time, its colour channels permuted
    # (a few rooms' colours), half the turns played backwards (the other turn), and both
    # frames shifted a few pixels. Off for the simulator's (its buildings have palettes of
    # their own, and 30K samples).
    augment: bool = False
    # With --augment, how far both frames may move up or down (pixels, at least SHIFT_PX): the
    # videos ψ labels are filmed pitched otherwise than the robot's camera (-35° to -5°
    # against -15°), which a robot cannot record; at 60 px, 12 px is about 9° of pitch.
    pitch_shift: int = SHIFT_PX


def usable(ds: Dataset) -> np.ndarray:
    """[E, L] mask of the transitions whose label is the move the pair shows.

    A dataset whose manifest says `drop_collided` (`vmsr record interact`: a Create 2 that
    bumps backs off, so the pair shows a short move backwards under a "forward" label) leaves
    its collided steps out; simulated ones keep them (the robot stays put there)."""
    if ds.manifest.get("settings", {}).get("drop_collided"):
        return ds.concat("collided") == 0
    return np.ones((ds.episodes, ds.steps), dtype=bool)


def pair_index(ds: Dataset) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(episode, t, action) for every transition ψ trains on, episodes in manifest order."""
    actions = ds.concat("actions").astype(np.int64)  # [E, L]
    e, t = np.meshgrid(np.arange(actions.shape[0]), np.arange(ds.steps), indexing="ij")
    keep = usable(ds)
    return e[keep], t[keep], actions[keep]


def pair_batch(frames: EpisodeFrames, eps, ts, spec: ModelSpec, device) -> tuple[torch.Tensor, torch.Tensor]:
    x = normalise(torch.from_numpy(frames.batch(eps, ts, 2)), spec).to(device)  # [B, 2, 3, H, W]
    return x[:, 0], x[:, 1]


# A mirrored or reversed pair: left (1) and right (2) swap, stay and forward stay.
MIRRORED = torch.tensor([0, 2, 1, 3])


def mirror_and_recolour(a, b, y, rng):
    """Half the pairs mirrored left-right with their turn swapped; every pair's colour
    channels in a random order (the same for both frames). a, b: [B, 3, H, W]."""
    flip = torch.from_numpy(rng.random(len(y)) < 0.5).to(a.device)
    a = torch.where(flip[:, None, None, None], a.flip(-1), a)
    b = torch.where(flip[:, None, None, None], b.flip(-1), b)
    y = torch.where(flip, MIRRORED.to(y.device)[y], y)
    perm = torch.from_numpy(np.argsort(rng.random((len(y), 3)), axis=1)).to(a.device)
    index = perm[:, :, None, None].expand_as(a)
    return a.gather(1, index), b.gather(1, index), y


def reverse_turns(a, b, y, rng):
    """Half the turns played backwards: (o_t+1, o_t) is the other turn, exactly (a forward
    step backwards is no move the robot makes, so forwards stay as they are)."""
    turn = (y == 1) | (y == 2)
    rev = torch.from_numpy(rng.random(len(y)) < 0.5).to(a.device) & turn
    a2 = torch.where(rev[:, None, None, None], b, a)
    b2 = torch.where(rev[:, None, None, None], a, b)
    return a2, b2, torch.where(rev, MIRRORED.to(y.device)[y], y)


def shift_both(a, b, y, rng, up_down: int = SHIFT_PX):
    """Both frames of a pair moved by the same random offset of up to SHIFT_PX pixels across
    and `up_down` pixels up or down (edges repeated): the camera a little off its mount, or
    pitched otherwise (a small pitch change is nearly a vertical shift); the move the same."""
    n, _, h, w = a.shape
    pad = (SHIFT_PX, SHIFT_PX, up_down, up_down)
    ap = F.pad(a, pad, mode="replicate")
    bp = F.pad(b, pad, mode="replicate")
    dx = rng.integers(0, 2 * SHIFT_PX + 1, n)
    dy = rng.integers(0, 2 * up_down + 1, n)
    a = torch.stack([ap[i, :, dy[i] : dy[i] + h, dx[i] : dx[i] + w] for i in range(n)])
    b = torch.stack([bp[i, :, dy[i] : dy[i] + h, dx[i] : dx[i] + w] for i in range(n)])
    return a, b, y


def augment(a: torch.Tensor, b: torch.Tensor, y: torch.Tensor, rng,
            up_down: int = SHIFT_PX) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Every augmentation a small recording needs, in turn: mirrored and recoloured, turns
    reversed, both frames shifted (up to `up_down` pixels vertically)."""
    a, b, y = mirror_and_recolour(a, b, y, rng)
    a, b, y = reverse_turns(a, b, y, rng)
    return shift_both(a, b, y, rng, up_down)


@torch.no_grad()
def evaluate(psi, ds: Dataset, labels: np.ndarray, spec: ModelSpec, device, limit: int = 0, seed: int = 0,
             batch: int = 256, progress: str | None = None, keep: np.ndarray | None = None) -> dict:
    """Accuracy of ψ on consecutive-frame pairs of `ds` against `labels` [E, L] (robot actions),
    on the pairs `keep` [E, L] marks (all by default).

    Returns overall and per-class accuracy (left/right/forward), the confusion matrix
    (rows true, columns predicted) and the predictions.
    """
    psi.eval()
    frames = EpisodeFrames(ds)
    e, t = np.meshgrid(np.arange(labels.shape[0]), np.arange(labels.shape[1]), indexing="ij")
    keep = np.ones(labels.shape, dtype=bool) if keep is None else keep
    e, t, y = e[keep], t[keep], labels.astype(np.int64)[keep]
    if limit and len(y) > limit:
        pick = np.sort(np.random.default_rng(seed).choice(len(y), limit, replace=False))
        e, t, y = e[pick], t[pick], y[pick]
    preds = np.empty(len(y), dtype=np.int64)
    chunks = range(0, len(y), batch)
    for i in tqdm(chunks, desc=progress, leave=False, disable=progress is None):
        a, b = pair_batch(frames, e[i : i + batch], t[i : i + batch], spec, device)
        preds[i : i + batch] = psi(a, b).argmax(1).cpu().numpy()
    psi.train()
    confusion = np.zeros((NUM_ACTIONS, NUM_ACTIONS), dtype=np.int64)
    np.add.at(confusion, (y, preds), 1)
    per_class = {
        name: float(confusion[k, k] / confusion[k].sum()) if confusion[k].sum() else None
        for k, name in ((1, "left"), (2, "right"), (3, "forward"))
    }
    return {
        "n": int(len(y)),
        "accuracy": float((preds == y).mean()) if len(y) else None,
        "per_class": per_class,
        "confusion": confusion.tolist(),
    }


def train(args: InverseArgs) -> dict:
    proc = distributed.setup(args.threads, args.seed, args.device)
    ds = open_dataset(args.data, kind="interact")
    sample = np.asarray(ds.shards[0]["frames"][: min(64, ds.shards[0].episodes), ::4])
    mean, std = channel_stats(sample)
    spec = ModelSpec(image_height=ds.height, image_width=ds.width, backbone=args.backbone,
                     feature_size=args.feature_size, pixel_mean=mean, pixel_std=std)
    val = open_dataset(args.val_data, kind="interact", image_size=(ds.height, ds.width)) if args.val_data else None

    torch.manual_seed(args.seed)  # same initial weights on every rank
    psi = distributed.wrap(InverseModel(spec), proc)
    opt = torch.optim.Adam(psi.parameters(), lr=args.lr)
    eps, ts, ys = pair_index(ds)
    frames = EpisodeFrames(ds)
    rng = np.random.default_rng([args.seed, proc.rank])

    curve = []
    seen, t0, eval_s = 0, time.perf_counter(), 0.0  # eval time is left out of throughput
    bar = tqdm(range(1, args.steps + 1), desc="ψ inverse", disable=not proc.main)
    for step in bar:
        idx = rng.integers(0, len(ys), args.batch)
        a, b = pair_batch(frames, eps[idx], ts[idx], spec, proc.device)
        y = torch.from_numpy(ys[idx]).to(proc.device)
        if args.augment:
            a, b, y = augment(a, b, y, rng, max(SHIFT_PX, args.pitch_shift))
        logits = psi(a, b)
        loss = F.cross_entropy(logits, y)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        seen += args.batch
        acc = (logits.argmax(1) == y).float().mean().item()
        point = {"step": step, "loss": loss.item(), "train_acc": acc}
        if val is not None and proc.main and (step % args.eval_every == 0 or step == args.steps):
            te = time.perf_counter()
            point["val_acc"] = evaluate(distributed.unwrap(psi), val, val.concat("actions"), spec,
                                        proc.device, limit=args.eval_max, seed=args.seed)["accuracy"]
            eval_s += time.perf_counter() - te
        curve.append(point)
        bar.set_postfix(loss=f"{point['loss']:.3f}", acc=f"{acc:.2f}")
    elapsed = time.perf_counter() - t0 - eval_s
    net = distributed.unwrap(psi)
    result = {
        "stage": "inverse",
        "args": asdict(args),
        "spec": spec.to_dict(),
        "train_samples": int(len(ys)),
        "seconds": elapsed,
        "pairs_per_s": seen * proc.world / elapsed,
        "world": proc.world,
    }
    if proc.main:
        if val is not None:
            result["val"] = evaluate(net, val, val.concat("actions"), spec, proc.device, progress="ψ on val")
            clean = usable(val)
            if not clean.all():  # a recording: also the moves that did not bump, as ψ trains on
                result["val_usable"] = evaluate(net, val, val.concat("actions"), spec, proc.device, keep=clean)
        producer = (f"train_inverse seed={args.seed} steps={args.steps} batch={args.batch} "
                    f"data={ds.manifest.get('split')}:{ds.episodes}x{ds.steps}")
        save_checkpoint(args.out, net, spec, {"producer": producer, "result": result})
        out = Path(args.out)
        out.with_suffix(".json").write_text(json.dumps({**result, "curve": curve}, indent=1))
    distributed.teardown(proc)
    return {**result, "curve": curve}


def main(argv: list[str] | None = None) -> None:
    try:
        r = train(cliargs.parse(InverseArgs, argv, __doc__))
    except DatasetError as e:
        sys.exit(f"error: {e}")
    for key, what in (("val", "ψ val accuracy"), ("val_usable", "ψ val accuracy, moves that did not bump")):
        if key in r:
            print(f"{what} {r[key]['accuracy']:.3f} per class {r[key]['per_class']}")
    print(f"ψ training: {r['pairs_per_s']:.1f} pairs/s ({2 * r['pairs_per_s']:.1f} images/s)")


if __name__ == "__main__":
    main()
