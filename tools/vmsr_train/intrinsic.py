"""Skills from interaction alone: PPO on an intrinsic reward in the goal-free Explore task,
shared by the two learned baselines of Table 1 (`train_diayn`, `train_curiosity`).

PPO is the goal tasks' (`train_hrl.ppo_update`, the same settings). The policy has π's
architecture (image trunk, z, previous action, GRU, action head) and its image trunk is the
inverse model ψ's, frozen: these methods learn from interaction only, and
ψ is the one net trained on interaction alone (π's and α's trunks have seen the videos). ψ's
6-channel trunk sees a frame as both o_t and o_t+1 (`train_hrl.trunk_from_inverse`) and its
features are rescaled once to unit RMS (ReLU features of ψ are ~20x what a fresh GRU likes).
The same frozen features are the state the reward models see.

Schedule, as the exploration protocol runs the net: z is drawn uniformly every
`skill_length` steps (h = 0, previous action "stay" at each draw, the runtime's one rule);
`skill_length = 0` draws once per episode and never resets h within it (curiosity's flat
policy, K = 1). Actions are sampled. Episodes are the Explore task's (no goal, no extrinsic
reward, `episode_steps` long) spread over the `train-inverse` floors.

A run folder holds `curves.jsonl` (one line per update), `state.pt` (everything needed to go
on: nets, optimisers, generators, counters; written atomically every `checkpoint_every` env
steps), `checkpoints/policy-<steps>.pt` (the policy at each of those points, for picking one
on the `val` building) and, at the end, `curves.png` and `summary.json`. Started again with
the same `--out`, a run resumes from `state.pt`: its environments restart from new episodes
(seeded by the step count), so a resumed run matches an uninterrupted one only up to the
resume point. Same seed and no interruption, same run.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from .checkpoints import load_checkpoint, save_atomically, save_checkpoint
from .nets import NUM_ACTIONS, STAY, InverseModel, ModelSpec, SubroutinePolicy, normalise
from .train_hrl import Ppo, finished_episodes, gae, ppo_update, scale_features, trunk_from_inverse


@dataclass(kw_only=True)
class IntrinsicArgs(Ppo):
    out: str
    psi: str = "../runs/ship/checkpoints/psi.pt"  # the frozen image trunk's source
    building: str = "train-inverse"  # a building or a split (its floors take turns)
    map: str = ""  # a ROS map's YAML instead of `building` (tests, real floors)
    steps: int = 1_000_000  # environment steps
    episode_steps: int = 200
    skill_length: int = 10  # steps per drawn z; 0: one z per episode, h never reset in it
    num_skills: int = 4
    checkpoint_every: int = 100_000
    seed: int = 0
    threads: int = 1


class ValueHead(nn.Module):
    """V(o, z) from the frozen image features and the skill (the reward depends on z)."""

    def __init__(self, spec: ModelSpec, hidden: int = 64):
        super().__init__()
        self.k = spec.num_subroutines
        self.net = nn.Sequential(nn.Linear(spec.feature_size + self.k, hidden), nn.ReLU(), nn.Linear(hidden, 1))

    def forward(self, feats: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat([feats, F.one_hot(z, self.k).float()], -1)).squeeze(-1)


def build_policy(args: IntrinsicArgs, psi: InverseModel, psi_spec: ModelSpec,
                 probe_frames: np.ndarray) -> tuple[SubroutinePolicy, ModelSpec, str]:
    """π-shaped policy with K = `num_skills`, its trunk ψ's (frozen, features at unit RMS)."""
    spec = ModelSpec(**{**psi_spec.__dict__, "num_subroutines": args.num_skills,
                        "subroutine_length": args.skill_length or MAX_SKILL_LENGTH})
    torch.manual_seed(args.seed)
    pi = SubroutinePolicy(spec)
    trunk_from_inverse(pi.trunk, psi)
    c = scale_features(pi.trunk, normalise(torch.from_numpy(probe_frames.copy()), spec), target_rms=1.0)
    pi.trunk.eval().requires_grad_(False)
    return pi, spec, f"image trunk from {args.psi} (frozen, features x {c:.4f} to unit RMS)"


#: The contract's T for a policy that never resets h within a rollout (its largest T).
MAX_SKILL_LENGTH = 100_000


