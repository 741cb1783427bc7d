"""Stage 3: train the affordance model α(o) -> z on each clip's first frame (paper 3.3).

    python -m vmsr_train.train_affordance --walks RUN/walks --labels RUN/labels.npy \
        --f RUN/checkpoints/f.pt --out RUN/checkpoints/alpha.pt

Target: f's distribution q = softmax(f(clip)) over the K subroutines, by soft cross-entropy.
That is the expectation of the paper's cross-entropy to the sampled z, without the sampling
noise. At run time the agent samples z from α every T steps, so α learns which subroutines
the demonstrations start from views like this one.

α trains on every frame that starts a full clip (`--alpha-stride 1`), not only f + π's clip
starts; it is evaluated (and early-stopped, on soft cross-entropy) on the held-out episodes'
clips at `--clip-stride`, the same episodes train_subroutines held out (same val_fraction and
seed), so the reported numbers are on walks neither f, π nor α trained on. Its trunk starts
from π's image trunk (`--alpha-init pi_trunk`), from the α trained jointly as z's prior
(`joint`, needs train_subroutines --z-prior alpha), or from scratch.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import torch
import torch.nn.functional as F
from tqdm import tqdm

from . import cliargs, distributed
from .checkpoints import load_checkpoint, save_checkpoint
from .data import CLIP_KINDS, DatasetError, EpisodeFrames, open_dataset, slice_clips
from .nets import AffordanceModel, SubroutinePolicy, TrajectoryEncoder, normalise
from .train_subroutines import encoder_input, load_labels, load_probs, split_clips, usage_entropy


@dataclass
class AffordanceArgs:
    walks: str
    labels: str
    f: str  # encoder checkpoint from train_subroutines (its spec is α's spec)
    out: str
    pi: str = ""  # π checkpoint for alpha_init=pi_trunk (default: pi.pt next to --f)
    alpha_joint: str = ""  # α from train_subroutines --z-prior alpha (default: alpha-joint.pt next to --f)
    probs: str = ""  # ψ's softmax, if f reads it (default: the file f was trained on)
    clip_stride: int = 5  # the held-out clips α is evaluated on (train_subroutines' clips)
    alpha_stride: int = 1  # α trains on clips starting every this many frames
    alpha_init: Literal["pi_trunk", "joint", "scratch"] = "pi_trunk"
    steps: int = 1000  # at most: early stopping may end sooner
    batch: int = 64
    lr: float = 1e-3
    val_fraction: float = 0.1  # must match train_subroutines so val clips stay unseen
    seed: int = 0
    threads: int = 2
    eval_every: int = 250
    patience: int = 3  # evaluations without a lower held-out soft CE before stopping
    device: str = "auto"

    def __post_init__(self):
        cliargs.check_choices(self)


@torch.no_grad()
def clip_targets(f, clips, probs: np.ndarray | None = None) -> np.ndarray:
    """q = softmax(f(clip)) for every clip, on the input f was trained on -> f32 [C, K]."""
    idx = np.arange(len(clips.ep))
    return torch.cat([F.softmax(f(encoder_input(clips, idx[i : i + 4096], probs)), 1)
                      for i in range(0, len(idx), 4096)]).numpy()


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
    idx = np.asarray(idx, dtype=np.int64)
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
        "soft_ce": float(-(q[idx] * log_alpha).sum(1).mean()) if len(idx) else None,  # the training loss
        "accuracy": float((pred == target).mean()) if len(idx) else None,
        "majority_baseline": majority,
        "alpha_z_entropy": ent,
        "alpha_z_usage": usage,
        "information_about_z": information(log_alpha, target, spec.num_subroutines),
    }


def init_alpha(alpha: AffordanceModel, args: AffordanceArgs, spec) -> str:
    """Start α from π's image trunk (the same class, make_trunk(3, spec)), from the α trained
    jointly as z's prior, or from scratch; returns where from."""
    if args.alpha_init == "scratch":
        return "scratch"
    pi_trunk = args.alpha_init == "pi_trunk"
    path = Path(args.pi or Path(args.f).with_name("pi.pt")) if pi_trunk else \
        Path(args.alpha_joint or Path(args.f).with_name("alpha-joint.pt"))
    if not path.is_file():
        raise ValueError(f"{path}: missing, needed by alpha_init={args.alpha_init} "
                         f"(train_subroutines{'' if pi_trunk else ' --z-prior alpha'} writes it)")
    net, src_spec, _ = load_checkpoint(path, SubroutinePolicy if pi_trunk else AffordanceModel)
    if src_spec != spec:
        raise ValueError(f"{path}: trained with another spec than {args.f}")
    if pi_trunk:
        alpha.trunk.load_state_dict(net.trunk.state_dict())
    else:
        alpha.load_state_dict(net.state_dict())
    return str(path)


