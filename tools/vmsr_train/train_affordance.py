"""Stage 3: train the affordance model α(o) -> z on each clip's first frame (paper 3.3).

    python -m vmsr_train.train_affordance --walks RUN/walks --labels RUN/labels.npy \
        --f RUN/checkpoints/f.pt --out RUN/checkpoints/alpha.pt

Target: f's distribution q = softmax(f(clip)) over the K subroutines, by soft cross-entropy.
That is the expectation of the paper's cross-entropy to the sampled z, without the sampling
noise. At run time the agent samples z from α every T steps, so α learns which subroutines
the demonstrations start from views like this one.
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
from .checkpoints import load_checkpoint, save_checkpoint
from .data import DatasetError, EpisodeFrames, open_dataset, slice_clips
from .nets import NUM_ACTIONS, AffordanceModel, TrajectoryEncoder, normalise
from .train_subroutines import load_labels, split_clips, usage_entropy


@dataclass
class AffordanceArgs:
    walks: str
    labels: str
    f: str  # encoder checkpoint from train_subroutines (its spec is α's spec)
    out: str
    clip_stride: int = 5
    steps: int = 1000
    batch: int = 64
    lr: float = 1e-3
    val_fraction: float = 0.1  # must match train_subroutines so val clips stay unseen
    seed: int = 0
    threads: int = 2
    eval_every: int = 250
    device: str = "auto"


@torch.no_grad()
def clip_targets(f, actions: np.ndarray) -> np.ndarray:
    """q = softmax(f(one-hot actions)) for clips [C, T] -> f32 [C, K]."""
    onehot = F.one_hot(torch.from_numpy(actions), NUM_ACTIONS).float()
    return torch.cat([F.softmax(f(onehot[i : i + 4096]), 1) for i in range(0, len(onehot), 4096)]).numpy()


def information(log_alpha: np.ndarray, z: np.ndarray, k: int, seed: int = 0, resamples: int = 1000) -> dict:
    """α's information about f's z in nats: H of the z prior (z's frequencies) minus α's
    cross-entropy against z, a lower bound on I(z; o); with a 95 % bootstrap interval over clips."""
    def estimate(rows: np.ndarray) -> float:
        p = np.bincount(z[rows], minlength=k) / max(len(rows), 1)
        prior = -(p[p > 0] * np.log(p[p > 0])).sum()
        return float(prior + log_alpha[rows, z[rows]].mean())
    n = len(z)
    if n == 0:
        return {"nats": None, "lo": None, "hi": None, "clips": 0}
    rng = np.random.default_rng(seed)
    boot = [estimate(rng.integers(0, n, n)) for _ in range(resamples)]
    lo, hi = np.quantile(boot, [0.025, 0.975])
    return {"nats": estimate(np.arange(n)), "lo": float(lo), "hi": float(hi), "clips": int(n)}


@torch.no_grad()
def evaluate(alpha, frames, clips, idx, q, spec, device, batch: int = 256, progress: str | None = None) -> dict:
    """α's top-1 agreement with argmax q on clips `idx`, its information about that z, and how
    evenly α itself picks z."""
    alpha.eval()
    preds, log_probs = [], []
    for i in tqdm(range(0, len(idx), batch), desc=progress, leave=False, disable=progress is None):
        j = idx[i : i + batch]
        obs = normalise(torch.from_numpy(frames.batch(clips.ep[j], clips.start[j], 1)[:, 0]), spec).to(device)
        logits = alpha(obs)
        preds.append(logits.argmax(1).cpu().numpy())
        log_probs.append(F.log_softmax(logits, 1).cpu().numpy())
    alpha.train()
    pred = np.concatenate(preds) if preds else np.zeros(0, dtype=np.int64)
    target = q[idx].argmax(1)
    log_alpha = np.concatenate(log_probs) if log_probs else np.zeros((0, spec.num_subroutines))
    ent, usage = usage_entropy(pred, spec.num_subroutines)
    majority = float(np.bincount(target, minlength=spec.num_subroutines).max() / max(len(target), 1))
    return {
        "clips": int(len(idx)),
        "accuracy": float((pred == target).mean()) if len(idx) else None,
        "majority_baseline": majority,
        "alpha_z_entropy": ent,
        "alpha_z_usage": usage,
        "information_about_z": information(log_alpha, target, spec.num_subroutines),
    }


def train(args: AffordanceArgs) -> dict:
    proc = distributed.setup(args.threads, args.seed, args.device)
    f, spec, _ = load_checkpoint(args.f, TrajectoryEncoder)
    walks = open_dataset(args.walks, kind="walks", image_size=(spec.image_height, spec.image_width))
    labels = load_labels(args.labels, walks.episodes, walks.steps)
    clips = slice_clips(labels, spec.subroutine_length, args.clip_stride)
    train_idx, val_idx = split_clips(clips, walks.episodes, args.val_fraction, args.seed)
    q = clip_targets(f, clips.actions)
    frames = EpisodeFrames(walks)

    torch.manual_seed(args.seed)
    alpha = distributed.wrap(AffordanceModel(spec), proc)
    opt = torch.optim.Adam(alpha.parameters(), lr=args.lr)
    rng = np.random.default_rng([args.seed, proc.rank])
    curve = []
    seen, t0, eval_s = 0, time.perf_counter(), 0.0  # eval time is left out of throughput
    bar = tqdm(range(1, args.steps + 1), desc="α affordance", disable=not proc.main)
    for step in bar:
        j = train_idx[rng.integers(0, len(train_idx), args.batch)]
        obs = normalise(torch.from_numpy(frames.batch(clips.ep[j], clips.start[j], 1)[:, 0]), spec).to(proc.device)
        target = torch.from_numpy(q[j]).to(proc.device)
        logits = alpha(obs)
        loss = F.cross_entropy(logits, target)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        seen += len(j)
        point = {"step": step, "loss": loss.item()}
        if proc.main and len(val_idx) and (step % args.eval_every == 0 or step == args.steps):
            te = time.perf_counter()
            point["val_acc"] = evaluate(distributed.unwrap(alpha), frames, clips, val_idx, q, spec, proc.device)["accuracy"]
            eval_s += time.perf_counter() - te
        curve.append(point)
        bar.set_postfix(loss=f"{point['loss']:.3f}")
    elapsed = time.perf_counter() - t0 - eval_s
    net = distributed.unwrap(alpha)
    result = {
        "stage": "affordance",
        "args": asdict(args),
        "spec": spec.to_dict(),
        "seconds": elapsed,
        "images_per_s": seen * proc.world / elapsed,
        "world": proc.world,
    }
    if proc.main:
        if len(val_idx):
            result["val"] = evaluate(net, frames, clips, val_idx, q, spec, proc.device, progress="α on held-out walks")
        producer = f"train_affordance seed={args.seed} steps={args.steps} walks={walks.manifest.get('split')}:{walks.episodes}"
        save_checkpoint(args.out, net, spec, {"producer": producer, "result": result})
        Path(args.out).with_suffix(".json").write_text(json.dumps({**result, "curve": curve}, indent=1))
    distributed.teardown(proc)
    return {**result, "curve": curve}


def main(argv: list[str] | None = None) -> None:
    try:
        r = train(cliargs.parse(AffordanceArgs, argv, __doc__))
    except DatasetError as e:
        sys.exit(f"error: {e}")
    if "val" in r:
        v = r["val"]
        print(f"α held-out agreement with f: {v['accuracy']:.3f} (majority {v['majority_baseline']:.3f})")
    print(f"α training: {r['images_per_s']:.1f} images/s")


if __name__ == "__main__":
    main()
