"""Export ψ, α, π to self-describing ONNX files (the model contract) and check them.

    python -m vmsr_train.export --fresh --out DIR [--seed 0] [--height 60 --width 80]
    python -m vmsr_train.export --checkpoints RUN/checkpoints --out DIR
    python -m vmsr_train.export --policy RUN/diayn/checkpoints/policy-N.pt --out DIR   # subroutine.onnx alone
    python -m vmsr_train.export --annotate DIR --interaction-samples N --video-frames N  # counts only

Contract (docs/model-contract.md): one file per role, NCHW f32 tensors with a dynamic
batch axis N, and `metadata_props` naming the role, image size, pixel normalisation, action
names, K, Hd and T. Each file is checked against the PyTorch module on random inputs with
onnxruntime before it is moved into place, so a file in the output folder is always a good one.

The TorchScript exporter (`dynamo=False`, opset 17) is used: it emits plain Conv/Relu/Gemm/
Sigmoid/Tanh graphs that tract 0.23 loads and optimises without surprises.
"""

from __future__ import annotations

import argparse
import os
import warnings
from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort
import torch

from .nets import (
    ACTIONS,
    NUM_ACTIONS,
    AffordanceModel,
    InverseModel,
    MetaController,
    ModelSpec,
    SubroutinePolicy,
    build_models,
)

CONTRACT_VERSION = "1"
OPSET = 17
FILE_NAMES = {
    "inverse": "inverse.onnx",
    "affordance": "affordance.onnx",
    "subroutine": "subroutine.onnx",
    "meta": "meta.onnx",
}
TASKS = ("pointgoal", "areagoal")


class ExportMismatch(RuntimeError):
    """onnxruntime and PyTorch disagree on an exported file: the file is not shipped."""


def contract_metadata(
    role: str, spec: ModelSpec, producer: str | None, task: str | None = None, samples: dict | None = None
) -> dict[str, str]:
    """The `vmsr.*` metadata_props for a role (all values strings, as the contract says).

    For `meta`, T (`vmsr.subroutine_length`) is the number of steps each chosen subroutine
    runs before μ chooses again, and `vmsr.task` the task it was trained for. `samples`
    ({"interaction": n, "video_frames": n}, either optional) says what the method learned
    from, as Table 1 counts it.
    """
    meta = {
        "vmsr.role": role,
        "vmsr.contract": CONTRACT_VERSION,
        "vmsr.image_height": str(spec.image_height),
        "vmsr.image_width": str(spec.image_width),
        "vmsr.pixel_mean": ",".join(f"{v:g}" for v in spec.pixel_mean),
        "vmsr.pixel_std": ",".join(f"{v:g}" for v in spec.pixel_std),
        "vmsr.actions": ",".join(ACTIONS),
    }
    if role in ("affordance", "subroutine", "meta"):
        meta["vmsr.num_subroutines"] = str(spec.num_subroutines)
        meta["vmsr.subroutine_length"] = str(spec.subroutine_length)
    if role == "subroutine":
        meta["vmsr.hidden_size"] = str(spec.hidden_size)
    if role == "meta":
        if task not in TASKS:
            raise ValueError(f"meta needs a task, one of {TASKS}; got {task!r}")
        meta["vmsr.task"] = task
    if producer:
        meta["vmsr.producer"] = producer
    return {**meta, **sample_metadata(samples)}


def sample_metadata(samples: dict | None) -> dict[str, str]:
    """`vmsr.interaction_samples` / `vmsr.video_frames` for the counts given in `samples`
    ({"interaction": n, "video_frames": n}, either optional)."""
    keys = (("interaction", "vmsr.interaction_samples"), ("video_frames", "vmsr.video_frames"))
    return {name: str(int(samples[key])) for key, name in keys if (samples or {}).get(key) is not None}


def example_inputs(role: str, spec: ModelSpec, n: int, seed: int) -> dict[str, np.ndarray]:
    """Random contract-shaped inputs: normalised-range images, valid one-hots, small h."""
    rng = np.random.default_rng(seed)
    h, w = spec.image_height, spec.image_width

    def image() -> np.ndarray:
        return rng.normal(0.0, 1.0, size=(n, 3, h, w)).astype(np.float32)

    def onehot(k: int) -> np.ndarray:
        return np.eye(k, dtype=np.float32)[rng.integers(0, k, size=n)]

    if role == "inverse":
        return {"obs_t": image(), "obs_next": image()}
    if role == "affordance":
        return {"obs": image()}
    if role == "meta":
        goal = np.stack([rng.uniform(0.0, 8.0, size=n), rng.uniform(-np.pi, np.pi, size=n)], axis=1)
        return {"obs": image(), "goal": goal.astype(np.float32)}
    if role == "subroutine":
        return {
            "obs": image(),
            "z": onehot(spec.num_subroutines),
            "prev_action": onehot(NUM_ACTIONS),
            "h": rng.uniform(-1.0, 1.0, size=(n, spec.hidden_size)).astype(np.float32),
        }
    raise ValueError(f"unknown role {role!r}")