def train(args: AffordanceArgs) -> dict:
    proc = distributed.setup(args.threads, args.seed, args.device)
    f, spec, f_info = load_checkpoint(args.f, TrajectoryEncoder)
    f_args = f_info.get("result", {}).get("args", {})
    walks = open_dataset(args.walks, kind=CLIP_KINDS, image_size=(spec.image_height, spec.image_width))
    labels = load_labels(args.labels, walks.episodes, walks.steps)
    # f's targets must come from the input f was trained on
    probs = (load_probs(args.probs or f_args.get("probs", ""), walks.episodes, walks.steps)
             if f_args.get("f_input") == "probs" else None)
    # Train on every full clip's first frame; evaluate on f + π's clips. split_clips splits by
    # episode from (val_fraction, seed) alone, so both sets hold out the same episodes.
    clips = slice_clips(labels, spec.subroutine_length, args.alpha_stride)
    val_clips = slice_clips(labels, spec.subroutine_length, args.clip_stride)
    train_idx, _ = split_clips(clips, walks.episodes, args.val_fraction, args.seed)
    _, val_idx = split_clips(val_clips, walks.episodes, args.val_fraction, args.seed)
    q, val_q = clip_targets(f, clips, probs), clip_targets(f, val_clips, probs)
    frames = EpisodeFrames(walks)

    torch.manual_seed(args.seed)
    net = AffordanceModel(spec)
    init_from = init_alpha(net, args, spec)
    alpha = distributed.wrap(net, proc)
    opt = torch.optim.Adam(alpha.parameters(), lr=args.lr)
    rng = np.random.default_rng([args.seed, proc.rank])
    curve = []
    best = {"soft_ce": float("inf"), "step": 0, "state": None}
    bad_evals, stop, step = 0, False, 0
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
        if len(val_idx) and (step % args.eval_every == 0 or step == args.steps):
            if proc.main:  # early stopping: keep the best held-out state, stop after `patience` worse ones
                te = time.perf_counter()
                ev = evaluate(net, frames, val_clips, val_idx, val_q, spec, proc.device)
                point["val_acc"], point["val_ce"] = ev["accuracy"], ev["soft_ce"]
                if ev["soft_ce"] < best["soft_ce"]:
                    best = {"soft_ce": ev["soft_ce"], "step": step,
                            "state": {k: v.detach().clone() for k, v in net.state_dict().items()}}
                    bad_evals = 0
                else:
                    bad_evals += 1
                stop = bad_evals >= args.patience
                eval_s += time.perf_counter() - te
            stop = distributed.agree(stop, proc)  # every rank leaves the loop together
        curve.append(point)
        bar.set_postfix(loss=f"{point['loss']:.3f}")
        if stop:
            break
    elapsed = time.perf_counter() - t0 - eval_s
    if best["state"] is not None:
        net.load_state_dict(best["state"])
    result = {
        "stage": "affordance",
        "args": asdict(args),
        "spec": spec.to_dict(),
        "init_from": init_from,
        "clips_train": int(len(train_idx)),
        "clips_val": int(len(val_idx)),
        "best_step": best["step"] if best["state"] is not None else step,
        "best_val_soft_ce": best["soft_ce"] if best["state"] is not None else None,
        "stopped_step": step,
        "seconds": elapsed,
        "images_per_s": seen * proc.world / elapsed,
        "world": proc.world,
    }
    if proc.main:
        if len(val_idx):
            # Selected on these clips' soft CE (one number: the stopping step), so slightly optimistic.
            result["val"] = evaluate(net, frames, val_clips, val_idx, val_q, spec, proc.device,
                                     progress="α on held-out walks")
        producer = (f"train_affordance seed={args.seed} steps={result['best_step']}/{args.steps} "
                    f"init={args.alpha_init} walks={walks.manifest.get('split')}:{walks.episodes}")
        save_checkpoint(args.out, net, spec, {"producer": producer, "result": result})
        Path(args.out).with_suffix(".json").write_text(json.dumps({**result, "curve": curve}, indent=1))
    distributed.teardown(proc)
    return {**result, "curve": curve}


def main(argv: list[str] | None = None) -> None:
    try:
        r = train(cliargs.parse(AffordanceArgs, argv, __doc__))
    except (DatasetError, ValueError) as e:
        sys.exit(f"error: {e}")
    if "val" in r:
        v = r["val"]
        print(f"α held-out agreement with f: {v['accuracy']:.3f} (majority {v['majority_baseline']:.3f}), "
              f"best step {r['best_step']} of {r['stopped_step']} run")
    print(f"α training: {r['images_per_s']:.1f} images/s")


if __name__ == "__main__":
    main()
