"""vmsr's goal-task environments (PointGoal, AreaGoal) for RL in Python.

- `vmsr_env.VecEnv`: the Rust vector environment itself (zero copy, gym-like, see its help).
- `vmsr_env.gym`: Gymnasium 1.x wrappers, `GoalEnv` (a `gymnasium.Env`) and `GoalVectorEnv`
  (a `gymnasium.vector.VectorEnv`), registered as `vmsr/PointGoal-v0` and `vmsr/AreaGoal-v0`;
  it needs `gymnasium` (`pip install "gymnasium>=1.0,<2"`), this module does not.
"""

from .vmsr_env import VecEnv

__all__ = ["VecEnv"]
