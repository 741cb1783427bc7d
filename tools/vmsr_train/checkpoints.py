"""Checkpoints: a net's weights together with the ModelSpec and provenance that built it.

    python -m vmsr_train.checkpoints --from-onnx ../models --out ../runs/ship/checkpoints

rebuilds psi.pt, alpha.pt and pi.pt from exported models (the shipped `models/`, or any
folder the runtime runs): the ONNX initialisers are the nets' state dicts under the same
names, the spec is the models' metadata, and each rebuilt net is checked against onnxruntime
on random inputs before it is written. The goal-task trainer (`train_hrl --checkpoints`) then
starts from exactly the models the robot ships, where the training run's own folder is gone.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import torch

from .nets import AffordanceModel, InverseModel, ModelSpec, SubroutinePolicy

CHECKPOINT_NAMES = {"psi": "psi.pt", "alpha": "alpha.pt", "pi": "pi.pt", "f": "f.pt"}
# Each checkpoint's contract role (export.FILE_NAMES names its file) and net.
ROLES = {
    "psi": ("inverse", InverseModel),
    "alpha": ("affordance", AffordanceModel),
    "pi": ("subroutine", SubroutinePolicy),
}


def save_atomically(obj, path: str | os.PathLike) -> None:
    """`torch.save` to a temp name, then rename: a killed run never leaves half a file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)


def save_checkpoint(path: str | os.PathLike, net: torch.nn.Module, spec: ModelSpec, info: dict) -> None:
    """A net's weights with its spec and provenance, written atomically."""
    state = {k: v.detach().cpu() for k, v in net.state_dict().items()}
    # config: the constructor's options beyond the spec (e.g. f's encoder), so loading rebuilds the same net
    save_atomically({"state_dict": state, "spec": spec.to_dict(), "config": getattr(net, "config", {}), "info": info},
                    path)


def load_checkpoint(path: str | os.PathLike, cls: type[torch.nn.Module]) -> tuple[torch.nn.Module, ModelSpec, dict]:
    blob = torch.load(Path(path), map_location="cpu", weights_only=True)
    spec = ModelSpec.from_dict(blob["spec"])
    net = cls(spec, **blob.get("config", {}))
    net.load_state_dict(blob["state_dict"])
    return net.eval(), spec, blob.get("info", {})


def load_trained(folder: str | os.PathLike):
    """ψ, α, π from a run's checkpoint folder, their shared spec and a producer line."""
    folder = Path(folder)
    psi, spec_psi, info_psi = load_checkpoint(folder / CHECKPOINT_NAMES["psi"], InverseModel)
    alpha, spec_alpha, info_alpha = load_checkpoint(folder / CHECKPOINT_NAMES["alpha"], AffordanceModel)
    pi, spec_pi, info_pi = load_checkpoint(folder / CHECKPOINT_NAMES["pi"], SubroutinePolicy)
    if spec_alpha != spec_pi:
        raise ValueError(f"{folder}: alpha.pt and pi.pt were trained with different specs")
    producer = "; ".join(str(i.get("producer", "")) for i in (info_psi, info_pi, info_alpha) if i.get("producer"))
    # ψ shares image size and normalisation with the others by construction (pipeline.py).
    return psi, alpha, pi, spec_pi, producer


def _image(meta: dict[str, str]) -> tuple[int, int, tuple[float, ...], tuple[float, ...]]:
    """Image height, width, pixel mean and std from a model's metadata."""
    floats = lambda key: tuple(float(x) for x in meta[key].split(","))  # noqa: E731
    return (int(meta["vmsr.image_height"]), int(meta["vmsr.image_width"]),
            floats("vmsr.pixel_mean"), floats("vmsr.pixel_std"))


def _spec_from_onnx(meta: dict[str, str], state: dict[str, torch.Tensor]) -> ModelSpec:
    h, w, mean, std = _image(meta)
    return ModelSpec(
        image_height=h,
        image_width=w,
        num_subroutines=int(meta["vmsr.num_subroutines"]),
        hidden_size=int(meta.get("vmsr.hidden_size", ModelSpec.hidden_size)),
        subroutine_length=int(meta["vmsr.subroutine_length"]),
        backbone="small" if any(n.startswith("trunk.convs.") for n in state) else "resnet18",
        feature_size=int(state["trunk.fc.weight"].shape[0]) if "trunk.fc.weight" in state else ModelSpec.feature_size,
        pixel_mean=mean,
        pixel_std=std,
    )


def net_from_onnx(path: Path, cls: type[torch.nn.Module], spec: ModelSpec | None = None):
    """(net, spec, metadata) of an exported model: its initialisers loaded by name, strictly
    (a missing weight is an error, naming it). `spec`: the one the set shares (ψ's metadata
    has no K or T), checked against this model's image size and normalisation."""
    import onnx
    from onnx import numpy_helper

    from .export import read_metadata

    meta = read_metadata(path)
    state = {t.name: torch.from_numpy(numpy_helper.to_array(t).copy()) for t in onnx.load(str(path)).graph.initializer}
    if spec is None:
        spec = _spec_from_onnx(meta, state)
    own = _image(meta)
    for key, value in zip(("image_height", "image_width", "pixel_mean", "pixel_std"), own):
        if value != getattr(spec, key):
            raise SystemExit(f"{path}: {key} {value}, the set's is {getattr(spec, key)}")
    net = cls(spec)
    wanted = net.state_dict()
    missing = sorted(set(wanted) - set(state))
    if missing:
        raise SystemExit(f"{path}: no initialiser for {', '.join(missing)}: not a model of this tools/ version")
    net.load_state_dict({k: state[k] for k in wanted}, strict=True)
    return net.eval(), spec, meta


def checkpoints_from_onnx(models: Path, out: Path) -> dict[str, float]:
    """psi.pt, alpha.pt, pi.pt in `out` from `models`/{inverse,affordance,subroutine}.onnx;
    returns each net's largest difference from onnxruntime (export.parity_error; refused above
    1e-4)."""
    from .export import FILE_NAMES, parity_error

    _, pi_spec, _ = net_from_onnx(models / FILE_NAMES["subroutine"], SubroutinePolicy)
    diffs = {}
    for name, (role, cls) in ROLES.items():
        path = models / FILE_NAMES[role]
        net, spec, meta = net_from_onnx(path, cls, pi_spec)
        diff = parity_error(net, role, spec, path)
        if diff > 1e-4:
            raise SystemExit(f"{path}: rebuilt net differs from onnxruntime by {diff:.2e}")
        producer = f"{meta.get('vmsr.producer', path)} | rebuilt from {path}"
        save_checkpoint(out / CHECKPOINT_NAMES[name], net, spec, {"producer": producer})
        diffs[name] = diff
    return diffs


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--from-onnx", type=Path, required=True, help="folder of inverse/affordance/subroutine.onnx")
    p.add_argument("--out", type=Path, required=True, help="checkpoint folder to write")
    a = p.parse_args(argv)
    from .export import FILE_NAMES

    for role, diff in checkpoints_from_onnx(a.from_onnx, a.out).items():
        onnx_file = a.from_onnx / FILE_NAMES[ROLES[role][0]]
        print(f"{a.out / CHECKPOINT_NAMES[role]}: matches {onnx_file} within {diff:.1e}")


if __name__ == "__main__":
    main()