def make_env(args: IntrinsicArgs, spec: ModelSpec, n: int, seed: int):
    """The Explore task at the nets' image size over `args.building` (or `args.map`)."""
    from vmsr_env.gym import GoalVectorEnv

    return GoalVectorEnv(num_envs=n, task="explore", building=args.building, map=args.map or None,
                         width=spec.image_width, height=spec.image_height, seed=seed,
                         budget=args.episode_steps, copy=False)


class Rollouts:
    """Steps the policy over the Explore env; keeps z, h, the previous action and the step
    counters per environment, and the frozen features of the current and next frames."""

    def __init__(self, env, pi: SubroutinePolicy, value: ValueHead, spec: ModelSpec, skill_length: int,
                 gen: torch.Generator):
        self.env, self.pi, self.value, self.spec, self.gen = env, pi, value, spec, gen
        self.skill_length, self.k = skill_length, spec.num_subroutines
        n = env.num_envs
        self.z = torch.zeros(n, dtype=torch.long)
        self.in_skill = torch.zeros(n, dtype=torch.long)  # steps since the last z draw
        self.prev = torch.full((n,), STAY, dtype=torch.long)
        self.h = torch.zeros(n, spec.hidden_size)
        self.feats = self.features(env.reset()[0])

    @torch.no_grad()
    def features(self, frames: np.ndarray) -> torch.Tensor:
        return self.pi.trunk(normalise(torch.from_numpy(np.ascontiguousarray(frames)), self.spec))

    @torch.no_grad()
    def act(self) -> dict:
        new = self.in_skill == 0
        if new.any():
            idx = new.nonzero().squeeze(1)
            self.z[idx] = torch.randint(0, self.k, (len(idx),), generator=self.gen)
            self.h[idx] = 0.0
            self.prev[idx] = STAY
        step = {"feats": self.feats, "z": self.z.clone(), "prev": self.prev.clone(), "new": new}
        logits, self.h = self.pi.step_features(
            self.feats, F.one_hot(self.z, self.k).float(), F.one_hot(self.prev, NUM_ACTIONS).float(), self.h)
        a = torch.multinomial(F.softmax(logits, 1), 1, generator=self.gen).squeeze(1)
        step.update(action=a, logp=F.log_softmax(logits, 1).gather(1, a[:, None]).squeeze(1),
                    value=self.value(self.feats, self.z))
        return step

    def step(self, action: torch.Tensor) -> tuple[torch.Tensor, np.ndarray, list[dict]]:
        """(features of each env's next frame: its episode's last where it ended, dones, finished episodes)."""
        obs, _, terminated, truncated, infos = self.env.step(action.numpy().astype(np.int64))
        dones = terminated | truncated
        new_feats = self.features(obs)
        next_feats = new_feats.clone()
        ended = np.flatnonzero(dones)
        if len(ended):
            next_feats[ended] = self.features(np.stack([infos["final_obs"][i] for i in ended]))
        self.feats = new_feats
        done = torch.from_numpy(dones)
        every = self.skill_length if self.skill_length > 0 else 1 << 62
        self.in_skill = torch.where(done, 0, (self.in_skill + 1) % every)
        self.prev = torch.where(done, STAY, action)
        return next_feats, dones.astype(np.float32), finished_episodes(infos)


def rescore(pi: SubroutinePolicy, value: ValueHead, batch: dict, h0: torch.Tensor, k: int):
    """Log-probs, entropies and values of a stored rollout [T, n] under the current nets;
    the GRU re-runs from the rollout's first h, reset where a skill began."""
    steps = batch["action"].shape[0]
    x = torch.cat([batch["feats"], F.one_hot(batch["z"], k).float(),
                   F.one_hot(batch["prev"], NUM_ACTIONS).float()], 2)
    h, hs = h0, []
    for t in range(steps):
        h = pi.gru(x[t], torch.where(batch["new"][t][:, None], torch.zeros_like(h), h))
        hs.append(h)
    lp = F.log_softmax(pi.head(torch.stack(hs)), 2)
    logp = lp.gather(2, batch["action"][..., None]).squeeze(2)
    ent = -(lp.exp() * lp).sum(2)
    return logp, ent, value(batch["feats"], batch["z"])


