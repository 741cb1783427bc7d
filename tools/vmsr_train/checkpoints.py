"""Checkpoints: a net's weights together with the ModelSpec and provenance that built it."""

from __future__ import annotations

import os
from pathlib import Path

import torch

from .nets import AffordanceModel, InverseModel, ModelSpec, SubroutinePolicy

CHECKPOINT_NAMES = {"psi": "psi.pt", "alpha": "alpha.pt", "pi": "pi.pt", "f": "f.pt"}


def save_checkpoint(path: str | os.PathLike, net: torch.nn.Module, spec: ModelSpec, info: dict) -> None:
    """Write atomically (temp name + rename) so a killed run never leaves half a file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    state = {k: v.detach().cpu() for k, v in net.state_dict().items()}
    # config: the constructor's options beyond the spec (e.g. f's encoder), so loading rebuilds the same net
    torch.save({"state_dict": state, "spec": spec.to_dict(), "config": getattr(net, "config", {}), "info": info}, tmp)
    os.replace(tmp, path)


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
