"""Curiosity (Pathak et al. 2017, ICM), the prediction-error baseline of Table 1.

    python -m vmsr_train.train_curiosity --out RUN/curiosity --psi RUN/checkpoints/psi.pt

A flat policy (π's architecture with K = 1: no subroutines) learned by interaction on the
`train-inverse` floors, its hidden state reset only when an episode starts. The reward is a
forward model's error in predicting the next frame's features φ(o_t+1) from φ(o_t) and the
action, in a fixed feature space: ψ's trunk, frozen (ψ has seen only interaction, as this
method must). An inverse head g(φ_t, φ_t+1) -> a_t is trained beside it, as in the original
(loss (1 - β) inverse + β forward, β = 0.2); with the features frozen it shapes nothing and
its accuracy is reported as a check that the features carry the action. Rewards reach PPO
divided by their running standard deviation (`intrinsic.py`).
Pick and export a checkpoint with `python -m vmsr_train.select_baseline` (on `val`).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from . import cliargs
from .intrinsic import FittedReward, IntrinsicArgs, train
from .nets import NUM_ACTIONS


class Icm(nn.Module):
    """Forward model f(φ_t, a_t) -> φ_t+1 and inverse head g(φ_t, φ_t+1) -> a_t."""

    def __init__(self, feature_size: int, hidden: int = 256):
        super().__init__()
        self.forward_model = nn.Sequential(nn.Linear(feature_size + NUM_ACTIONS, hidden), nn.ReLU(),
                                           nn.Linear(hidden, feature_size))
        self.inverse = nn.Sequential(nn.Linear(2 * feature_size, hidden), nn.ReLU(), nn.Linear(hidden, NUM_ACTIONS))

    def forward_error(self, feats, action, next_feats) -> torch.Tensor:
        """[n]: 0.5 · mean squared error of the predicted next features."""
        pred = self.forward_model(torch.cat([feats, F.one_hot(action, NUM_ACTIONS).float()], 1))
        return 0.5 * (pred - next_feats).pow(2).mean(1)


class CuriosityReward(FittedReward):
    """The reward model of `intrinsic.train`: the forward model's error, ICM fitted on every rollout."""

    key = "icm"

    def __init__(self, feature_size: int, beta: float = 0.2, lr: float = 1e-3, epochs: int = 2,
                 batch: int = 256, seed: int = 0):
        super().__init__(lambda: Icm(feature_size), lr, epochs, batch, seed)
        self.beta = beta

    @torch.no_grad()
    def reward(self, feats, action, next_feats, z) -> torch.Tensor:
        return self.module.forward_error(feats, action, next_feats)

    def update(self, batch: dict) -> dict:
        icm = self.module
        f, a, nf = (batch[k].flatten(0, 1) for k in ("feats", "action", "next_feats"))
        with torch.no_grad():
            held_out = {"forward_error": float(icm.forward_error(f, a, nf).mean()),
                        "inverse_accuracy": float((icm.inverse(torch.cat([f, nf], 1)).argmax(1) == a)
                                                  .float().mean())}

        def loss(idx):
            inv = F.cross_entropy(icm.inverse(torch.cat([f[idx], nf[idx]], 1)), a[idx])
            return (1 - self.beta) * inv + self.beta * icm.forward_error(f[idx], a[idx], nf[idx]).mean()

        self.fit(len(f), loss)
        return held_out


def main(argv: list[str] | None = None) -> dict:
    args = cliargs.parse(IntrinsicArgs, argv, __doc__)
    args.num_skills, args.skill_length = 1, 0  # one flat policy, h reset only at an episode's start
    return train(args, lambda features: CuriosityReward(features, seed=args.seed), "train_curiosity")


if __name__ == "__main__":
    main()