OUTPUT_NAMES = {
    "inverse": ["action_logits"],
    "affordance": ["subroutine_logits"],
    "subroutine": ["action_logits", "h_next"],
    "meta": ["subroutine_logits"],
}


def export_role(
    module: torch.nn.Module,
    role: str,
    spec: ModelSpec,
    path: str | os.PathLike,
    producer: str | None = None,
    atol: float = 1e-4,
    task: str | None = None,
    samples: dict | None = None,
) -> float:
    """Export one net to `path`, write its metadata, check it; returns the max |ort - torch|."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    module = module.eval().to("cpu")
    inputs = example_inputs(role, spec, n=2, seed=0)
    names = list(inputs)
    outputs = OUTPUT_NAMES[role]
    dynamic = {name: {0: "N"} for name in names + outputs}
    args = tuple(torch.from_numpy(v) for v in inputs.values())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the TorchScript exporter's deprecation notice
        torch.onnx.export(
            module,
            args,
            str(tmp),
            input_names=names,
            output_names=outputs,
            dynamic_axes=dynamic,
            opset_version=OPSET,
            do_constant_folding=True,
            dynamo=False,
        )
    model = onnx.load(str(tmp))
    set_metadata(model, contract_metadata(role, spec, producer, task, samples).items())
    model.producer_name = "vmsr_train"
    onnx.checker.check_model(model)
    onnx.save(model, str(tmp))
    err = parity_error(module, role, spec, tmp)
    if not err <= atol:
        tmp.unlink(missing_ok=True)
        raise ExportMismatch(f"{path}: onnxruntime differs from PyTorch by {err:g} (> {atol:g})")
    os.replace(tmp, path)
    return err


def parity_error(module: torch.nn.Module, role: str, spec: ModelSpec, path: str | os.PathLike) -> float:
    """Max abs difference between onnxruntime and PyTorch over batches of 1 and 5 (N dynamic)."""
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    worst = 0.0
    for n, seed in ((1, 1), (5, 2)):
        inputs = example_inputs(role, spec, n=n, seed=seed)
        got = session.run(OUTPUT_NAMES[role], inputs)
        with torch.no_grad():
            want = module(*(torch.from_numpy(v) for v in inputs.values()))
        if isinstance(want, torch.Tensor):
            want = (want,)
        for g, w in zip(got, want):
            if g.shape != tuple(w.shape):
                raise ExportMismatch(f"{path}: output shape {g.shape}, PyTorch gives {tuple(w.shape)}")
            worst = max(worst, float(np.max(np.abs(g - w.numpy()))))
    return worst


def export_all(
    psi: InverseModel,
    alpha: AffordanceModel,
    pi: SubroutinePolicy,
    spec: ModelSpec,
    out_dir: str | os.PathLike,
    producer: str | None = None,
    samples: dict | None = None,
) -> dict[str, float]:
    """Write inverse.onnx, affordance.onnx, subroutine.onnx to `out_dir`; returns parity errors."""
    out_dir = Path(out_dir)
    return {
        role: export_role(net, role, spec, out_dir / FILE_NAMES[role], producer, samples=samples)
        for role, net in (("inverse", psi), ("affordance", alpha), ("subroutine", pi))
    }


def export_fresh(
    out_dir: str | os.PathLike, spec: ModelSpec | None = None, seed: int = 0, meta: bool = False
) -> dict[str, float]:
    """Untrained but contract-complete models (for runtime tests and fixtures); with `meta`,
    also a PointGoal meta-controller whose goal path is random too (not zero), so a test can
    see the goal change its choice."""
    spec = spec or ModelSpec()
    psi, alpha, pi = build_models(spec, seed)
    producer = f"vmsr_train.export fresh seed={seed}"
    errs = export_all(psi, alpha, pi, spec, out_dir, producer=producer)
    if meta:
        torch.manual_seed(seed + 1)
        mu = MetaController(spec)
        torch.nn.init.normal_(mu.goal_out.weight, std=0.5)
        path = Path(out_dir) / FILE_NAMES["meta"]
        errs["meta"] = export_role(mu, "meta", spec, path, producer, task="pointgoal")
    return errs


def set_metadata(model, items) -> None:
    """Replace a model's `metadata_props` with the (key, value) pairs of `items`."""
    del model.metadata_props[:]
    for key, value in items:
        entry = model.metadata_props.add()
        entry.key, entry.value = key, value


