"""Gymnasium 1.x environments over the Rust goal tasks (`vmsr_env.VecEnv`).

    import gymnasium as gym
    import vmsr_env.gym  # registers vmsr/PointGoal-v0, vmsr/AreaGoal-v0 and vmsr/Explore-v0

    env = gym.make("vmsr/PointGoal-v0")                    # GoalEnv, a gymnasium.Env
    envs = gym.make_vec("vmsr/PointGoal-v0", num_envs=32)  # GoalVectorEnv, a VectorEnv
    obs, infos = envs.reset(seed=0)
    obs, rewards, terminated, truncated, infos = envs.step(envs.action_space.sample())

- Observation: the camera frame, `Box(0, 255, (H, W, 3), uint8)`; for PointGoal a
  `Dict(image=that Box, goal=Box([0, -pi], [D, pi], (2,), float32))` with the goal as
  (distance m, angle rad counter-clockwise from the heading) and D the building's diagonal.
  AreaGoal (the nearest washroom) and Explore (no goal, no reward: the world of the
  skill-learning baselines) have no goal vector: their observation is the frame alone.
- `building`: a named building, or a split (`train-inverse`: its floors take turns over the
  environments); `map`: a ROS map's YAML file instead.
- Action: `Discrete(4)`: 0 stay, 1 left, 2 right, 3 forward (under `scoring="habitat"` 0 is
  STOP); `ACTIONS` names them.
- `terminated`: the task ended the episode (paper rule: the goal reached, i.e. success;
  habitat rule: STOP, at the goal or not). `truncated`: the step budget ran out first (50
  steps PointGoal, 100 AreaGoal unless `budget=`). Never both.
- Seeds: `reset(seed=s)` decides the episodes exactly (environment i of a vector env plays
  the stream of seed `s + i`, as `vmsr_env.VecEnv(seed=s)` does and as Gymnasium's
  `SyncVectorEnv` seeds its sub-environments); `reset()` without a seed starts the next
  episode of each stream. Until the first seeded reset the streams are those of the
  constructor's `seed` (`None`: from the OS's entropy).
- `GoalVectorEnv` autoresets in the same step (`metadata["autoreset_mode"]` is
  `AutoresetMode.SAME_STEP`), as the Rust vector environment does: where an episode ended,
  the returned observation is the next episode's first, and `infos["final_obs"]` (an object
  array, `None` elsewhere) and `infos["final_info"]` (a dict of arrays) hold the finished
  episode's last observation and info, with the masks `infos["_final_obs"]` and
  `infos["_final_info"]`: exactly what `SyncVectorEnv(..., autoreset_mode=SAME_STEP)` over
  `GoalEnv`s returns. The final info is `success, spl, steps, collisions, geodesic_start,
  path_length, distance_left`; other steps' and resets' infos are empty. (Gymnasium's vector
  observation wrappers want NEXT_STEP: `gym.make_vec(id, n, vectorization_mode="sync")` is a
  `SyncVectorEnv` of `GoalEnv`s with it.)
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .vmsr_env import VecEnv

__all__ = ["ACTIONS", "ENV_IDS", "GoalEnv", "GoalVectorEnv", "observation_space", "register_envs"]

#: Action names by index (the nets' logit order, `vmsr_runtime::Action`).
ACTIONS = ("stay", "left", "right", "forward")
#: Gymnasium ids by task.
ENV_IDS = {"pointgoal": "vmsr/PointGoal-v0", "areagoal": "vmsr/AreaGoal-v0", "explore": "vmsr/Explore-v0"}
#: The info of an episode's last step (`GoalEnv`), `infos["final_info"]` (`GoalVectorEnv`).
EPISODE_KEYS = ("success", "spl", "steps", "collisions", "geodesic_start", "path_length", "distance_left")


def observation_space(env: VecEnv) -> spaces.Space:
    """One environment's observation space for a `vmsr_env.VecEnv`'s task and frame size."""
    h, w, c = env.frame_shape
    image = spaces.Box(0, 255, (h, w, c), np.uint8)
    if not env.has_goal:
        return image
    goal = spaces.Box(
        low=np.array([0.0, -np.pi], np.float32),
        high=np.array([math.ceil(env.diagonal_m), np.pi], np.float32),
        dtype=np.float32,
    )
    return spaces.Dict({"image": image, "goal": goal})


def _initial_seed(seed: int | None) -> int:
    """The constructor's seed, or one from the OS's entropy (Gymnasium's unseeded start)."""
    if seed is None:
        return int(np.random.SeedSequence().entropy % (2**63))
    return seed


def _check_options(options: dict[str, Any] | None) -> None:
    if options:
        raise ValueError(f"options {sorted(options)}: no reset options are supported")


def _episode_info(finished: dict) -> dict[str, Any]:
    return {k: finished[k] for k in EPISODE_KEYS}


class GoalVectorEnv(VectorEnv):
    """`num_envs` PointGoal / AreaGoal environments in one building, stepped together in Rust.

    Autoreset: `AutoresetMode.SAME_STEP` (see the module's help). `copy=False` returns the
    observations as views of the Rust buffers, overwritten by the next `reset` / `step`
    (rewards, terminated and truncated are always fresh arrays; rewards are float32).
    The other arguments are `vmsr_env.VecEnv`'s; `vec_env` is that `VecEnv`.
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": ["rgb_array"]}

    def __init__(
        self,
        num_envs: int = 8,
        task: str = "pointgoal",
        building: str = "test",
        width: int = 80,
        height: int = 60,
        reward: str = "dense",
        scoring: str = "paper",
        budget: int | None = None,
        seed: int | None = None,
        render_mode: str | None = None,
        map: str | None = None,
        copy: bool = True,
    ):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode {render_mode!r}: expected None or 'rgb_array'")
        self.vec_env = VecEnv(task=task, building=building, n=num_envs, width=width, height=height,
                          seed=_initial_seed(seed), reward=reward, scoring=scoring, budget=budget,
                          map=map)
        self.num_envs = num_envs
        self.metadata = dict(type(self).metadata)
        self.render_mode = render_mode
        self.copy = copy
        self.single_observation_space = observation_space(self.vec_env)
        self.single_action_space = spaces.Discrete(len(ACTIONS))
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._frames: np.ndarray | None = None

    def _obs(self, frames: np.ndarray, goals: np.ndarray, copy: bool) -> Any:
        if copy:
            frames, goals = frames.copy(), goals.copy()
        return {"image": frames, "goal": goals} if self.vec_env.has_goal else frames

    def reset(
        self, *, seed: int | Sequence[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Starts an episode in every environment. `seed`: an int (env i gets `seed + i`), a
        sequence of `num_envs` ints, or None (each env's next episode)."""
        super().reset(seed=int(seed) if isinstance(seed, (int, np.integer)) else None)
        _check_options(options)
        if seed is None:
            frames, goals, *_ = self.vec_env.reset(reseed=False)
        else:
            frames, goals, *_ = self.vec_env.reset(seed=seed)
        self._frames = frames
        return self._obs(frames, goals, self.copy), {}

    def step(self, actions: Any) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        actions = np.asarray(actions)
        if actions.shape != (self.num_envs,) or not np.issubdtype(actions.dtype, np.integer):
            raise ValueError(f"actions: expected {self.num_envs} integers, got {actions.dtype} {actions.shape}")
        frames, goals, rewards, _, finished = self.vec_env.step(actions)
        infos: dict[str, Any] = {}
        if finished:
            final_frames, final_goals = self.vec_env.final_frames, self.vec_env.final_goals
            for done in finished:
                i = done["env"]
                final_obs = self._single_obs(final_frames[i], final_goals[i])
                infos = self._add_info(infos, {"final_obs": final_obs, "final_info": _episode_info(done)}, i)
        return (
            self._obs(frames, goals, self.copy),
            rewards.copy(),
            self.vec_env.terminated.copy(),
            self.vec_env.truncated.copy(),
            infos,
        )

    def _single_obs(self, frame: np.ndarray, goal: np.ndarray) -> Any:
        return {"image": frame.copy(), "goal": goal.copy()} if self.vec_env.has_goal else frame.copy()

    def render(self) -> tuple[np.ndarray, ...] | None:
        """`rgb_array`: each environment's current frame (after an autoreset, the new episode's)."""
        if self.render_mode is None or self._frames is None:
            return None
        return tuple(frame.copy() for frame in self._frames)


class GoalEnv(gymnasium.Env):
    """One PointGoal / AreaGoal environment (`task`, `building` and the rest as `vmsr_env.VecEnv`'s).

    `render_mode="rgb_array"`: `render()` is the frame last observed. Stepping an episode that
    has ended raises: call `reset()`.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        task: str = "pointgoal",
        building: str = "test",
        width: int = 80,
        height: int = 60,
        reward: str = "dense",
        scoring: str = "paper",
        budget: int | None = None,
        seed: int | None = None,
        render_mode: str | None = None,
        map: str | None = None,
    ):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode {render_mode!r}: expected None or 'rgb_array'")
        self._env = VecEnv(task=task, building=building, n=1, width=width, height=height,
                           seed=_initial_seed(seed), reward=reward, scoring=scoring, budget=budget,
                          map=map)
        self.render_mode = render_mode
        self.observation_space = observation_space(self._env)
        self.action_space = spaces.Discrete(len(ACTIONS))
        self._over = True
        # After an episode ends, the Rust environment has already started the next one of the
        # stream: an unseeded reset takes it, so one GoalEnv plays the episodes a vector env's
        # environment with the same seed plays.
        self._autoreset = False
        self._next: tuple[np.ndarray, np.ndarray] | None = None
        self._frame: np.ndarray | None = None

    @property
    def vec_env(self) -> VecEnv:
        """The one-environment `vmsr_env.VecEnv` underneath."""
        return self._env

    def _observe(self, frame: np.ndarray, goal: np.ndarray) -> Any:
        self._frame = frame.copy()
        return {"image": self._frame.copy(), "goal": goal.copy()} if self._env.has_goal else self._frame.copy()

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict]:
        super().reset(seed=seed)
        _check_options(options)
        if seed is not None:
            frames, goals, *_ = self._env.reset(seed=seed)
        elif self._autoreset:
            frames, goals = self._next  # the episode the Rust environment started at the end
        else:
            frames, goals, *_ = self._env.reset(reseed=False)
        self._over, self._autoreset = False, False
        return self._observe(frames[0], goals[0]), {}

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        if self._over:
            raise RuntimeError("step after the episode ended (or before the first reset): call reset()")
        if not self.action_space.contains(action):
            raise ValueError(f"action {action!r}: expected an integer in 0..=3 ({', '.join(ACTIONS)})")
        frames, goals, rewards, dones, finished = self._env.step(np.array([action], dtype=np.int64))
        terminated, truncated = bool(self._env.terminated[0]), bool(self._env.truncated[0])
        info: dict[str, Any] = {}
        if dones[0]:
            obs = self._observe(self._env.final_frames[0], self._env.final_goals[0])
            info = _episode_info(finished[0])
            self._over, self._autoreset = True, True
            self._next = (frames, goals)  # the Rust arrays: untouched until the next call
        else:
            obs = self._observe(frames[0], goals[0])
        return obs, float(rewards[0]), terminated, truncated, info

    def render(self) -> np.ndarray | None:
        if self.render_mode is None or self._frame is None:
            return None
        return self._frame.copy()


def register_envs() -> None:
    """Registers `vmsr/PointGoal-v0`, `vmsr/AreaGoal-v0` and `vmsr/Explore-v0` (once; importing
    this module does)."""
    for task, env_id in ENV_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(
                id=env_id,
                entry_point="vmsr_env.gym:GoalEnv",
                vector_entry_point="vmsr_env.gym:GoalVectorEnv",
                kwargs={"task": task},
            )


register_envs()
