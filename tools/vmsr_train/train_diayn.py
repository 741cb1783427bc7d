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
from .intrinsic import IntrinsicArgs, train


class Discriminator(nn.Module):
    """q(z | s): skill logits from a frame's (frozen) features."""

    def __init__(self, feature_size: int, k: int, hidden: int = 128):
        super().__init__()
        self.net = nn.Sequential(nn.Linear(feature_size, hidden), nn.ReLU(), nn.Linear(hidden, k))

    def forward(self, feats: torch.Tensor) -> torch.Tensor:
        return self.net(feats)


class DiaynReward:
    """The reward model of `intrinsic.train`: log q(z | s') - log p(z), q fitted on every rollout."""

    def __init__(self, feature_size: int, k: int, lr: float = 1e-3, epochs: int = 2, batch: int = 256,
                 seed: int = 0):
        torch.manual_seed(seed)
        self.k, self.epochs, self.batch = k, epochs, batch
        self.disc = Discriminator(feature_size, k)
        self.opt = torch.optim.Adam(self.disc.parameters(), lr=lr)
        self.gen = torch.Generator().manual_seed(seed + 1)

    @torch.no_grad()
    def reward(self, feats, action, next_feats, z) -> torch.Tensor:
        logq = F.log_softmax(self.disc(next_feats), 1).gather(1, z[:, None]).squeeze(1)
        return logq + math.log(self.k)

    def update(self, batch: dict) -> dict:
        x, z = batch["next_feats"].flatten(0, 1), batch["z"].flatten(0, 1)
        with torch.no_grad():
            logits = self.disc(x)
            held_out = {"disc_accuracy": float((logits.argmax(1) == z).float().mean()),
                        "disc_ce": float(F.cross_entropy(logits, z))}
        for _ in range(self.epochs):
            for idx in torch.randperm(len(x), generator=self.gen).split(self.batch):
                loss = F.cross_entropy(self.disc(x[idx]), z[idx])
                self.opt.zero_grad()
                loss.backward()
                self.opt.step()
        return held_out

    def state_dict(self) -> dict:
        return {"disc": self.disc.state_dict(), "opt": self.opt.state_dict(), "gen": self.gen.get_state()}

    def load_state_dict(self, d: dict) -> None:
        self.disc.load_state_dict(d["disc"])
        self.opt.load_state_dict(d["opt"])
        self.gen.set_state(d["gen"])


def main(argv: list[str] | None = None) -> dict:
    args = cliargs.parse(IntrinsicArgs, argv, __doc__)
    if args.num_skills < 2:
        raise SystemExit(f"--num-skills {args.num_skills}: DIAYN needs at least 2 skills")
    from .checkpoints import load_checkpoint
    from .nets import InverseModel

    feature_size = load_checkpoint(args.psi, InverseModel)[1].feature_size
    return train(args, DiaynReward(feature_size, args.num_skills, seed=args.seed), "train_diayn")


if __name__ == "__main__":
    main()