def annotate(folder: str | os.PathLike, samples: dict) -> list[Path]:
    """Write the training-sample counts given (`interaction`, `video_frames`) into the models of
    `folder` (models made before the counts were recorded): only those metadata keys change,
    each file replaced atomically."""
    done = []
    counts = sample_metadata(samples)
    for name in ("inverse.onnx", "affordance.onnx", "subroutine.onnx"):
        path = Path(folder) / name
        if not path.is_file():
            continue
        model = onnx.load(str(path))
        keep = [(p.key, p.value) for p in model.metadata_props if p.key not in counts]
        set_metadata(model, keep + list(counts.items()))
        onnx.checker.check_model(model)
        tmp = path.with_name(path.name + ".tmp")
        onnx.save(model, str(tmp))
        os.replace(tmp, path)
        done.append(path)
    if not done:
        raise SystemExit(f"--annotate {folder}: no inverse/affordance/subroutine.onnx there")
    return done


def read_metadata(path: str | os.PathLike) -> dict[str, str]:
    return {p.key: p.value for p in onnx.load(str(path), load_external_data=False).metadata_props}


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", help="folder for the three .onnx files (all but --annotate)")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--fresh", action="store_true", help="export freshly initialised nets")
    src.add_argument("--checkpoints", help="folder with psi.pt, alpha.pt, pi.pt from training")
    src.add_argument("--annotate", help="a model folder: write --interaction-samples/--video-frames into its "
                     "files' metadata, nothing else")
    src.add_argument("--policy", help="a learned baseline's policy checkpoint (train_diayn, train_curiosity): "
                     "subroutine.onnx alone, its interaction samples from the checkpoint")
    p.add_argument("--interaction-samples", type=int, help="with --checkpoints or --annotate: ψ's interaction samples")
    p.add_argument("--video-frames", type=int, help="with --checkpoints or --annotate: the video frames f, π and α "
                   "learned from")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--height", type=int, default=60)
    p.add_argument("--width", type=int, default=80)
    p.add_argument("--subroutines", type=int, default=4)
    p.add_argument("--hidden", type=int, default=128)
    p.add_argument("--backbone", default="small", choices=["small", "resnet18"])
    p.add_argument("--meta", action="store_true", help="with --fresh, also write a PointGoal meta.onnx")
    a = p.parse_args(argv)
    if a.annotate:
        for path in annotate(a.annotate, {"interaction": a.interaction_samples, "video_frames": a.video_frames}):
            meta = read_metadata(path)
            print(f"{path}: {meta.get('vmsr.interaction_samples')} interaction samples, "
                  f"{meta.get('vmsr.video_frames')} video frames")
        return
    if not a.out:
        p.error("--out is required (but with --annotate)")
    if a.fresh:
        spec = ModelSpec(
            image_height=a.height,
            image_width=a.width,
            num_subroutines=a.subroutines,
            hidden_size=a.hidden,
            backbone=a.backbone,
        )
        errs = export_fresh(a.out, spec, a.seed, meta=a.meta)
    elif a.policy:
        from .checkpoints import load_checkpoint

        pi, spec, info = load_checkpoint(a.policy, SubroutinePolicy)
        samples = {"interaction": info["env_steps"], "video_frames": 0}
        path = Path(a.out) / FILE_NAMES["subroutine"]
        errs = {"subroutine": export_role(pi, "subroutine", spec, path, info.get("producer"), samples=samples)}
    else:
        from .checkpoints import load_trained

        psi, alpha, pi, spec, producer = load_trained(a.checkpoints)
        samples = {"interaction": a.interaction_samples, "video_frames": a.video_frames}
        errs = export_all(psi, alpha, pi, spec, a.out, producer, samples)
    for role, err in errs.items():
        print(f"{Path(a.out) / FILE_NAMES[role]}: onnxruntime parity max|diff| = {err:.2e}")


if __name__ == "__main__":
    main()
