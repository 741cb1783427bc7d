"""DIAYN (Eysenbach et al. 2018), the skills-from-diversity baseline of Table 1.

    python -m vmsr_train.train_diayn --out RUN/diayn --psi RUN/checkpoints/psi.pt

K = 4 skills learned by interaction on the `train-inverse` floors: a discriminator q(z | s)
on the frozen image features of each next frame, and the reward log q(z | s) - log p(z)
(p uniform) for PPO (`intrinsic.py`: π's architecture, ψ's frozen trunk, z drawn every 10
steps as the exploration protocol runs skills). `curves.jsonl` logs the discriminator's
accuracy on each rollout before it is fitted on it (held out: those frames are new to it).
Pick and export a checkpoint with `python -m vmsr_train.select_baseline` (on `val`).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from . import cliargs
from .intrinsic import FittedReward, IntrinsicArgs, train


class Discriminator(nn.Module):
    """q(z | s): skill logits from a frame's (frozen) features."""

    def __init__(self, feature_size: int, k: int, hidden: int = 128):
        super().__init__()
        self.net = nn.Sequential(nn.Linear(feature_size, hidden), nn.ReLU(), nn.Linear(hidden, k))

    def forward(self, feats: torch.Tensor) -> torch.Tensor:
        return self.net(feats)


class DiaynReward(FittedReward):
    """The reward model of `intrinsic.train`: log q(z | s') - log p(z), q fitted on every rollout."""

    key = "disc"

    def __init__(self, feature_size: int, k: int, lr: float = 1e-3, epochs: int = 2, batch: int = 256,
                 seed: int = 0):
        super().__init__(lambda: Discriminator(feature_size, k), lr, epochs, batch, seed)
        self.k = k

    @torch.no_grad()
    def reward(self, feats, action, next_feats, z) -> torch.Tensor:
        logq = F.log_softmax(self.module(next_feats), 1).gather(1, z[:, None]).squeeze(1)
        return logq + math.log(self.k)

    def update(self, batch: dict) -> dict:
        x, z = batch["next_feats"].flatten(0, 1), batch["z"].flatten(0, 1)
        with torch.no_grad():
            logits = self.module(x)
            held_out = {"disc_accuracy": float((logits.argmax(1) == z).float().mean()),
                        "disc_ce": float(F.cross_entropy(logits, z))}
        self.fit(len(x), lambda idx: F.cross_entropy(self.module(x[idx]), z[idx]))
        return held_out


def main(argv: list[str] | None = None) -> dict:
    args = cliargs.parse(IntrinsicArgs, argv, __doc__)
    if args.num_skills < 2:
        raise SystemExit(f"--num-skills {args.num_skills}: DIAYN needs at least 2 skills")
    return train(args, lambda features: DiaynReward(features, args.num_skills, seed=args.seed), "train_diayn")


if __name__ == "__main__":
    main()
