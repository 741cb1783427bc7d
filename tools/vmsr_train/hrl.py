"""The goal-task experiment (paper §5.2, Fig. 5): every initialisation x seed x task by
`train_hrl`, then learning curves and the sample-efficiency table.

    python -m vmsr_train.hrl --out ../runs/hrl                     # the README's numbers
    python -m vmsr_train.hrl --out ../runs/hrl --ship ../models/pointgoal

Runs whose `summary.json` exists are kept (a killed experiment resumes). Sample efficiency:
the environment steps after which a run's success rate over its last `--window` episodes
first reaches each of `--targets`; per initialisation the mean over seeds, a seed that never
gets there counting as the full budget (so the mean is a lower bound, marked "≥", and a
speed-up against it too, marked ">").
Writes `curves.png`, `table.md` and `results.json` into `--out`.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from .train_hrl import INITS

LABELS = {"ours": "subroutines + affordance (ours)", "inverse": "inverse-model features", "random": "random init",
          "diayn": "DIAYN skills", "curiosity": "curiosity policy"}


def run_dir(out: Path, task: str, init: str, seed: int) -> Path:
    return out / f"{task}-{init}-{seed}"


def launch(out: Path, task: str, init: str, seed: int, a: argparse.Namespace) -> None:
    d = run_dir(out, task, init, seed)
    if (d / "summary.json").exists():
        return
    cmd = [
        sys.executable, "-m", "vmsr_train.train_hrl", "--out", str(d), "--task", task, "--init", init,
        "--seed", str(seed), "--steps", str(a.steps), "--checkpoints", a.checkpoints, "--threads", "1",
        "--reward", a.reward, "--option-length", str(a.option_length), "--baselines", a.baselines, "--export",
    ]  # fmt: skip
    d.mkdir(parents=True, exist_ok=True)
    with open(d / "train.log", "w") as log:
        subprocess.run(cmd, check=True, stdout=log, stderr=subprocess.STDOUT, cwd=Path(__file__).resolve().parent.parent)


def load_episodes(d: Path) -> tuple[np.ndarray, np.ndarray]:
    rows = [json.loads(line) for line in (d / "episodes.jsonl").read_text().splitlines()]
    return np.array([r["env_step"] for r in rows]), np.array([r["success"] for r in rows], dtype=float)


def rolling(steps: np.ndarray, success: np.ndarray, window: int, grid: np.ndarray) -> np.ndarray:
    """Success rate over the last `window` episodes finished by each grid step; NaN until a
    whole window has finished (the first episodes to end early are the successes)."""
    csum = np.concatenate([[0.0], np.cumsum(success)])
    n_done = np.searchsorted(steps, grid, side="right")
    lo = np.maximum(n_done - window, 0)
    return np.where(n_done >= window, (csum[n_done] - csum[lo]) / window, np.nan)


def steps_to_target(steps: np.ndarray, success: np.ndarray, window: int, target: float) -> int | None:
    """First env step at which the last `window` episodes' success rate is >= target."""
    csum = np.concatenate([[0.0], np.cumsum(success)])
    for i in range(window, len(success) + 1):
        if (csum[i] - csum[i - window]) / window >= target:
            return int(steps[i - 1])
    return None


def reach_summary(reach: list[int | None], budget: int) -> dict:
    """Mean steps over seeds to a target; a seed that never got there counts as the budget,
    which makes the mean a lower bound ("≥")."""
    got = [r for r in reach if r is not None]
    mean = float(np.mean([r if r is not None else budget for r in reach]))
    if not got:
        text = f"never (0 of {len(reach)})"
    elif len(got) < len(reach):
        text = f"≥ {mean:,.0f} ({len(got)} of {len(reach)})"
    else:
        text = f"{mean:,.0f}"
    return {"steps": reach, "mean_steps": mean, "reached": len(got), "seeds": len(reach), "text": text}