class RunningStd:
    """Running standard deviation of the rewards (intrinsic rewards drift as their model learns:
    PPO sees them divided by this)."""

    def __init__(self):
        self.n, self.mean, self.m2 = 0, 0.0, 0.0

    def update(self, x: torch.Tensor) -> None:
        b = x.numel()
        bm, bv = float(x.mean()), float(x.var(unbiased=False))
        delta, tot = bm - self.mean, self.n + b
        self.mean += delta * b / tot
        self.m2 += bv * b + delta**2 * self.n * b / tot
        self.n = tot

    @property
    def std(self) -> float:
        return max((self.m2 / max(self.n, 1)) ** 0.5, 1e-6)

    def state_dict(self) -> dict:
        return {"n": self.n, "mean": self.mean, "m2": self.m2}

    def load_state_dict(self, d: dict) -> None:
        self.n, self.mean, self.m2 = d["n"], d["mean"], d["m2"]


class FittedReward:
    """A reward model fitted on every rollout: a module, its Adam, and the generator that
    draws its minibatches; the base of the DIAYN and curiosity rewards. `key` names the module
    in `state.pt`."""

    key = "module"

    def __init__(self, make_module, lr: float, epochs: int, batch: int, seed: int):
        torch.manual_seed(seed)  # the module's initial weights
        self.epochs, self.batch = epochs, batch
        self.module = make_module()
        self.opt = torch.optim.Adam(self.module.parameters(), lr=lr)
        self.gen = torch.Generator().manual_seed(seed + 1)

    def fit(self, n: int, loss) -> None:
        """`epochs` passes over n samples in shuffled minibatches; `loss(idx)` is a minibatch's."""
        for _ in range(self.epochs):
            for idx in torch.randperm(n, generator=self.gen).split(self.batch):
                value = loss(idx)
                self.opt.zero_grad()
                value.backward()
                self.opt.step()

    def state_dict(self) -> dict:
        return {self.key: self.module.state_dict(), "opt": self.opt.state_dict(), "gen": self.gen.get_state()}

    def load_state_dict(self, d: dict) -> None:
        self.module.load_state_dict(d[self.key])
        self.opt.load_state_dict(d["opt"])
        self.gen.set_state(d["gen"])


