"""The four networks of the method (paper section 3), as small PyTorch modules.

ψ  InverseModel      (o_t, o_t+1)            -> action logits [N, 4]
α  AffordanceModel   o                        -> subroutine logits [N, K]
π  SubroutinePolicy  (o_t, z, a_t-1, h_t)    -> (action logits [N, 4], h_t+1 [N, Hd])
f  TrajectoryEncoder pseudo-action sequence   -> subroutine logits [N, K] (training only)
μ  MetaController    (o, goal)                -> subroutine logits [N, K] (goal tasks, HRL)

Images enter already normalised, `(pixel/255 - mean[c]) / std[c]`, because the runtime
normalises with the mean/std written in each model's metadata (see `normalise`).

Every net is built only from ops that tract 0.23 runs fast: conv, relu, matmul, add,
sigmoid, tanh, mul, concat. The GRU step is written out by hand rather than `nn.GRUCell`
so the exported graph is exactly those ops, with h an explicit input and output.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

ACTIONS = ("stay", "left", "right", "forward")
NUM_ACTIONS = len(ACTIONS)
STAY, LEFT, RIGHT, FORWARD = range(NUM_ACTIONS)


@dataclass
class ModelSpec:
    """What every exported model must agree on (written to the ONNX metadata)."""

    image_height: int = 60
    image_width: int = 80
    num_subroutines: int = 4  # K
    hidden_size: int = 128  # Hd, the policy's GRU state
    subroutine_length: int = 10  # T, steps per subroutine (clip length)
    backbone: str = "small"  # "small" CNN (CPU, shipped) or "resnet18" (GPU, paper scale)
    feature_size: int = 128
    pixel_mean: tuple[float, float, float] = (0.5, 0.5, 0.5)
    pixel_std: tuple[float, float, float] = (0.25, 0.25, 0.25)
    extra: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {
            "image_height": self.image_height,
            "image_width": self.image_width,
            "num_subroutines": self.num_subroutines,
            "hidden_size": self.hidden_size,
            "subroutine_length": self.subroutine_length,
            "backbone": self.backbone,
            "feature_size": self.feature_size,
            "pixel_mean": list(self.pixel_mean),
            "pixel_std": list(self.pixel_std),
        }

    @classmethod
    def from_dict(cls, d: dict) -> "ModelSpec":
        return cls(
            image_height=int(d["image_height"]),
            image_width=int(d["image_width"]),
            num_subroutines=int(d["num_subroutines"]),
            hidden_size=int(d["hidden_size"]),
            subroutine_length=int(d["subroutine_length"]),
            backbone=str(d["backbone"]),
            feature_size=int(d["feature_size"]),
            pixel_mean=tuple(float(x) for x in d["pixel_mean"]),
            pixel_std=tuple(float(x) for x in d["pixel_std"]),
        )


def normalise(frames_u8: torch.Tensor, spec: ModelSpec) -> torch.Tensor:
    """u8 frames [..., H, W, 3] (dataset layout) -> normalised f32 [..., 3, H, W] (model layout)."""
    x = frames_u8.to(torch.float32).div_(255.0)
    mean = torch.tensor(spec.pixel_mean, dtype=torch.float32, device=x.device)
    std = torch.tensor(spec.pixel_std, dtype=torch.float32, device=x.device)
    x = (x - mean) / std
    return x.movedim(-1, -3).contiguous()


def channel_stats(frames_u8: np.ndarray) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Per-channel mean/std of u8 frames [..., 3] in the [0, 1] scale, for the metadata."""
    x = np.asarray(frames_u8, dtype=np.float64).reshape(-1, 3) / 255.0
    mean = x.mean(axis=0)
    std = np.maximum(x.std(axis=0), 1e-3)
    return tuple(round(float(v), 4) for v in mean), tuple(round(float(v), 4) for v in std)


# ---------------------------------------------------------------- trunks


class SmallTrunk(nn.Module):
    """Four 3x3 stride-2 convs (16-32-64-64) + ReLU, then one FC: cheap on 2 CPU cores.

    No padding: tract turns every padded conv into a separate Pad copy plus the conv, which
    made the whole tick ~1.2x slower than onnxruntime; unpadded, the two run level. Images
    under 31 px (test fixtures) keep padding 1 so four stride-2 convs still fit.
    """

    def __init__(self, in_channels: int, spec: ModelSpec):
        super().__init__()
        chans = [in_channels, 16, 32, 64, 64]
        pad = 0 if min(spec.image_height, spec.image_width) >= 31 else 1
        layers: list[nn.Module] = []
        for a, b in zip(chans[:-1], chans[1:]):
            layers += [nn.Conv2d(a, b, 3, stride=2, padding=pad), nn.ReLU()]
        self.convs = nn.Sequential(*layers)
        h, w = spec.image_height, spec.image_width
        for _ in range(4):
            h, w = (h + 2 * pad - 3) // 2 + 1, (w + 2 * pad - 3) // 2 + 1
        self.fc = nn.Linear(64 * h * w, spec.feature_size)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.relu(self.fc(self.convs(x).flatten(1)))


