"""Goal tasks by hierarchical RL (paper §5.2): μ picks a subroutine every L steps, π runs it.

    python -m vmsr_train.train_hrl --task pointgoal --init ours --seed 0 --out RUN/hrl/pointgoal-ours-0

The hierarchical policy, as the runtime's `vmsr goto` executes it:
  every L steps (and at an episode's start) z ~ softmax(μ(o, goal)), h = 0 and a_prev = stay
  (`--clip-start-prev episode`: a_prev carries over, stay only at an episode's start);
  every step a ~ softmax(π(o, z, a_prev, h)), h = h_next.
PPO (clipped surrogate, GAE) over N environments of the Rust simulator, through the Gymnasium
vector environment `vmsr_env.gym.GoalVectorEnv` (autoreset in the same step; `terminated` = the
goal reached, `truncated` = the step budget spent).
Both levels are fine-tuned: step t's log-probability is log π(a_t) + [an option began] log μ(z_t).
The image trunks stay frozen (this is what makes paper-style curves fit two CPU cores: a step
costs one trunk forward, no backward through the convs, and PPO's epochs re-run only the heads
on stored features); trainable are μ's goal path and head, π's GRU and head, and the critic
V(o, goal), a small head on π's image features and the goal, new in every variant.

Initialisations (`--init`):
  ours     μ from the affordance model α (its goal path starts at zero, so μ = α at first),
           π from the subroutines;
  inverse  the same networks without subroutine pre-training: both image trunks from the
           inverse model ψ's (the paper's supplementary baseline), their features rescaled to
           the RMS of α's (one scalar, `match_feature_scale`), heads random;
  random   everything random;
  diayn    π from the DIAYN skills (`--baselines`/diayn/subroutine.onnx), μ's trunk theirs
           (ψ's, rescaled), μ's head random: the paper's "initialised from DIAYN skills";
  curiosity π from the curiosity policy (`--baselines`/curiosity/subroutine.onnx, K = 1): its
           weights for its one z copied to all K, so every z starts as that policy; μ as for
           diayn. The curiosity policy never reset its state in training; here, as every
           subroutine, its h restarts when μ picks (every L steps).

The run writes `episodes.jsonl` (one line per finished episode: env step, success, SPL, steps),
`summary.json` (settings, wall time, final greedy-free evaluation) and, with `--export`,
`models/{meta,subroutine}.onnx` for `vmsr goto`. Same seed, same run.

GAE and episode ends: by default (the shipped runs) an episode's end cuts the return there
whatever ended it, so a time-out is scored as if the episode's value had run out with it.
`--bootstrap-truncation` instead bootstraps a truncated step (the step budget spent, goal not
reached) from the critic's value of the episode's final observation, γ·V(o_final), and cuts
only at termination (the goal reached): the textbook treatment of a time limit that is not part
of the task's state. It changes the advantages, so runs with it differ from the shipped ones.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from . import cliargs
from .checkpoints import load_checkpoint, save_checkpoint
from .nets import (
    NUM_ACTIONS,
    STAY,
    AffordanceModel,
    InverseModel,
    MetaController,
    ModelSpec,
    SubroutinePolicy,
    normalise,
)

INITS = ("ours", "inverse", "random", "diayn", "curiosity")


@dataclass(kw_only=True)
class Ppo:
    """PPO's settings, one set for every RL run here: the goal tasks and the learned baselines."""

    envs: int = 32
    rollout: int = 32  # steps per env per update
    epochs: int = 4  # PPO passes over each rollout
    minibatches: int = 4  # split by environment (the policies are recurrent)
    clip: float = 0.2
    lr: float = 5e-4
    gamma: float = 0.99
    gae: float = 0.95
    entropy: float = 0.01
    value_coef: float = 0.5
    max_grad_norm: float = 0.5


