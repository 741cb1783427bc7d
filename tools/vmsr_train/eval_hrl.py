"""Re-evaluate a finished goal-task run (`train_hrl`) on more or other episodes.

    python -m vmsr_train.eval_hrl --run ../runs/hrl/pointgoal-ours-0 --episodes 1000 --seed 20000

The same evaluation `train_hrl` ends with (sampling z and actions as in training), from the
run's `mu.pt` and `pi.pt` and its settings; `vmsr eval goto --seed S --episodes N` on the
run's exported models plays the same episodes in Rust.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from .checkpoints import load_checkpoint
from .nets import MetaController, SubroutinePolicy
from .train_hrl import Critic, HrlArgs, evaluate


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--run", required=True, help="a train_hrl output folder (summary.json, mu.pt, pi.pt)")
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--seed", type=int, default=10_000)
    a = p.parse_args(argv)
    run = Path(a.run)
    # runs from before clip_start_prev existed carried a_prev over into a new subroutine
    args = HrlArgs(**{"clip_start_prev": "episode", **json.loads((run / "summary.json").read_text())["args"]})
    torch.set_num_threads(args.threads)
    mu, spec, _ = load_checkpoint(run / "mu.pt", MetaController)
    pi, _, _ = load_checkpoint(run / "pi.pt", SubroutinePolicy)
    # the critic only scores states; evaluation does not use it
    print(json.dumps(evaluate(args, mu, pi, Critic(spec), spec, a.episodes, a.seed)))


if __name__ == "__main__":
    main()