class _BasicBlock(nn.Module):
    def __init__(self, a: int, b: int, stride: int):
        super().__init__()
        self.conv1 = nn.Conv2d(a, b, 3, stride, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(b)
        self.conv2 = nn.Conv2d(b, b, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(b)
        self.down = None
        if stride != 1 or a != b:
            self.down = nn.Sequential(nn.Conv2d(a, b, 1, stride, bias=False), nn.BatchNorm2d(b))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = F.relu(self.bn1(self.conv1(x)))
        y = self.bn2(self.conv2(y))
        return F.relu(y + (x if self.down is None else self.down(x)))


class ResNet18Trunk(nn.Module):
    """ResNet-18 (He et al. 2016) as in the paper, for GPU users; BN folds away at export."""

    def __init__(self, in_channels: int, spec: ModelSpec):
        super().__init__()
        self.stem = nn.Sequential(
            nn.Conv2d(in_channels, 64, 7, 2, 3, bias=False),
            nn.BatchNorm2d(64),
            nn.ReLU(),
            nn.MaxPool2d(3, 2, 1),
        )
        blocks: list[nn.Module] = []
        a = 64
        for b, stride in [(64, 1), (128, 2), (256, 2), (512, 2)]:
            blocks += [_BasicBlock(a, b, stride), _BasicBlock(b, b, 1)]
            a = b
        self.blocks = nn.Sequential(*blocks)
        self.fc = nn.Linear(512, spec.feature_size)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.blocks(self.stem(x))
        return F.relu(self.fc(y.mean(dim=(2, 3))))


def make_trunk(in_channels: int, spec: ModelSpec) -> nn.Module:
    if spec.backbone == "small":
        return SmallTrunk(in_channels, spec)
    if spec.backbone == "resnet18":
        return ResNet18Trunk(in_channels, spec)
    raise ValueError(f"unknown backbone {spec.backbone!r}: expected 'small' or 'resnet18'")


# ---------------------------------------------------------------- ψ, α, π, f


class InverseModel(nn.Module):
    """ψ: which action took o_t to o_t+1. Early fusion (6 channels) so the trunk sees motion."""

    def __init__(self, spec: ModelSpec):
        super().__init__()
        self.trunk = make_trunk(6, spec)
        self.head = nn.Linear(spec.feature_size, NUM_ACTIONS)

    def forward(self, obs_t: torch.Tensor, obs_next: torch.Tensor) -> torch.Tensor:
        return self.head(self.trunk(torch.cat([obs_t, obs_next], dim=1)))


class AffordanceModel(nn.Module):
    """α: which of the K subroutines the demonstrations would start from this view."""

    def __init__(self, spec: ModelSpec):
        super().__init__()
        self.trunk = make_trunk(3, spec)
        self.head = nn.Linear(spec.feature_size, spec.num_subroutines)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.head(self.trunk(obs))


class GRUStep(nn.Module):
    """One GRU step, same equations as `nn.GRUCell`, written with plain linear ops for tract."""

    def __init__(self, input_size: int, hidden_size: int):
        super().__init__()
        self.ih = nn.Linear(input_size, 3 * hidden_size)
        self.hh = nn.Linear(hidden_size, 3 * hidden_size)
        self.hidden_size = hidden_size

    def forward(self, x: torch.Tensor, h: torch.Tensor) -> torch.Tensor:
        gi = self.ih(x)
        gh = self.hh(h)
        hs = self.hidden_size
        r = torch.sigmoid(gi[:, :hs] + gh[:, :hs])
        u = torch.sigmoid(gi[:, hs : 2 * hs] + gh[:, hs : 2 * hs])
        n = torch.tanh(gi[:, 2 * hs :] + r * gh[:, 2 * hs :])
        return (1.0 - u) * n + u * h


class SubroutinePolicy(nn.Module):
    """π: one step of subroutine z: image features ⊕ z ⊕ a_t-1 -> GRU -> action logits."""

    def __init__(self, spec: ModelSpec):
        super().__init__()
        self.trunk = make_trunk(3, spec)
        self.gru = GRUStep(spec.feature_size + spec.num_subroutines + NUM_ACTIONS, spec.hidden_size)
        self.head = nn.Linear(spec.hidden_size, NUM_ACTIONS)
        self.hidden_size = spec.hidden_size

    def forward(
        self, obs: torch.Tensor, z: torch.Tensor, prev_action: torch.Tensor, h: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        return self.step_features(self.trunk(obs), z, prev_action, h)

    def step_features(
        self, feats: torch.Tensor, z: torch.Tensor, prev_action: torch.Tensor, h: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """The step after the trunk, for callers that also use the features (RL's value head)."""
        h_next = self.gru(torch.cat([feats, z, prev_action], dim=1), h)
        return self.head(h_next), h_next

    def unroll(
        self, obs_seq: torch.Tensor, z: torch.Tensor, prev_actions: torch.Tensor
    ) -> torch.Tensor:
        """Teacher-forced rollout over a clip: obs [N,T,3,H,W], z [N,K], prev [N,T,4] -> logits [N,T,4].

        The trunk runs on all N*T frames at once (the expensive part batches well); only the
        GRU is sequential.
        """
        n, t = obs_seq.shape[:2]
        feats = self.trunk(obs_seq.flatten(0, 1)).view(n, t, -1)
        h = feats.new_zeros(n, self.hidden_size)
        out = []
        for i in range(t):
            h = self.gru(torch.cat([feats[:, i], z, prev_actions[:, i]], dim=1), h)
            out.append(self.head(h))
        return torch.stack(out, dim=1)


ENCODERS = ("positional", "pooled")


class TrajectoryEncoder(nn.Module):
    """f: 1-D convs over a clip's pseudo-action sequence [N, T, 4] (one-hot, or ψ's
    probabilities) -> K logits.

    "positional": a linear head on the flattened conv features, so the same behaviour at
    another place in the clip is another input. "pooled" (the paper's code): max over time
    after the convs, so a behaviour is recognised wherever it falls in the clip (any T works).
    f is used only in training (not exported), so max-pooling costs the runtime nothing.
    """

    def __init__(self, spec: ModelSpec, encoder: str = "positional", channels: int = 64):
        super().__init__()
        if encoder not in ENCODERS:
            raise ValueError(f"encoder {encoder!r}: expected one of {', '.join(ENCODERS)}")
        self.config = {"encoder": encoder}  # saved with the checkpoint (checkpoints.py)
        self.pooled = encoder == "pooled"
        self.convs = nn.Sequential(
            nn.Conv1d(NUM_ACTIONS, channels, 3, padding=1),
            nn.ReLU(),
            nn.Conv1d(channels, channels, 3, padding=1),
            nn.ReLU(),
        )
        self.head = nn.Linear(channels if self.pooled else channels * spec.subroutine_length, spec.num_subroutines)

    def forward(self, actions: torch.Tensor) -> torch.Tensor:
        y = self.convs(actions.transpose(1, 2))
        return self.head(y.amax(2) if self.pooled else y.flatten(1))


class MetaController(nn.Module):
    """μ: which subroutine to run next for a goal task (paper §5.2): α's trunk and head, plus
    a goal path added to α's logits.

    `goal` is the task's vector as the environment gives it, (distance m, angle rad
    counter-clockwise from the heading), zeros for AreaGoal; it is encoded inside the net
    as (d / 5, sin, cos) so the runtime passes the raw vector. The goal path's last layer
    starts at zero, so a meta-controller initialised from α starts out as α exactly.
    """

    def __init__(self, spec: ModelSpec, goal_hidden: int = 64):
        super().__init__()
        self.trunk = make_trunk(3, spec)
        self.head = nn.Linear(spec.feature_size, spec.num_subroutines)
        self.goal_in = nn.Linear(spec.feature_size + 3, goal_hidden)
        self.goal_out = nn.Linear(goal_hidden, spec.num_subroutines)
        nn.init.zeros_(self.goal_out.weight)
        nn.init.zeros_(self.goal_out.bias)

    @staticmethod
    def encode_goal(goal: torch.Tensor) -> torch.Tensor:
        d, a = goal[:, 0:1], goal[:, 1:2]
        return torch.cat([d * 0.2, torch.sin(a), torch.cos(a)], dim=1)

    def forward(self, obs: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        return self.from_features(self.trunk(obs), goal)

    def from_features(self, feats: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        """The logits from the trunk's features (RL stores features, not frames)."""
        g = F.relu(self.goal_in(torch.cat([feats, self.encode_goal(goal)], dim=1)))
        return self.head(feats) + self.goal_out(g)


def build_models(spec: ModelSpec, seed: int) -> tuple[InverseModel, AffordanceModel, SubroutinePolicy]:
    """ψ, α, π freshly initialised from `seed` (same seed, same weights)."""
    torch.manual_seed(seed)
    return InverseModel(spec), AffordanceModel(spec), SubroutinePolicy(spec)