def speedup(ours: dict, others: list[dict]) -> str:
    """Best alternative's mean steps / ours, ">" when that alternative's is a lower bound;
    "n/a" when ours is itself a bound (a seed of ours never got there)."""
    if ours["reached"] < ours["seeds"]:
        return "n/a"
    best = min(others, key=lambda r: r["mean_steps"])
    bound = ">" if best["reached"] < best["seeds"] else ""
    return f"{bound}{best['mean_steps'] / ours['mean_steps']:.1f}x"


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", required=True)
    p.add_argument("--tasks", default="pointgoal,areagoal")
    p.add_argument("--inits", default=",".join(INITS))
    p.add_argument("--seeds", default="0,1,2")
    p.add_argument("--steps", type=int, default=200_000)
    p.add_argument("--reward", default="dense")
    p.add_argument("--option-length", type=int, default=5)
    p.add_argument("--checkpoints", default="../runs/ship/checkpoints")
    p.add_argument("--baselines", default="../models/baselines", help="the learned baselines (--inits diayn, curiosity)")
    p.add_argument("--jobs", type=int, default=max(1, (os.cpu_count() or 1)))
    p.add_argument("--window", type=int, default=200, help="episodes in the success-rate window")
    p.add_argument("--targets", default="0.15,0.3", help="success rates that count as learnt")
    p.add_argument("--ship", help="copy pointgoal-ours-<first seed>'s models, its summary (training.json), "
                   "curves.png and table.md here")
    a = p.parse_args(argv)
    out = Path(a.out)
    tasks, inits, seeds = a.tasks.split(","), a.inits.split(","), [int(s) for s in a.seeds.split(",")]
    grid_runs = [(t, i, s) for t in tasks for i in inits for s in seeds]
    with ThreadPoolExecutor(a.jobs) as pool:
        for f in [pool.submit(launch, out, t, i, s, a) for t, i, s in grid_runs]:
            f.result()

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    targets = [float(t) for t in a.targets.split(",")]
    grid = np.linspace(0, a.steps, 101)[1:]
    results: dict = {"settings": vars(a), "tasks": {}}
    fig, axes = plt.subplots(1, len(tasks), figsize=(5.5 * len(tasks), 4), squeeze=False)
    for ax, task in zip(axes[0], tasks):
        per_init = {}
        for init in inits:
            curves, reach, finals = [], {t: [] for t in targets}, []
            for seed in seeds:
                d = run_dir(out, task, init, seed)
                st, su = load_episodes(d)
                curves.append(rolling(st, su, a.window, grid))
                for t in targets:
                    reach[t].append(steps_to_target(st, su, a.window, t))
                finals.append(json.loads((d / "summary.json").read_text())["final"]["success"])
            c = np.array(curves)
            with np.errstate(all="ignore"):
                ax.plot(grid, np.nanmean(c, 0), label=LABELS.get(init, init))
                ax.fill_between(grid, np.nanmin(c, 0), np.nanmax(c, 0), alpha=0.2)
            per_init[init] = {
                "targets": {str(t): reach_summary(reach[t], a.steps) for t in targets},
                "final_success": finals,
                "final_success_mean": float(np.mean(finals)),
            }
        for t in targets:
            ax.axhline(t, color="grey", lw=0.8, ls=":")
        ax.set_title(f"{task} ({a.reward} reward), {len(seeds)} seeds (band: min-max)")
        ax.set_xlabel("environment steps")
        ax.xaxis.set_major_formatter(matplotlib.ticker.FuncFormatter(lambda x, _: f"{x / 1000:.0f}k"))
        ax.set_ylabel(f"success rate (last {a.window} episodes)")
        ax.set_ylim(0, 1)
        ax.legend(fontsize=8)
        results["tasks"][task] = per_init
    fig.tight_layout()
    fig.savefig(out / "curves.png", dpi=120)

    head = " | ".join(f"steps to {t:.0%} success" for t in targets)
    lines = [
        f"| task ({a.reward}) | initialisation | {head} | final success |",
        "|---|---|" + "---|" * len(targets) + "---|",
    ]
    for task, per_init in results["tasks"].items():
        for init, v in per_init.items():
            cells = []
            for t in targets:
                r = v["targets"][str(t)]
                cell = r["text"]
                if init == "ours" and len(per_init) > 1:
                    r["speedup"] = speedup(r, [w["targets"][str(t)] for k, w in per_init.items() if k != "ours"])
                    cell += f" (**{r['speedup']}**)"
                cells.append(cell)
            lines.append(f"| {task} | {LABELS.get(init, init)} | " + " | ".join(cells) + f" | {v['final_success_mean']:.1%} |")
    (out / "table.md").write_text("\n".join(lines) + "\n")
    (out / "results.json").write_text(json.dumps(results, indent=2))
    print("\n".join(lines))
    if a.ship:
        src = run_dir(out, "pointgoal", "ours", seeds[0]) / "models"
        Path(a.ship).mkdir(parents=True, exist_ok=True)
        for name in ("meta.onnx", "subroutine.onnx"):
            shutil.copy2(src / name, Path(a.ship) / name)
        shutil.copy2(src.parent / "summary.json", Path(a.ship) / "training.json")
        shutil.copy2(out / "curves.png", Path(a.ship) / "curves.png")
        shutil.copy2(out / "table.md", Path(a.ship) / "table.md")
        print(f"shipped {src} -> {a.ship}")


if __name__ == "__main__":
    main()
