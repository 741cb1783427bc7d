"""Type stubs of the Rust extension module (python/src/lib.rs)."""

import os
from typing import Sequence

import numpy as np
import numpy.typing as npt

_Arrays = tuple[
    npt.NDArray[np.uint8],  # frames [n, H, W, 3]
    npt.NDArray[np.float32],  # goals [n, 2]: distance m, angle rad (zeros for AreaGoal)
    npt.NDArray[np.float32],  # rewards [n]
    npt.NDArray[np.uint8],  # dones [n]: terminated or truncated
    list[dict[str, object]],  # one dict per episode that ended in this step
]

class VecEnv:
    def __init__(
        self,
        task: str = "pointgoal",
        building: str = "test",
        n: int = 8,
        width: int = 80,
        height: int = 60,
        seed: int = 0,
        reward: str = "dense",
        scoring: str = "paper",
        budget: int | None = None,
        map: str | os.PathLike | None = None,
    ) -> None: ...
    @property
    def n(self) -> int: ...
    @property
    def task(self) -> str: ...
    @property
    def has_goal(self) -> bool: ...
    @property
    def scoring(self) -> str: ...
    @property
    def reward(self) -> str: ...
    @property
    def budget(self) -> int: ...
    @property
    def building(self) -> str: ...
    @property
    def frame_shape(self) -> tuple[int, int, int]: ...
    @property
    def diagonal_m(self) -> float: ...
    @property
    def seeds(self) -> list[int]: ...
    @property
    def terminated(self) -> npt.NDArray[np.bool_]: ...
    @property
    def truncated(self) -> npt.NDArray[np.bool_]: ...
    @property
    def final_frames(self) -> npt.NDArray[np.uint8]: ...
    @property
    def final_goals(self) -> npt.NDArray[np.float32]: ...
    def reset(self, seed: int | Sequence[int] | None = None, reseed: bool = True) -> _Arrays: ...
    def step(self, actions: npt.ArrayLike) -> _Arrays: ...