def train(args: IntrinsicArgs, make_reward_model, name: str) -> dict:
    """PPO on the reward of `make_reward_model(feature_size)` (ψ's features, which it reads).
    The model has `reward(feats, action, next_feats, z) -> [n]` (no gradient), `update(batch) ->
    dict` (fit on a rollout; returns its figures, measured on the rollout before fitting it, so
    they are held out), `state_dict()` and `load_state_dict()` (a `FittedReward`)."""
    torch.set_num_threads(args.threads)
    out = Path(args.out)
    (out / "checkpoints").mkdir(parents=True, exist_ok=True)
    psi, psi_spec, _ = load_checkpoint(args.psi, InverseModel)
    reward_model = make_reward_model(psi_spec.feature_size)
    probe = make_env(args, psi_spec, 16, args.seed + 20_000).reset()[0].copy()
    pi, spec, source = build_policy(args, psi, psi_spec, probe)
    value = ValueHead(spec)
    heads = [p for p in pi.parameters() if p.requires_grad] + list(value.parameters())
    opt = torch.optim.Adam(heads, lr=args.lr, eps=1e-5)
    gen = torch.Generator().manual_seed(args.seed)
    scale = RunningStd()
    env_steps, wall_before = 0, 0.0
    state_path = out / "state.pt"
    if state_path.exists():
        st = torch.load(state_path, map_location="cpu", weights_only=False)
        pi.load_state_dict(st["pi"])
        value.load_state_dict(st["value"])
        opt.load_state_dict(st["opt"])
        reward_model.load_state_dict(st["reward_model"])
        gen.set_state(st["gen"])
        scale.load_state_dict(st["scale"])
        env_steps, wall_before = st["env_steps"], st["wall_s"]
        print(f"[{name}] resuming at step {env_steps} from {state_path}", flush=True)
        # Updates logged after the state was saved are done again: drop their lines.
        kept = [line for line in (out / "curves.jsonl").read_text().splitlines()
                if json.loads(line)["env_step"] <= env_steps]
        (out / "curves.jsonl").write_text("".join(line + "\n" for line in kept))
    env = make_env(args, spec, args.envs, args.seed + env_steps)
    roll = Rollouts(env, pi, value, spec, args.skill_length, gen)
    curves = open(out / "curves.jsonl", "a" if env_steps else "w")  # a fresh run starts a fresh log
    t0 = time.time()
    per_update = args.envs * args.rollout
    next_checkpoint = (env_steps // args.checkpoint_every + 1) * args.checkpoint_every
    recent: list[dict] = []
    while env_steps < args.steps:
        h0 = roll.h.clone()
        steps, rewards, dones, nexts = [], [], [], []
        for _ in range(args.rollout):
            s = roll.act()
            next_feats, d, infos = roll.step(s["action"])
            steps.append(s)
            nexts.append(next_feats)
            rewards.append(reward_model.reward(s["feats"], s["action"], next_feats, s["z"]))
            dones.append(torch.from_numpy(d))
            recent = (recent + infos)[-200:]
        env_steps += per_update
        batch = {key: torch.stack([s[key] for s in steps]) for key in steps[0]}
        batch["next_feats"] = torch.stack(nexts)
        raw = torch.stack(rewards)
        fit = reward_model.update(batch)
        scale.update(raw)
        adv = gae(raw / scale.std, batch["value"], torch.stack(dones),
                  value(roll.feats, roll.z).detach(), args.gamma, args.gae)
        returns = adv + batch["value"]
        value_loss, ent = ppo_update(args, opt, heads, batch, adv, returns,
                                     lambda part, idx: rescore(pi, value, part, h0[idx], spec.num_subroutines), gen)
        moves = sum(r["steps"] for r in recent) or 1
        row = {"env_step": env_steps, "reward": float(raw.mean()), "entropy": float(ent.mean()),
               "value_loss": float(value_loss), "collisions_per_step": sum(r["collisions"] for r in recent) / moves,
               "path_m_per_step": sum(r["path_length"] for r in recent) / moves, **fit}
        curves.write(json.dumps(row) + "\n")
        curves.flush()
        if env_steps >= next_checkpoint or env_steps >= args.steps:
            info = {"producer": f"vmsr_train.{name} seed={args.seed} steps={env_steps}", "env_steps": env_steps}
            save_checkpoint(out / "checkpoints" / f"policy-{env_steps}.pt", pi, spec, info)
            save_atomically({"pi": pi.state_dict(), "value": value.state_dict(), "opt": opt.state_dict(),
                             "reward_model": reward_model.state_dict(), "gen": gen.get_state(),
                             "scale": scale.state_dict(), "env_steps": env_steps,
                             "wall_s": wall_before + time.time() - t0}, state_path)
            next_checkpoint += args.checkpoint_every
            figures = " ".join(f"{k} {v:.3f}" for k, v in fit.items())
            print(f"[{name} s{args.seed}] step {env_steps:>8} {figures} entropy {row['entropy']:.2f} "
                  f"collisions/step {row['collisions_per_step']:.3f} "
                  f"{(env_steps) / (wall_before + time.time() - t0):.0f} steps/s", flush=True)
    curves.close()
    wall = wall_before + time.time() - t0
    plot_curves(out, name)
    summary = {"args": asdict(args), "method": name, "init_from": source, "env_steps": env_steps,
               "wall_s": wall, "seconds_per_million_steps": wall / env_steps * 1e6,
               "checkpoints": sorted(p.name for p in (out / "checkpoints").glob("policy-*.pt"))}
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary


def plot_curves(out: Path, name: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [json.loads(line) for line in (out / "curves.jsonl").read_text().splitlines()]
    keys = [k for k in rows[0] if k != "env_step"]
    fig, axes = plt.subplots(1, len(keys), figsize=(3.2 * len(keys), 3), squeeze=False)
    x = np.array([r["env_step"] for r in rows])
    for ax, k in zip(axes[0], keys):
        y = np.array([r.get(k, np.nan) for r in rows], dtype=float)
        ax.plot(x, y, lw=0.6, alpha=0.4)
        w = max(1, len(y) // 50)
        ax.plot(x[w - 1:], np.convolve(y, np.ones(w) / w, "valid"))
        ax.set_title(k, fontsize=9)
        ax.set_xlabel("environment steps", fontsize=8)
    fig.suptitle(name)
    fig.tight_layout()
    fig.savefig(out / "curves.png", dpi=100)
    plt.close(fig)
