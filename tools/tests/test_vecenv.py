"""vmsr_env, the Rust vector environment (PointGoal / AreaGoal) through its PyO3 binding.

Built by `(cd python && maturin develop --release)` (CI does it): a missing module fails here
rather than skipping, so CI cannot go green without the binding.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

import vmsr_env  # noqa: F401  (fail, don't skip, when the binding is not built)
from vmsr_env import VecEnv

N, H, W = 4, 60, 80


def test_shapes_and_dtypes():
    env = VecEnv(task="pointgoal", n=N, width=W, height=H, seed=0)
    assert env.n == N
    frames, goals, rewards, dones, infos = env.reset()
    assert frames.shape == (N, H, W, 3) and frames.dtype == np.uint8
    assert goals.shape == (N, 2) and goals.dtype == np.float32
    assert rewards.shape == (N,) and rewards.dtype == np.float32
    assert dones.shape == (N,) and dones.dtype == np.uint8
    assert infos == []
    # PointGoal starts 10-17 steps (4.0-6.8 m geodesic) away: the Euclidean view is no longer.
    assert np.all(goals[:, 0] > 0) and np.all(goals[:, 0] <= 6.9)
    assert np.all(np.abs(goals[:, 1]) <= np.pi + 1e-6)
    assert frames.std() > 10, "frames look blank"
    _, goals, *_ = VecEnv(task="areagoal", n=2).reset()
    assert np.all(goals == 0), "AreaGoal gives no goal vector"


def test_frames_change_and_arrays_are_views_not_copies():
    env = VecEnv(n=N, seed=1)
    frames, goals, rewards, dones, _ = env.reset()
    addresses = [a.ctypes.data for a in (frames, goals, rewards, dones)]
    first = frames.copy()
    for _ in range(3):
        out = env.step(np.full(N, 3, dtype=np.int64))
        assert [a.ctypes.data for a in out[:4]] == addresses
        assert out[0] is frames, "a new frames array each step"
    env.step(np.array([1, 1, 2, 2]))
    assert not np.array_equal(frames, first), "frames did not change in place"


def test_actions_accept_any_integer_array_and_lists():
    env = VecEnv(n=2)
    env.reset()
    env.step(np.array([1, 3], dtype=np.uint8))
    env.step(np.array([0, 2], dtype=np.int32))
    env.step([3, 3])


def test_random_policy_rarely_succeeds():
    env = VecEnv(task="pointgoal", n=8, seed=3)
    env.reset()
    rng = np.random.default_rng(0)
    episodes, successes = 0, 0
    while episodes < 100:
        *_, infos = env.step(rng.integers(0, 4, size=8))
        for info in infos:
            episodes += 1
            successes += info["success"]
            assert set(info) >= {"env", "success", "spl", "steps", "collisions", "geodesic_start"}
            assert 4.0 - 1e-4 <= info["geodesic_start"] <= 6.8 + 1e-4
            assert 0 <= info["spl"] <= 1
    assert successes / episodes < 0.2


def test_same_seed_same_frames():
    def run(seed):
        env = VecEnv(n=3, seed=seed, budget=20)
        frames, *_ = env.reset()
        seen = [frames.copy()]
        rewards = []
        for t in range(60):
            f, _, r, d, _ = env.step(np.array([(t + i) % 4 for i in range(3)]))
            seen.append(f.copy())
            rewards.append(r.copy())
        return np.stack(seen), np.stack(rewards)

    a, b = run(5), run(5)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    assert not np.array_equal(a[0], run(6)[0])


def test_auto_reset_reports_the_finished_episode():
    env = VecEnv(n=2, budget=3)
    env.reset()
    for t in range(3):
        _, _, _, dones, infos = env.step([1, 2])
    assert list(dones) == [1, 1]
    assert [i["env"] for i in infos] == [0, 1] and all(i["steps"] == 3 for i in infos)
    _, _, _, dones, infos = env.step([1, 2])
    assert list(dones) == [0, 0] and infos == []


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"task": "objectgoal"}, "task"),
        ({"reward": "shaped"}, "reward"),
        ({"scoring": "gym"}, "scoring"),
        ({"building": "nowhere"}, "building"),
        ({"n": 0}, "n"),
        ({"width": 0}, "width"),
        ({"height": -1}, "height"),
        ({"budget": 0}, "budget"),
        ({"seed": -1}, "seed"),
    ],
)
def test_bad_arguments_raise_value_error_naming_them(kwargs, name):
    with pytest.raises(ValueError, match=name):
        VecEnv(**kwargs)


def test_bad_actions_raise_value_error():
    env = VecEnv(n=2)
    env.reset()
    with pytest.raises(ValueError, match="actions"):
        env.step([0])
    with pytest.raises(ValueError, match="action 4"):
        env.step([0, 4])
    with pytest.raises(ValueError, match="action -1"):
        env.step([-1, 0])


def test_steps_per_second_through_the_binding():
    env = VecEnv(n=8, seed=0)
    env.reset()
    actions = np.random.default_rng(1).integers(0, 4, size=(2000, 8))
    start = time.perf_counter()
    steps = 0
    for a in actions:
        env.step(a)
        steps += 8
        if time.perf_counter() - start > 2.0:
            break
    rate = steps / (time.perf_counter() - start)
    print(f"vmsr_env.VecEnv: {rate:.0f} env steps/s (8 envs, 80x60, one thread)")
    # Loose on purpose: CI machines are shared; the Rust bench checks the real target.
    assert rate > 500
