"""vmsr_env.gym: the Gymnasium 1.x environments over the Rust goal tasks, and the PPO trainer on them.

Spaces; reset(seed) deciding the episodes; terminated (the task ended it: success, or habitat's
STOP) vs truncated (the step budget); the SAME_STEP autoreset with the episode's real last
observation in infos["final_obs"] (checked against environments that go on past that step),
step for step what Gymnasium's own SyncVectorEnv(autoreset_mode=SAME_STEP) makes of GoalEnvs;
check_env on the single env; registration; and the trainer: same episodes as on the legacy
binding, truncation bootstrapped only behind --bootstrap-truncation.
"""

from __future__ import annotations

import json
import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces
from gymnasium.utils.env_checker import check_env, data_equivalence
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import vmsr_env.gym as vg
from vmsr_env import VecEnv
from vmsr_env.gym import ENV_IDS, GoalEnv, GoalVectorEnv

N, H, W = 4, 60, 80


def greedy(goal: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Turn towards the goal, else forward; a random move 15 % of the time (gets round walls).
    Never `stay`, so a habitat-rule env plays the same steps without stopping."""
    angle = goal[:, 1]
    a = np.where(angle > 0.27, 1, np.where(angle < -0.27, 2, 3))
    return np.where(rng.random(len(a)) < 0.15, rng.choice([1, 2, 3], size=len(a)), a)


def test_spaces():
    env = GoalVectorEnv(num_envs=N, task="pointgoal", seed=0)
    single = env.single_observation_space
    assert isinstance(single, spaces.Dict) and set(single.spaces) == {"image", "goal"}
    image, goal = single["image"], single["goal"]
    assert image == spaces.Box(0, 255, (H, W, 3), np.uint8)
    assert goal.shape == (2,) and goal.dtype == np.float32
    assert goal.low[0] == 0 and goal.low[1] == np.float32(-np.pi) and goal.high[1] == np.float32(np.pi)
    assert goal.high[0] >= 40  # the `test` floor is 40 m across: no goal is further than its diagonal
    assert env.single_action_space == spaces.Discrete(4)
    assert vg.ACTIONS == ("stay", "left", "right", "forward")
    assert env.action_space == spaces.MultiDiscrete([4] * N)
    assert env.observation_space["image"].shape == (N, H, W, 3)
    assert env.observation_space["goal"].shape == (N, 2)
    assert env.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP
    obs, infos = env.reset(seed=0)
    assert obs in env.observation_space and infos == {}
    env.action_space.seed(0)
    for _ in range(60):  # past the 50-step budget: autoresets too
        obs, rewards, terminated, truncated, infos = env.step(env.action_space.sample())
        assert obs in env.observation_space
        assert rewards.dtype == np.float32 and terminated.dtype == truncated.dtype == np.bool_
        for i in np.flatnonzero(infos.get("_final_obs", [])):
            assert infos["final_obs"][i] in single
    area = GoalVectorEnv(num_envs=2, task="areagoal", width=32, height=24, seed=0)
    assert area.single_observation_space == spaces.Box(0, 255, (24, 32, 3), np.uint8)  # no goal vector
    obs, _ = area.reset(seed=1)
    assert obs.shape == (2, 24, 32, 3) and obs in area.observation_space
    assert GoalEnv(task="areagoal").observation_space == spaces.Box(0, 255, (H, W, 3), np.uint8)


def rollout(env, seed, steps: int, actions_seed: int = 0):
    """Observations, rewards, terminated, truncated of `steps` random steps after reset(seed)."""
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(actions_seed)
    seen = [obs]
    out = []
    for _ in range(steps):
        obs, r, te, tr, infos = env.step(rng.integers(0, 4, size=env.num_envs))
        seen.append(obs)
        out.append((r, te, tr))
    return seen, out


def test_reset_seed_decides_the_episodes():
    env = GoalVectorEnv(num_envs=3, budget=15)
    a, b = rollout(env, 5, 40), rollout(env, 5, 40)  # the same env, reset with the same seed
    assert data_equivalence(a, b, exact=True)
    assert data_equivalence(a, rollout(GoalVectorEnv(num_envs=3, budget=15, seed=99), 5, 40), exact=True)
    c = rollout(env, 6, 40)
    assert not np.array_equal(a[0][0]["image"], c[0][0]["image"])
    # env i plays seed + i: a list of seeds says the same
    obs_list, _ = env.reset(seed=[5, 6, 7])
    assert data_equivalence(obs_list, a[0][0], exact=True)
    obs_shifted, _ = env.reset(seed=[6, 7, 8])
    assert np.array_equal(obs_shifted["image"][0], obs_list["image"][1])
    # an unseeded reset starts each stream's next episode, deterministically after a seeded one
    first, _ = env.reset(seed=5)
    second, _ = env.reset()
    assert not np.array_equal(first["image"], second["image"])
    env.reset(seed=5)
    assert data_equivalence(env.reset()[0], second, exact=True)
    # the constructor's seed stands for the first reset when none is given
    assert data_equivalence(GoalVectorEnv(num_envs=3, seed=5).reset()[0], first, exact=True)
    with pytest.raises(ValueError, match="seed"):
        env.reset(seed=[1, 2])
    with pytest.raises(ValueError, match="options"):
        env.reset(options={"reset_mask": np.ones(3, bool)})


def test_same_episodes_as_the_legacy_binding():
    """GoalVectorEnv(seed=s) is vmsr_env.VecEnv(seed=s) underneath: same frames, goals and
    rewards, dones = terminated | truncated, and the same finished episodes."""
    gym_env = GoalVectorEnv(num_envs=N, seed=3, copy=True)
    legacy = VecEnv(n=N, seed=3)
    obs, _ = gym_env.reset()
    frames, goals, *_ = legacy.reset()
    assert np.array_equal(obs["image"], frames) and np.array_equal(obs["goal"], goals)
    rng = np.random.default_rng(1)
    successes = 0
    for _ in range(150):
        a = greedy(obs["goal"], rng)
        obs, rewards, terminated, truncated, infos = gym_env.step(a)
        frames, goals, r, dones, finished = legacy.step(a)
        assert np.array_equal(obs["image"], frames) and np.array_equal(obs["goal"], goals)
        assert np.array_equal(rewards, r)
        assert np.array_equal(terminated | truncated, dones.astype(bool))
        assert not (terminated & truncated).any()
        ended = np.flatnonzero(infos.get("_final_info", np.zeros(N, bool)))
        assert list(ended) == [f["env"] for f in finished]
        for f in finished:
            i = f["env"]
            assert terminated[i] == f["success"] == (not f["truncated"])
            for key in vg.EPISODE_KEYS:
                assert infos["final_info"][key][i] == f[key]
        successes += int(terminated.sum())
    assert successes > 0, "the greedy policy never reached a goal: the terminated path went unchecked"


def test_budget_truncates():
    env = GoalVectorEnv(num_envs=3, budget=3, seed=0)
    env.reset(seed=0)
    for t in range(3):
        obs, rewards, terminated, truncated, infos = env.step([1, 2, 1])  # turning in place
    assert truncated.all() and not terminated.any()
    assert list(infos["_final_info"]) == [True] * 3
    assert list(infos["final_info"]["steps"]) == [3, 3, 3] and not infos["final_info"]["success"].any()
    _, _, terminated, truncated, infos = env.step([1, 2, 1])
    assert not (terminated | truncated).any() and infos == {}


def test_success_terminates_with_the_bonus():
    env = GoalVectorEnv(num_envs=8, seed=0)
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(200):
        obs, rewards, terminated, truncated, infos = env.step(greedy(obs["goal"], rng))
        if terminated.any():
            break
    else:
        pytest.fail("no success in 200 greedy steps")
    i = int(np.flatnonzero(terminated)[0])
    assert not truncated[i]
    assert infos["final_info"]["success"][i] and infos["final_info"]["spl"][i] > 0
    assert rewards[i] > 9  # dense: progress - 0.01 + 10 on success
    assert infos["final_obs"][i]["goal"][0] <= 0.4 + 1e-5  # ended within one step of the goal


def test_habitat_stop_terminates_without_success():
    env = GoalVectorEnv(num_envs=2, scoring="habitat", seed=0)
    env.reset(seed=0)
    _, _, terminated, truncated, infos = env.step([0, 3])  # env 0 says STOP far from the goal
    assert list(terminated) == [True, False] and not truncated.any()
    assert not infos["final_info"]["success"][0] and infos["final_info"]["steps"][0] == 1


def test_final_obs_on_truncation_is_the_last_frame():
    """The episode's last observation, not the next episode's first: a twin env with a longer
    budget, same seed, same actions, shows the same observation at that step and goes on."""
    short, long = GoalVectorEnv(num_envs=N, budget=8, seed=2), GoalVectorEnv(num_envs=N, budget=20, seed=2)
    short.reset(seed=2)
    long.reset(seed=2)
    rng = np.random.default_rng(3)
    for _ in range(8):
        a = rng.integers(1, 4, size=N)
        obs_s, _, _, truncated, infos = short.step(a)
        obs_l, _, _, trunc_long, _ = long.step(a)
    assert truncated.all() and not trunc_long.any()
    for i in range(N):
        assert data_equivalence(infos["final_obs"][i], {k: v[i] for k, v in obs_l.items()}, exact=True)
        assert not np.array_equal(obs_s["image"][i], obs_l["image"][i])  # reset at once: a new episode
    # ...which is the next episode of that env's stream: what an unseeded reset starts
    fresh = GoalVectorEnv(num_envs=N, seed=2)
    fresh.reset(seed=2)
    assert data_equivalence(fresh.reset()[0], obs_s, exact=True)


def test_final_obs_on_success_is_the_last_frame():
    """At a success (paper rule), the final observation is the frame at the goal: an env under
    the habitat rule, which does not end there (no STOP), sees the same frame at that step."""
    paper, habitat = GoalEnv(seed=0), GoalEnv(scoring="habitat", seed=0)
    rng = np.random.default_rng(4)
    for episode in range(20):  # episodes of stream 0 until the greedy policy reaches a goal
        obs, _ = paper.reset(seed=0) if episode == 0 else paper.reset()
        habitat.reset(seed=0) if episode == 0 else habitat.reset()
        terminated = truncated = False
        while not (terminated or truncated):
            a = int(greedy(obs["goal"][None], rng)[0])
            obs, reward, terminated, truncated, info = paper.step(a)
            twin, *_ = habitat.step(a)
        if terminated:
            break
    assert terminated and not truncated and info["success"]
    assert data_equivalence(obs, twin, exact=True)
    with pytest.raises(RuntimeError, match="reset"):
        paper.step(3)


def test_same_step_autoreset_as_gymnasiums_sync_vector_env():
    """GoalVectorEnv returns, step for step, what SyncVectorEnv(autoreset_mode=SAME_STEP) makes
    of GoalEnvs with the same seeds: observations, terminated, truncated and infos, final_obs and
    final_info included (rewards: the same values, float32 here)."""
    kwargs = dict(budget=12, width=32, height=24)
    ours = GoalVectorEnv(num_envs=3, **kwargs)
    sync = SyncVectorEnv([lambda: GoalEnv(**kwargs) for _ in range(3)], autoreset_mode=AutoresetMode.SAME_STEP)
    assert data_equivalence(ours.reset(seed=11), sync.reset(seed=11), exact=True)
    rng = np.random.default_rng(5)
    ends = 0
    for _ in range(40):
        a = rng.integers(0, 4, size=3)
        o1, r1, te1, tr1, i1 = ours.step(a)
        o2, r2, te2, tr2, i2 = sync.step(a)
        assert data_equivalence((o1, te1, tr1, i1), (o2, te2, tr2, i2), exact=True)
        assert np.array_equal(r1, r2.astype(np.float32))
        ends += int((te1 | tr1).sum())
    assert ends >= 6


@pytest.mark.parametrize("env_id", sorted(ENV_IDS.values()))
def test_check_env_passes_without_warnings(env_id):
    for render_mode in (None, "rgb_array"):
        env = gym.make(env_id, width=32, height=24, render_mode=render_mode)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            check_env(env.unwrapped)
        assert [str(w.message) for w in caught] == []


def test_registration_and_make_vec():
    env = gym.make("vmsr/PointGoal-v0", budget=5)
    assert isinstance(env.unwrapped, GoalEnv) and env.spec.id == "vmsr/PointGoal-v0"
    obs, _ = env.reset(seed=0)
    for _ in range(5):
        obs, _, terminated, truncated, info = env.step(1)
    assert truncated and not terminated and info["steps"] == 5
    envs = gym.make_vec("vmsr/AreaGoal-v0", num_envs=2, width=32, height=24)
    assert isinstance(envs, GoalVectorEnv) and envs.vec_env.task == "areagoal"
    assert envs.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP
    frames, _ = envs.reset(seed=0)
    assert frames.shape == (2, 24, 32, 3)
    vg.register_envs()  # again: no "overriding" warning, nothing changes
    rendered = GoalEnv(render_mode="rgb_array")
    obs, _ = rendered.reset(seed=1)
    assert np.array_equal(rendered.render(), obs["image"])


def test_gymnasium_wrappers_and_next_step_vectorisation():
    """RecordEpisodeStatistics reads SAME_STEP episodes; observation wrappers need NEXT_STEP, which
    make_vec's "sync" mode gives over GoalEnvs: the same episodes, one step later."""
    from gymnasium.wrappers.vector import RecordEpisodeStatistics

    stats = RecordEpisodeStatistics(GoalVectorEnv(num_envs=2, budget=4, width=32, height=24))
    stats.reset(seed=0)
    for _ in range(4):
        *_, infos = stats.step(np.array([1, 2]))
    assert list(infos["_episode"]) == [True, True] and list(infos["episode"]["l"]) == [4, 4]

    ours = GoalVectorEnv(num_envs=2, budget=4, width=32, height=24)
    sync = gym.make_vec("vmsr/PointGoal-v0", num_envs=2, vectorization_mode="sync", budget=4, width=32, height=24)
    assert sync.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    ours.reset(seed=3)
    sync.reset(seed=3)
    for _ in range(4):
        o1, _, _, tr1, i1 = ours.step(np.array([3, 1]))
        o2, _, _, tr2, _ = sync.step(np.array([3, 1]))
    assert tr1.all() and tr2.all()
    for i in range(2):  # NEXT_STEP returns the last observation in the step that ended the episode...
        assert data_equivalence({k: v[i] for k, v in o2.items()}, i1["final_obs"][i], exact=True)
    o3, r3, te3, tr3, _ = sync.step(np.array([3, 1]))  # ...and the next episode's first in the next one
    assert data_equivalence(o3, o1, exact=True) and not (te3 | tr3).any() and not r3.any()


def test_binding_reset_arguments():
    env = VecEnv(n=2, seed=4, budget=5)
    first = env.reset()[0].copy()
    assert env.seeds == [4, 5]
    env.reset(seed=7)
    assert env.seeds == [7, 8]
    assert not np.array_equal(env.reset()[0], first)  # reset() replays the seeds last given
    assert np.array_equal(env.reset(seed=[4, 5])[0], first)
    assert not np.array_equal(env.reset(reseed=False)[0], first)  # the next episode of each stream
    with pytest.raises(ValueError, match="reseed"):
        env.reset(seed=1, reseed=False)
    with pytest.raises(ValueError, match="seed"):
        env.reset(seed=-1)
    with pytest.raises(ValueError, match="seed"):
        env.reset(seed="x")
    assert (env.task, env.has_goal, env.scoring, env.reward, env.budget, env.building, env.frame_shape) == (
        "pointgoal", True, "paper", "dense", 5, "test", (60, 80, 3))
    assert VecEnv(task="areagoal", n=1).budget == 100


def test_gae_bootstraps_truncation_only():
    from vmsr_train.train_hrl import gae

    gamma, lam = 0.9, 0.5
    rewards = torch.tensor([[1.0, 1.0], [2.0, 2.0]])
    values = torch.tensor([[0.5, 0.5], [0.25, 0.25]])
    dones = torch.tensor([[0.0, 0.0], [1.0, 1.0]])  # both end after step 1: env 0 truncated, env 1 terminated
    last = torch.tensor([7.0, 7.0])  # the next episodes' first values: never bootstrapped
    final = torch.tensor([[0.0, 0.0], [3.0, 0.0]])
    old = gae(rewards, values, dones, last, gamma, lam)
    new = gae(rewards, values, dones, last, gamma, lam, final)
    d1 = 2.0 - 0.25
    assert torch.allclose(old[1], torch.tensor([d1, d1]))
    assert torch.allclose(new[1], torch.tensor([d1 + gamma * 3.0, d1]))
    d0 = 1.0 + gamma * 0.25 - 0.5
    assert torch.allclose(new[0], torch.tensor([d0 + gamma * lam * (d1 + gamma * 3.0), d0 + gamma * lam * d1]))
    assert torch.equal(new[:, 1], old[:, 1])  # termination: unchanged


SPEC_KW = dict(image_height=24, image_width=32, num_subroutines=4, hidden_size=16, subroutine_length=3, feature_size=16)


@pytest.fixture
def checkpoints(tmp_path):
    from vmsr_train.checkpoints import save_checkpoint
    from vmsr_train.nets import AffordanceModel, InverseModel, ModelSpec, SubroutinePolicy

    torch.manual_seed(5)
    spec, d = ModelSpec(**SPEC_KW), tmp_path / "ckpt"
    for name, cls in (("psi", InverseModel), ("alpha", AffordanceModel), ("pi", SubroutinePolicy)):
        save_checkpoint(d / f"{name}.pt", cls(spec), spec, {"producer": "test"})
    return d


class LegacyStream(GoalVectorEnv):
    """What the trainer stepped before the Gymnasium env: the binding's own reset() and step(),
    every done reported as terminated (the legacy `dones` did not tell them apart)."""

    def reset(self, *, seed=None, options=None):
        frames, goals, *_ = self.vec_env.reset()
        return self._obs(frames, goals, False), {}

    def step(self, actions):
        frames, goals, rewards, dones, finished = self.vec_env.step(actions)
        infos = {}
        for f in finished:
            infos = self._add_info(infos, {"final_obs": None, "final_info": vg._episode_info(f)}, f["env"])
        return self._obs(frames, goals, False), rewards.copy(), dones.astype(bool), np.zeros(len(dones), bool), infos


def test_trainer_short_run_matches_the_legacy_stream_and_bootstraps_only_when_asked(
        checkpoints, tmp_path, monkeypatch):
    """Default: the run on GoalVectorEnv is byte for byte the run on the legacy binding (so the
    shipped policy's numbers stand); --bootstrap-truncation changes the advantages (time-outs
    are bootstrapped from V(final obs)) and so the run."""
    from vmsr_train import train_hrl
    from vmsr_train.train_hrl import HrlArgs, train

    def run(name, **kw):
        args = HrlArgs(out=str(tmp_path / name), init="ours", checkpoints=str(checkpoints), steps=512, envs=4,
                       rollout=16, eval_episodes=4, option_length=4, threads=1, **kw)
        summary = train(args)
        return (tmp_path / name / "episodes.jsonl").read_text(), summary

    gym_log, gym_summary = run("gym")
    real_make_env = train_hrl.make_env
    with monkeypatch.context() as m:
        m.setattr(train_hrl, "make_env", lambda args, spec, n, seed: LegacyStream(
            num_envs=n, task=args.task, building=args.building, width=spec.image_width,
            height=spec.image_height, seed=seed, reward=args.reward, scoring="paper", copy=False))
        legacy_log, legacy_summary = run("legacy")
    assert train_hrl.make_env is real_make_env
    assert gym_log == legacy_log and gym_summary["final"] == legacy_summary["final"]
    rows = [json.loads(line) for line in gym_log.splitlines()]
    assert rows and any(r["steps"] == 50 for r in rows)  # time-outs happened: bootstrapping has work
    boot_log, boot_summary = run("boot", bootstrap_truncation=True)
    assert boot_summary["args"]["bootstrap_truncation"] is True and gym_summary["args"]["bootstrap_truncation"] is False

    def weights(name):
        return torch.load(tmp_path / name / "pi.pt", weights_only=True)["state_dict"]

    trained = [k for k, v in weights("gym").items() if v.is_floating_point()]
    assert all(torch.equal(weights("gym")[k], weights("legacy")[k]) for k in trained)
    assert not all(torch.equal(weights("gym")[k], weights("boot")[k]) for k in trained)
    assert boot_log == run("boot2", bootstrap_truncation=True)[0]  # and it is deterministic too
    assert all(torch.equal(weights("boot")[k], weights("boot2")[k]) for k in trained)


def test_rollouts_score_a_time_out_from_the_final_observation(checkpoints, tmp_path):
    """final_value() is V of the episode's last observation (infos["final_obs"]) where a step
    truncated, not of the next episode's first one (what value() scores), and 0 elsewhere."""
    from vmsr_train.nets import normalise
    from vmsr_train.train_hrl import HrlArgs, Rollouts, build_policy

    torch.set_num_threads(1)
    args = HrlArgs(out=str(tmp_path), init="ours", checkpoints=str(checkpoints), envs=3)
    mu, pi, critic, spec, _ = build_policy(args)
    env = GoalVectorEnv(num_envs=3, width=spec.image_width, height=spec.image_height, budget=3, seed=0, copy=False)
    roll = Rollouts(env, mu, pi, critic, spec, 2, torch.Generator().manual_seed(0))
    for t in range(3):
        _, dones, infos = roll.step(torch.tensor([1, 2, 3]))
        assert torch.equal(roll.final_value(), torch.zeros(3)) == (t < 2)
    assert dones.all() and roll.truncated.all() and not roll.terminated.any() and len(infos) == 3
    with torch.no_grad():
        frames = np.stack([roll.final_obs[i][0] for i in range(3)])
        goals = np.stack([roll.final_obs[i][1] for i in range(3)])
        expected = critic(pi.trunk(normalise(torch.from_numpy(frames), spec)), torch.from_numpy(goals))
    assert torch.allclose(roll.final_value(), expected)
    assert not torch.allclose(roll.final_value(), roll.value())
    assert not np.array_equal(frames, roll.frames)  # the new episodes' first frames are elsewhere
