"""Pick a learned baseline's checkpoint on the `val` building and export it (never on `test`).

    python -m vmsr_train.select_baseline --run RUN/diayn --method diayn --out ../models/baselines/diayn

Every `checkpoints/policy-<steps>.pt` of a `train_diayn` / `train_curiosity` run is exported
and run by `vmsr eval explore --building val --methods METHOD` (paper-code protocol, `--starts`
x `--rollouts`); the checkpoint with the lowest ADT there is exported to `--out` as
`subroutine.onnx`, and `selection.json` beside it lists every checkpoint's figures.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
from pathlib import Path

from .export import main as export_main

ROOT = Path(__file__).resolve().parents[2]


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--run", required=True, help="the training run's folder")
    p.add_argument("--method", required=True, choices=["diayn", "curiosity"])
    p.add_argument("--out", required=True, help="folder for the chosen subroutine.onnx and selection.json")
    p.add_argument("--vmsr", default=str(ROOT / "target" / "release" / "vmsr"))
    p.add_argument("--building", default="val")
    p.add_argument("--starts", type=int, default=20)
    p.add_argument("--rollouts", type=int, default=5)
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args(argv)
    run = Path(a.run)
    checkpoints = sorted(run.glob("checkpoints/policy-*.pt"), key=lambda c: int(c.stem.split("-")[1]))
    if not checkpoints:
        raise SystemExit(f"{run}: no checkpoints/policy-*.pt (train it first)")
    rows = []
    for ckpt in checkpoints:
        folder = run / "selection" / ckpt.stem
        export_main(["--policy", str(ckpt), "--out", str(folder / "models" / a.method)])
        result = folder / "results.json"
        if not result.exists():
            subprocess.run([a.vmsr, "eval", "explore", "--building", a.building, "--methods", a.method,
                            "--baselines", str(folder / "models"), "--starts", str(a.starts), "--rollouts", str(a.rollouts),
                            "--seed", str(a.seed), "--out", str(folder / "eval"), "--json", str(result)],
                           check=True, cwd=ROOT, stdout=subprocess.DEVNULL)
        row = json.loads(result.read_text())["table"][0]
        rows.append({"checkpoint": ckpt.name, "env_steps": int(ckpt.stem.split("-")[1]),
                     "adt_m": row["adt_m"]["mean"], "max_distance_m": row["max_distance_m"]["mean"],
                     "collision_rate_pct": row["collision_rate_pct"]["mean"]})
        print(f"{ckpt.name}: {a.building} ADT {rows[-1]['adt_m']:.2f} m, max {rows[-1]['max_distance_m']:.2f} m, "
              f"collisions {rows[-1]['collision_rate_pct']:.1f} %", flush=True)
    best = min(rows, key=lambda r: r["adt_m"])
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    chosen = run / "selection" / Path(best["checkpoint"]).stem / "models" / a.method / "subroutine.onnx"
    shutil.copy2(chosen, out / "subroutine.onnx")
    summary = {"rule": f"lowest ADT on {a.building} (paper-code protocol, {a.starts} starts x {a.rollouts} rollouts, "
                       f"seed {a.seed})", "chosen": best, "checkpoints": rows}
    (out / "selection.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(f"chose {best['checkpoint']} -> {out / 'subroutine.onnx'}")
    return summary


if __name__ == "__main__":
    main()