def ppo_update(args: Ppo, opt, params: list, batch: dict, adv: torch.Tensor, returns: torch.Tensor,
               rescore_part, gen: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """PPO's epochs over a stored rollout [T, n], minibatches split by environment (the hidden
    state runs along each one's steps): clipped surrogate, value loss, entropy bonus.
    `rescore_part(part, env_indices)` gives (log-probs, entropies, values) of a minibatch
    under the current nets. Returns the last minibatch's value loss and entropies."""
    n = adv.shape[1]
    for _ in range(args.epochs):
        order = torch.randperm(n, generator=gen)
        for idx in order.chunk(args.minibatches):
            part = {key: v[:, idx] for key, v in batch.items()}
            logp, ent, value = rescore_part(part, idx)
            a = adv[:, idx]
            a = (a - a.mean()) / (a.std() + 1e-8)
            ratio = (logp - part["logp"]).exp()
            clipped = ratio.clamp(1.0 - args.clip, 1.0 + args.clip)
            policy_loss = -torch.min(ratio * a, clipped * a).mean()
            value_loss = 0.5 * (returns[:, idx] - value).pow(2).mean()
            loss = policy_loss + args.value_coef * value_loss - args.entropy * ent.mean()
            opt.zero_grad()
            loss.backward()
            nn.utils.clip_grad_norm_(params, args.max_grad_norm)
            opt.step()
    return value_loss.detach(), ent.detach()


@dataclass(kw_only=True)
class HrlArgs(Ppo):
    out: str
    task: str = "pointgoal"  # pointgoal | areagoal
    init: str = "ours"  # one of INITS
    checkpoints: str = "../runs/ship/checkpoints"  # psi.pt, alpha.pt, pi.pt
    baselines: str = "../models/baselines"  # diayn/, curiosity/ (--init diayn | curiosity)
    building: str = "test"  # the paper trains goal tasks in E_test
    reward: str = "dense"  # dense | sparse | sparse-slack
    steps: int = 100_000  # environment steps
    option_length: int = 5  # L: steps per chosen subroutine
    clip_start_prev: Literal["stay", "episode"] = "stay"  # π's a_prev when μ picks a new z (as train_subroutines)
    eval_episodes: int = 200
    seed: int = 0
    threads: int = 1
    export: bool = False
    # GAE: bootstrap a time-out from V(final observation) instead of cutting the return there
    # (off: the shipped runs' behaviour, same seed, same run)
    bootstrap_truncation: bool = False

    def __post_init__(self):
        cliargs.check_choices(self)


class Critic(nn.Module):
    """V(o, goal) from π's image features and the encoded goal."""

    def __init__(self, spec: ModelSpec, hidden: int = 64):
        super().__init__()
        self.net = nn.Sequential(nn.Linear(spec.feature_size + 3, hidden), nn.ReLU(), nn.Linear(hidden, 1))

    def forward(self, feats: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat([feats, MetaController.encode_goal(goal)], dim=1)).squeeze(1)


def trunk_from_inverse(trunk: nn.Module, psi: InverseModel) -> None:
    """Copy ψ's 6-channel trunk into a 3-channel one: the first conv sees the frame as both
    o_t and o_t+1 (its two weight halves summed), every later layer is copied as is."""
    state = {k: v.clone() for k, v in psi.trunk.state_dict().items()}
    first = next(k for k in state if k.endswith("weight") and state[k].dim() == 4)
    w = state[first]
    state[first] = w[:, :3] + w[:, 3:]
    trunk.load_state_dict(state)


@torch.no_grad()
def match_feature_scale(trunk: nn.Module, reference: nn.Module, obs: torch.Tensor) -> float:
    """Scale `trunk`'s last layer so its features' RMS on `obs` is `reference`'s; returns the
    factor. ψ's features are ~20x larger than α's (it reads motion from a pair, and a single
    frame twice is far from its data), which saturates fresh GRU gates; ReLU is positively
    homogeneous, so this changes the features' scale and nothing else."""
    return scale_features(trunk, obs, float(reference(obs).pow(2).mean().sqrt()))


@torch.no_grad()
def scale_features(trunk: nn.Module, obs: torch.Tensor, target_rms: float) -> float:
    """Scale `trunk`'s last layer so its features' RMS on `obs` is `target_rms`; returns the
    factor (exact: ReLU is positively homogeneous)."""
    c = float(target_rms / trunk(obs).pow(2).mean().sqrt().clamp_min(1e-8))
    trunk.fc.weight.mul_(c)
    trunk.fc.bias.mul_(c)
    return c


def build_policy(args: HrlArgs) -> tuple[MetaController, SubroutinePolicy, Critic, ModelSpec, str]:
    ckpt = Path(args.checkpoints)
    _, spec, _ = load_checkpoint(ckpt / "pi.pt", SubroutinePolicy)
    torch.manual_seed(args.seed)
    mu, pi, critic = MetaController(spec), SubroutinePolicy(spec), Critic(spec)
    if args.init == "ours":
        alpha, _, _ = load_checkpoint(ckpt / "alpha.pt", AffordanceModel)
        pi_trained, _, _ = load_checkpoint(ckpt / "pi.pt", SubroutinePolicy)
        mu.trunk.load_state_dict(alpha.trunk.state_dict())
        mu.head.load_state_dict(alpha.head.state_dict())
        pi.load_state_dict(pi_trained.state_dict())
        source = f"μ from {ckpt / 'alpha.pt'}, π from {ckpt / 'pi.pt'}"
    elif args.init == "inverse":
        psi, _, _ = load_checkpoint(ckpt / "psi.pt", InverseModel)
        alpha, _, _ = load_checkpoint(ckpt / "alpha.pt", AffordanceModel)
        frames, _ = split_obs(make_env(args, spec, 64, args.seed + 20_000).reset()[0], 64)
        obs = normalise(torch.from_numpy(frames.copy()), spec)
        for trunk in (mu.trunk, pi.trunk):
            trunk_from_inverse(trunk, psi)
            c = match_feature_scale(trunk, alpha.trunk, obs)
        source = f"image trunks from {ckpt / 'psi.pt'} (features x {c:.4f} to α's RMS), heads random"
    elif args.init == "random":
        source = "random"
    elif args.init in ("diayn", "curiosity"):
        from .checkpoints import net_from_onnx

        path = Path(args.baselines) / args.init / "subroutine.onnx"
        if not path.is_file():
            raise SystemExit(f"--init {args.init}: no {path} (train and select it, or pass --baselines)")
        learned, learned_spec, _ = net_from_onnx(path, SubroutinePolicy)
        copy_subroutine_policy(learned, pi)
        mu.trunk.load_state_dict(learned.trunk.state_dict())
        source = f"π from {path} (K = {learned_spec.num_subroutines}), μ's trunk from it, μ's head random"
    else:
        raise SystemExit(f"--init {args.init!r}: expected one of {', '.join(INITS)}")
    return mu, pi, critic, spec, source


def copy_subroutine_policy(src: SubroutinePolicy, dst: SubroutinePolicy) -> None:
    """`src`'s weights into `dst`, whose K may differ: where `src` has one z (a flat policy),
    its z column goes to every one of `dst`'s, so `dst` acts as `src` whatever z."""
    state = {k: v.clone() for k, v in src.state_dict().items()}
    k_src, k_dst = src.gru.ih.in_features, dst.gru.ih.in_features
    if k_src != k_dst:
        feat = src.trunk.fc.out_features
        k_in = k_src - feat - NUM_ACTIONS
        if k_in != 1:
            raise SystemExit(f"cannot map a policy of K = {k_in} onto K = {k_dst - feat - NUM_ACTIONS}")
        w = state["gru.ih.weight"]
        k_out = k_dst - feat - NUM_ACTIONS
        state["gru.ih.weight"] = torch.cat([w[:, :feat], w[:, feat:feat + 1].repeat(1, k_out), w[:, feat + 1:]], 1)
    dst.load_state_dict(state)


def split_obs(obs, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(frames [n, H, W, 3] uint8, goals [n, 2] float32) of a GoalVectorEnv observation: a
    PointGoal Dict, or an AreaGoal frame batch alone (its goal vector is zeros, as the policy's
    goal input has always been for AreaGoal)."""
    if isinstance(obs, dict):
        return obs["image"], obs["goal"]
    return obs, np.zeros((n, 2), dtype=np.float32)


def split_single(obs) -> tuple[np.ndarray, np.ndarray]:
    """(frame [H, W, 3], goal [2]) of one environment's observation, as `split_obs`."""
    if isinstance(obs, dict):
        return obs["image"], obs["goal"]
    return obs, np.zeros(2, dtype=np.float32)


def finished_episodes(infos: dict) -> list[dict]:
    """One dict per episode that ended in a step (`env` and the final info's values as Python
    scalars), in environment order, from a SAME_STEP vector env's `infos["final_info"]`."""
    if "final_info" not in infos:
        return []
    final, mask = infos["final_info"], infos["_final_info"]
    return [{"env": int(i), **{k: v[i].item() for k, v in final.items() if not k.startswith("_")}}
            for i in np.flatnonzero(mask)]


class Rollouts:
    """Steps the hierarchical policy over a GoalVectorEnv, keeping each environment's option state.

    The image trunks are frozen, so a step stores features, not frames: PPO's epochs re-run
    only the heads (μ's goal path and head, π's GRU and head, the critic).

    `step` returns (rewards, dones = terminated or truncated, finished episodes) and keeps the
    step's `terminated`, `truncated` and final observations (`final_value` scores them).
    """

    def __init__(self, env, mu, pi, critic, spec: ModelSpec, option_length: int, gen: torch.Generator,
                 start_prev: str = "stay"):
        self.env, self.mu, self.pi, self.critic, self.spec = env, mu, pi, critic, spec
        self.L, self.gen, self.start_prev = option_length, gen, start_prev
        n = env.num_envs
        self.k = spec.num_subroutines
        self.z = torch.zeros(n, dtype=torch.long)
        self.counter = torch.zeros(n, dtype=torch.long)
        self.prev = torch.full((n,), STAY, dtype=torch.long)
        self.h = torch.zeros(n, spec.hidden_size)
        self.returns = np.zeros(n)
        # the streams the env was built with (`make_env`'s seed): same seed, same episodes
        frames, goals = split_obs(env.reset()[0], n)
        self.frames, self.goals = frames.copy(), goals.copy()
        self.terminated = self.truncated = np.zeros(n, dtype=bool)
        self.final_obs: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    @torch.no_grad()
    def act(self) -> dict:
        """One step's decisions and everything PPO needs to re-score them."""
        obs = normalise(torch.from_numpy(self.frames), self.spec)
        goal = torch.from_numpy(self.goals).clone()
        new = self.counter == 0
        f_mu = torch.zeros(len(new), self.spec.feature_size)
        logp_mu = torch.zeros(len(new))
        if new.any():
            idx = new.nonzero().squeeze(1)
            f_mu[idx] = self.mu.trunk(obs[idx])
            logits = self.mu.from_features(f_mu[idx], goal[idx])
            z = torch.multinomial(F.softmax(logits, 1), 1, generator=self.gen).squeeze(1)
            logp_mu[idx] = F.log_softmax(logits, 1).gather(1, z[:, None]).squeeze(1)
            self.z[idx] = z
            self.h[idx] = 0.0
            if self.start_prev == "stay":  # a subroutine starts as π was trained: h = 0, a_prev = stay
                self.prev[idx] = STAY
        f_pi = self.pi.trunk(obs)
        step = {"f_pi": f_pi, "f_mu": f_mu, "goal": goal, "new": new, "z": self.z.clone(), "prev": self.prev.clone()}
        logits, self.h = self.pi.step_features(
            f_pi, F.one_hot(self.z, self.k).float(), F.one_hot(self.prev, NUM_ACTIONS).float(), self.h
        )
        a = torch.multinomial(F.softmax(logits, 1), 1, generator=self.gen).squeeze(1)
        step["action"] = a
        step["logp"] = F.log_softmax(logits, 1).gather(1, a[:, None]).squeeze(1) + logp_mu
        step["value"] = self.critic(f_pi, goal)
        return step

    def step(self, action: torch.Tensor) -> tuple[np.ndarray, np.ndarray, list]:
        obs, rewards, terminated, truncated, step_infos = self.env.step(action.numpy().astype(np.int64))
        frames, goals = split_obs(obs, len(rewards))
        self.frames[...], self.goals[...] = frames, goals
        self.terminated, self.truncated = terminated, truncated
        self.final_obs = {}  # env -> (frame, goal) of the episode that ended there
        if "final_obs" in step_infos:
            for i in np.flatnonzero(step_infos["_final_obs"]):
                self.final_obs[int(i)] = split_single(step_infos["final_obs"][i])
        dones = terminated | truncated
        infos = finished_episodes(step_infos)
        done = torch.from_numpy(dones)
        self.counter = torch.where(done, 0, (self.counter + 1) % self.L)
        self.prev = torch.where(done, STAY, action)
        self.returns += rewards
        for info in infos:
            info["return"] = float(self.returns[info["env"]])
            self.returns[info["env"]] = 0.0
        return rewards.copy(), dones.astype(np.float32), infos

    @torch.no_grad()
    def value(self) -> torch.Tensor:
        obs = normalise(torch.from_numpy(self.frames), self.spec)
        return self.critic(self.pi.trunk(obs), torch.from_numpy(self.goals))

    @torch.no_grad()
    def final_value(self) -> torch.Tensor:
        """[n]: V(final observation) where the last step truncated an episode, 0 elsewhere."""
        out = torch.zeros(len(self.truncated))
        idx = [int(i) for i in np.flatnonzero(self.truncated)]
        if idx:
            frames = np.stack([self.final_obs[i][0] for i in idx])
            goals = np.stack([self.final_obs[i][1] for i in idx])
            obs = normalise(torch.from_numpy(frames), self.spec)
            out[idx] = self.critic(self.pi.trunk(obs), torch.from_numpy(goals))
        return out


def rescore(mu, pi, critic, batch: dict, h0: torch.Tensor, k: int) -> tuple[torch.Tensor, ...]:
    """Log-probs, entropies and values of a stored rollout [T, n] under the current heads;
    π's hidden state is re-run from the rollout's first h, reset where an option began.
    Only the GRU is sequential; the heads run on all T x n steps at once."""
    steps, n = batch["action"].shape
    x = torch.cat(
        [batch["f_pi"], F.one_hot(batch["z"], k).float(), F.one_hot(batch["prev"], NUM_ACTIONS).float()], dim=2
    )
    h, hs = h0, []
    for t in range(steps):
        h = pi.gru(x[t], torch.where(batch["new"][t][:, None], torch.zeros_like(h), h))
        hs.append(h)
    lp = F.log_softmax(pi.head(torch.stack(hs)), 2)
    flat = lambda v: v.flatten(0, 1)  # noqa: E731
    lm = F.log_softmax(mu.from_features(flat(batch["f_mu"]), flat(batch["goal"])), 1).view(steps, n, k)
    new = batch["new"].float()
    logp = lp.gather(2, batch["action"][..., None]).squeeze(2) + lm.gather(2, batch["z"][..., None]).squeeze(2) * new
    ent = -(lp.exp() * lp).sum(2) - (lm.exp() * lm).sum(2) * new
    value = critic(flat(batch["f_pi"]), flat(batch["goal"])).view(steps, n)
    return logp, ent, value


def gae(rewards, values, dones, last_value, gamma: float, lam: float, bootstrap=None) -> torch.Tensor:
    """Generalised advantage estimates over [T, N] tensors; `dones[t]` ends the episode after t.

    `bootstrap` ([T, N], optional): V(final observation) where step t truncated its episode, 0
    elsewhere (and where it terminated); its γ·V is added to that step's TD target. Without it a
    truncation is cut like a termination (the shipped runs)."""
    adv = torch.zeros_like(rewards)
    running = torch.zeros_like(last_value)
    next_value = last_value
    for t in reversed(range(len(rewards))):
        alive = 1.0 - dones[t]
        delta = rewards[t] + gamma * next_value * alive - values[t]
        if bootstrap is not None:
            delta = delta + gamma * bootstrap[t]
        running = delta + gamma * lam * alive * running
        adv[t] = running
        next_value = values[t]
    return adv


def make_env(args: HrlArgs, spec: ModelSpec, n: int, seed: int):
    """The paper's goal task at the models' image size, as a Gymnasium vector env whose first
    `reset()` plays the episodes of `seed` (env i: `seed + i`, as `vmsr_env.VecEnv(seed=seed)`
    always did). The binding is built by maturin; observations are views of its buffers
    (`copy=False`): `Rollouts` copies them."""
    from vmsr_env.gym import GoalVectorEnv

    return GoalVectorEnv(
        num_envs=n,
        task=args.task,
        building=args.building,
        width=spec.image_width,
        height=spec.image_height,
        seed=seed,
        reward=args.reward,
        scoring="paper",
        copy=False,
    )


@torch.no_grad()
def evaluate(args: HrlArgs, mu, pi, critic, spec, episodes: int, seed: int) -> dict:
    """The trained policy, sampling as in training, on `episodes` fresh episodes."""
    env = make_env(args, spec, min(episodes, args.envs), seed)
    roll = Rollouts(env, mu, pi, critic, spec, args.option_length, torch.Generator().manual_seed(seed),
                    args.clip_start_prev)
    done: list[dict] = []
    while len(done) < episodes:
        _, _, infos = roll.step(roll.act()["action"])
        done += infos
    done = done[:episodes]
    return {
        "episodes": episodes,
        "seed": seed,
        "success": float(np.mean([d["success"] for d in done])),
        "spl": float(np.mean([d["spl"] for d in done])),
        "steps": float(np.mean([d["steps"] for d in done])),
    }


def train(args: HrlArgs) -> dict:
    torch.set_num_threads(args.threads)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    mu, pi, critic, spec, source = build_policy(args)
    for trunk in (mu.trunk, pi.trunk):
        trunk.eval().requires_grad_(False)
    heads = [p for m in (mu, pi, critic) for p in m.parameters() if p.requires_grad]
    opt = torch.optim.Adam(heads, lr=args.lr, eps=1e-5)
    env = make_env(args, spec, args.envs, args.seed)
    gen = torch.Generator().manual_seed(args.seed)
    roll = Rollouts(env, mu, pi, critic, spec, args.option_length, gen, args.clip_start_prev)
    log = open(out / "episodes.jsonl.tmp", "w")
    t0 = time.time()
    env_steps = 0
    updates = args.steps // (args.envs * args.rollout)
    recent: list[float] = []
    for update in range(updates):
        h0 = roll.h.clone()
        steps, rewards, dones, bootstrap = [], [], [], []
        for _ in range(args.rollout):
            s = roll.act()
            r, d, infos = roll.step(s["action"])
            env_steps += args.envs
            steps.append(s)
            rewards.append(torch.from_numpy(r))
            dones.append(torch.from_numpy(d))
            if args.bootstrap_truncation:
                bootstrap.append(roll.final_value())
            for info in infos:
                recent = (recent + [float(info["success"])])[-100:]
                row = {k: info[k] for k in ("success", "spl", "steps", "collisions", "return")}
                log.write(json.dumps({"env_step": env_steps, **row}) + "\n")
        batch = {key: torch.stack([s[key] for s in steps]) for key in steps[0]}
        adv = gae(torch.stack(rewards), batch["value"], torch.stack(dones), roll.value(), args.gamma, args.gae,
                  torch.stack(bootstrap) if args.bootstrap_truncation else None)
        returns = adv + batch["value"]
        value_loss, ent = ppo_update(
            args, opt, heads, batch, adv, returns,
            lambda part, idx: rescore(mu, pi, critic, part, h0[idx], spec.num_subroutines), gen)
        if update % 25 == 0 or update == updates - 1:
            rate = np.mean(recent) if recent else float("nan")
            print(
                f"[{args.task} {args.init} s{args.seed}] step {env_steps:>7} success(100) {rate:.2f} "
                f"value {value_loss.item():.3f} entropy {ent.mean().item():.2f} "
                f"{env_steps / (time.time() - t0):.0f} steps/s",
                flush=True,
            )
    log.close()
    (out / "episodes.jsonl.tmp").replace(out / "episodes.jsonl")
    wall = time.time() - t0
    final = evaluate(args, mu, pi, critic, spec, args.eval_episodes, seed=args.seed + 10_000)
    summary = {"args": asdict(args), "init_from": source, "env_steps": env_steps, "wall_s": wall, "final": final}
    info = {"producer": f"vmsr_train.train_hrl task={args.task} init={args.init} seed={args.seed} steps={env_steps}"}
    save_checkpoint(out / "mu.pt", mu, spec, info)
    save_checkpoint(out / "pi.pt", pi, spec, info)
    if args.export:
        from .export import export_role

        meta_spec = ModelSpec(**{**spec.__dict__, "subroutine_length": args.option_length})
        export_role(mu, "meta", meta_spec, out / "models" / "meta.onnx", info["producer"], task=args.task)
        export_role(pi, "subroutine", spec, out / "models" / "subroutine.onnx", info["producer"])
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    print(f"final: success {final['success']:.3f}  SPL {final['spl']:.3f}  ({wall:.0f} s)")
    return summary


def main(argv: list[str] | None = None) -> None:
    args = cliargs.parse(HrlArgs, argv, __doc__)
    if args.init not in INITS:
        raise SystemExit(f"--init {args.init!r}: expected one of {', '.join(INITS)}")
    train(args)


if __name__ == "__main__":
    main()
