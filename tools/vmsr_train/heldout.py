"""What α knows about z on a building no stage trained on (the `val` building).

    python -m vmsr_train.heldout --walks RUN/walks-val --labels RUN/labels-val.npy \
        --f RUN/checkpoints/f.pt --alpha RUN/checkpoints/alpha.pt --out RUN/heldout.json

The walks of the held-out building are pseudo-labelled by ψ like the training walks; f names
the subroutine of each clip, and α, from the clip's first frame alone, is scored against it:
its information about z in nats with a 95 % bootstrap interval, its agreement, and the
majority-class rate. Early stopping chose α's step on held-out walks of the training
buildings, so this is the number no choice was made on.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from . import cliargs
from .checkpoints import load_checkpoint
from .data import DatasetError, EpisodeFrames, open_dataset, slice_clips
from .nets import AffordanceModel, TrajectoryEncoder
from .train_affordance import clip_targets, evaluate
from .train_subroutines import clip_diagnostics, load_labels, load_probs


@dataclass
class HeldoutArgs:
    walks: str  # walks dataset of a building no stage trained on
    labels: str  # its pseudo-labels (`vmsr label`)
    f: str
    alpha: str
    out: str
    probs: str = ""  # its ψ probabilities, when f reads them
    clip_stride: int = 3
    threads: int = 2


@torch.no_grad()
def heldout(args: HeldoutArgs) -> dict:
    torch.set_num_threads(args.threads)
    f, spec, f_info = load_checkpoint(args.f, TrajectoryEncoder)
    alpha, alpha_spec, _ = load_checkpoint(args.alpha, AffordanceModel)
    if alpha_spec != spec:
        raise DatasetError(f"{args.alpha}: trained with another spec than {args.f}")
    walks = open_dataset(args.walks, kind="walks", image_size=(spec.image_height, spec.image_width))
    labels = load_labels(args.labels, walks.episodes, walks.steps)
    f_input = f_info.get("result", {}).get("args", {}).get("f_input", "onehot")
    probs = load_probs(args.probs, walks.episodes, walks.steps) if f_input == "probs" else None
    clips = slice_clips(labels, spec.subroutine_length, args.clip_stride)
    q = clip_targets(f, clips, probs)
    ev = evaluate(alpha, EpisodeFrames(walks), clips, np.arange(len(clips.ep)), q, spec, torch.device("cpu"))
    result = {
        "building": walks.manifest.get("split"),
        "walks": walks.episodes,
        "alpha": ev,
        "clips": clip_diagnostics(q, clips.actions),
    }
    Path(args.out).write_text(json.dumps(result, indent=1))
    return result


def main(argv: list[str] | None = None) -> None:
    try:
        r = heldout(cliargs.parse(HeldoutArgs, argv, __doc__))
    except DatasetError as e:
        sys.exit(f"error: {e}")
    i = r["alpha"]["information_about_z"]
    print(f"held-out building {r['building']}: α information about z {i['nats']:.3f} nats "
          f"[{i['lo']:.3f}, {i['hi']:.3f}], agreement {r['alpha']['accuracy']:.3f} "
          f"(majority {r['alpha']['majority_baseline']:.3f})")


if __name__ == "__main__":
    main()
