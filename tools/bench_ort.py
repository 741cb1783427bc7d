"""One-thread tick benchmark under onnxruntime, on the same models as `vmsr bench tick`.

    .venv/bin/python tools/bench_ort.py [--models models] [--vmsr target/release/vmsr] [--json]

A tick is what the robot does every step: preprocess an 80x60 u8 camera frame (resize if the
model's size differs, normalise, NCHW), run the affordance model, run the subroutine policy
with h fed back. Then the executor's real schedule: α only every T steps (when a subroutine
starts), π every step, as a mean cost per step (`step_mean_ms`). onnxruntime runs with one intra-op and one inter-op thread, sequentially.
With `--vmsr`, the Rust benchmark runs first in the same invocation so both figures come from
one run on one machine, and the two are printed side by side.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import time
from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort


def metadata(path: Path) -> dict[str, str]:
    return {p.key: p.value for p in onnx.load(str(path), load_external_data=False).metadata_props}


def session(path: Path) -> ort.InferenceSession:
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    opts.inter_op_num_threads = 1
    opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    return ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])


def bench_ort(models: Path, ticks: int, warmup: int, width: int, height: int) -> dict:
    meta = metadata(models / "subroutine.onnx")
    mh, mw = int(meta["vmsr.image_height"]), int(meta["vmsr.image_width"])
    k, hd = int(meta["vmsr.num_subroutines"]), int(meta["vmsr.hidden_size"])
    mean = np.array([float(v) for v in meta["vmsr.pixel_mean"].split(",")], np.float32)
    std = np.array([float(v) for v in meta["vmsr.pixel_std"].split(",")], np.float32)
    scale = (1.0 / (255.0 * std)).reshape(3, 1, 1)
    offset = (-mean / std).reshape(3, 1, 1)
    alpha, pi = session(models / "affordance.onnx"), session(models / "subroutine.onnx")
    # The same synthetic frame as the Rust benchmark.
    x, y = np.meshgrid(np.arange(width), np.arange(height))
    frame = np.stack([(x * 3) % 256, (y * 5) % 256, (x + y) % 256], -1).astype(np.uint8)
    obs = np.empty((1, 3, mh, mw), np.float32)
    z = np.zeros((1, k), np.float32)
    prev = np.zeros((1, 4), np.float32)
    prev[0, 3] = 1.0
    h = np.zeros((1, hd), np.float32)
    if (height, width) != (mh, mw):
        from PIL import Image  # only when the frame must be resized

        def resize(f: np.ndarray) -> np.ndarray:
            return np.asarray(Image.fromarray(f).resize((mw, mh), Image.BILINEAR))
    else:

        def resize(f: np.ndarray) -> np.ndarray:
            return f

    tick_ms, pre_ms, aff_ms, sub_ms = [], [], [], []
    for i in range(warmup + ticks):
        t0 = time.perf_counter()
        f = resize(frame)
        np.multiply(f.transpose(2, 0, 1), scale, out=obs[0])
        obs[0] += offset
        t1 = time.perf_counter()
        logits = alpha.run(["subroutine_logits"], {"obs": obs})[0]
        z[:] = 0.0
        z[0, int(np.argmax(logits[0]))] = 1.0
        t2 = time.perf_counter()
        _, h = pi.run(["action_logits", "h_next"], {"obs": obs, "z": z, "prev_action": prev, "h": h})
        t3 = time.perf_counter()
        if i >= warmup:
            tick_ms.append((t3 - t0) * 1e3)
            pre_ms.append((t1 - t0) * 1e3)
            aff_ms.append((t2 - t1) * 1e3)
            sub_ms.append((t3 - t2) * 1e3)

    # The executor's schedule: α when a subroutine starts (every T steps), π every step.
    period = max(1, int(meta["vmsr.subroutine_length"]))
    step_ms = []
    h = np.zeros((1, hd), np.float32)
    for i in range(warmup + ticks):
        t0 = time.perf_counter()
        f = resize(frame)
        np.multiply(f.transpose(2, 0, 1), scale, out=obs[0])
        obs[0] += offset
        if i % period == 0:
            logits = alpha.run(["subroutine_logits"], {"obs": obs})[0]
            z[:] = 0.0
            z[0, int(np.argmax(logits[0]))] = 1.0
            h = np.zeros((1, hd), np.float32)
        _, h = pi.run(["action_logits", "h_next"], {"obs": obs, "z": z, "prev_action": prev, "h": h})
        if i >= warmup:
            step_ms.append((time.perf_counter() - t0) * 1e3)

    def pct(v: list[float], q: float) -> float:
        s = sorted(v)
        return s[round((len(s) - 1) * q)]

    return {
        "runtime": f"onnxruntime {ort.__version__}",
        "threads": 1,
        "models": str(models),
        "ticks": ticks,
        "tick_p50_ms": pct(tick_ms, 0.5),
        "tick_p99_ms": pct(tick_ms, 0.99),
        "tick_mean_ms": float(np.mean(tick_ms)),
        "preprocess_p50_ms": pct(pre_ms, 0.5),
        "affordance_p50_ms": pct(aff_ms, 0.5),
        "subroutine_p50_ms": pct(sub_ms, 0.5),
        "subroutine_length": period,
        "step_mean_ms": float(np.mean(step_ms)),
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--models", type=Path, default=Path("models"))
    p.add_argument("--ticks", type=int, default=2000)
    p.add_argument("--warmup", type=int, default=100)
    p.add_argument("--width", type=int, default=80)
    p.add_argument("--height", type=int, default=60)
    p.add_argument("--vmsr", type=Path, help="the vmsr binary: run `vmsr bench tick --json` first")
    p.add_argument("--json", action="store_true")
    a = p.parse_args()
    results = []
    if a.vmsr:
        cmd = [str(a.vmsr), "bench", "tick", "--json", "--models", str(a.models), "--ticks", str(a.ticks),
               "--warmup", str(a.warmup), "--width", str(a.width), "--height", str(a.height)]
        out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
        results.append(json.loads(out.strip().splitlines()[-1]))
    results.append(bench_ort(a.models, a.ticks, a.warmup, a.width, a.height))
    if a.json:
        print(json.dumps(results if len(results) > 1 else results[0]))
        return
    for r in results:
        print(f"{r['runtime']:>22}: tick p50 {r['tick_p50_ms']:.3f} ms  p99 {r['tick_p99_ms']:.3f} ms  "
              f"(pre {r['preprocess_p50_ms']:.3f}, α {r['affordance_p50_ms']:.3f}, π {r['subroutine_p50_ms']:.3f})")
    for r in results:
        print(f"{r['runtime']:>22}: executor's schedule (α every {r['subroutine_length']} steps) "
              f"{r['step_mean_ms']:.3f} ms a step on average")
    if len(results) == 2:
        ratio = results[0]["tick_p50_ms"] / results[1]["tick_p50_ms"]
        print(f"tract / onnxruntime tick p50 = {ratio:.2f}")
        step = results[0]["step_mean_ms"] / results[1]["step_mean_ms"]
        print(f"tract / onnxruntime mean step on the executor's schedule = {step:.2f}")


if __name__ == "__main__":
    main()
