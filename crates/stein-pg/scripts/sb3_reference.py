#!/usr/bin/env python3
"""Stable-Baselines3 reference runs for stein-pg's pg-sanity experiment.

Trains SB3's PPO on Pendulum-v1 and SB3's A2C on CartPole-v1 at the settings
stein-pg uses (crates/stein-pg/src/params.rs: `PpoParams::pendulum()` and
`A2cParams::default()`; budgets from crates/stein-pg/src/experiments.rs), and scores
each run as pg-sanity does (`final_eval`: the mean return of 100 deterministic
episodes, one from each start state that stein-envs' evaluation resets give
the seed, copy c reset with `evaluation_seed(seed, OWN_STARTS_STRIDE) + c`).
Gymnasium draws its resets from numpy, not from stein-envs' ChaCha8, so the
states are read from crates/stein-pg/fixtures/evaluation_starts.json (written
by `cargo run --release -p stein-pg --example evaluation_starts`) and set into
Gymnasium's env after its reset: both libraries' policies are scored from the
same 1,000 starts. Writes a JSON fixture with the per-seed evaluation
returns and the training learning curves (every finished training episode's
return and length against the env steps taken so far, all copies counted, as
stein-pg's `EpisodeEnd::global_step`).

Settings (stein-pg -> SB3):

PPO, Pendulum-v1 (PpoParams::pendulum, rl-zoo's tuned Pendulum-v1 without gSDE):
  4 envs x 1024 steps, gamma 0.9, GAE 0.95, 10 epochs, 64 minibatches of 64
  rows (SB3 batch_size 64), Adam lr 1e-3 constant, eps 1e-5, clip 0.2,
  ent_coef 0, vf_coef 0.5, max_grad_norm 0.5, advantages normalised per
  minibatch, separate 64-64 tanh actor and critic, orthogonal init (sqrt 2 /
  0.01 / 1), log-std 0, no observation or reward normalisation, no gSDE.
  Budget 300k env steps (pg-sanity's quick profile; 500k with --profile paper).
  Value loss: `--ppo-value-loss sb3` (default) is SB3's own, `mse(V, R)`
  unclipped (clip_range_vf=None); `--ppo-value-loss stein` replaces it with
  stein-pg's (CleanRL's) `0.5 * max((V - R)^2, (V_old + clip(V - V_old, -0.2,
  0.2) - R)^2)`, everything else SB3's, to test that difference alone.

A2C, CartPole-v1 (A2cParams::default):
  8 envs x 5 steps, gamma 0.99, gae_lambda 1 (n-step returns), ent_coef 0,
  vf_coef 0.5, max_grad_norm 0.5, lr 7e-4, no advantage normalisation,
  separate 64-64 tanh actor and critic. `--a2c-optimizer rmsprop` (the
  default) is SB3's own and stein-pg's (RMSprop, alpha 0.99, eps 1e-5);
  `--a2c-optimizer adam` (use_rms_prop=False, Adam eps 1e-5) is what stein-pg's
  A2C used before it took RMSprop. Budget 200k env steps.

Usage (pip install stable-baselines3 gymnasium into a virtualenv):
  python crates/stein-pg/scripts/sb3_reference.py \
      --out crates/stein-pg/fixtures/sb3_pg_sanity.json   # seeds 0-9, both algos
  ... --seeds 0 1 2 --algos ppo --total-steps 5000    # a smoke test
  ... merge --out FIXTURE PART.json PART.json ...     # seeds run apart, joined

The committed fixture, crates/stein-pg/fixtures/sb3_pg_sanity.json, joins runs
made in parallel: PPO (default value loss) and A2C with `--a2c-optimizer
rmsprop` (stein-pg's A2C steps with RMSprop, as SB3's), seeds 0-9.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from typing import Any

import numpy as np
import torch

torch.set_num_threads(1)

import gymnasium as gym  # noqa: E402
import stable_baselines3 as sb3  # noqa: E402
from stable_baselines3 import A2C, PPO  # noqa: E402
from stable_baselines3.common.callbacks import BaseCallback  # noqa: E402
from stable_baselines3.common.env_util import make_vec_env  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv  # noqa: E402

PPO_PENDULUM = dict(
    env_id="Pendulum-v1",
    n_envs=4,
    steps={"quick": 300_000, "paper": 500_000},
    kwargs=dict(
        n_steps=1024,
        batch_size=64,
        n_epochs=10,
        gamma=0.9,
        gae_lambda=0.95,
        clip_range=0.2,
        clip_range_vf=None,
        normalize_advantage=True,
        ent_coef=0.0,
        vf_coef=0.5,
        max_grad_norm=0.5,
        learning_rate=1e-3,
        use_sde=False,
        target_kl=None,
        policy_kwargs=dict(
            net_arch=dict(pi=[64, 64], vf=[64, 64]),
            activation_fn=torch.nn.Tanh,
            ortho_init=True,
            log_std_init=0.0,
            optimizer_class=torch.optim.Adam,
            optimizer_kwargs=dict(eps=1e-5),
        ),
    ),
)

A2C_CARTPOLE = dict(
    env_id="CartPole-v1",
    n_envs=8,
    steps={"quick": 200_000, "paper": 200_000},
    kwargs=dict(
        n_steps=5,
        gamma=0.99,
        gae_lambda=1.0,
        ent_coef=0.0,
        vf_coef=0.5,
        max_grad_norm=0.5,
        learning_rate=7e-4,
        rms_prop_eps=1e-5,
        normalize_advantage=False,
        use_sde=False,
        policy_kwargs=dict(
            net_arch=dict(pi=[64, 64], vf=[64, 64]),
            activation_fn=torch.nn.Tanh,
            ortho_init=True,
        ),
    ),
)


class SteinValueLossPPO(PPO):
    """SB3's PPO with stein-pg's (CleanRL's) clipped value loss: `0.5 *
    max((V - R)^2, (V_old + clip(V - V_old, -c, c) - R)^2)` with `c` the policy's
    clip range. The rest of `train` is SB3's (ppo.py), minus the logging that
    the fixture does not use."""

    def train(self) -> None:
        from gymnasium import spaces

        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        clip_range = self.clip_range(self._current_progress_remaining)
        for _epoch in range(self.n_epochs):
            for rollout_data in self.rollout_buffer.get(self.batch_size):
                actions = rollout_data.actions
                if isinstance(self.action_space, spaces.Discrete):
                    actions = rollout_data.actions.long().flatten()
                values, log_prob, entropy = self.policy.evaluate_actions(
                    rollout_data.observations, actions
                )
                values = values.flatten()
                advantages = rollout_data.advantages
                if self.normalize_advantage and len(advantages) > 1:
                    advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
                ratio = torch.exp(log_prob - rollout_data.old_log_prob)
                pl1 = advantages * ratio
                pl2 = advantages * torch.clamp(ratio, 1 - clip_range, 1 + clip_range)
                policy_loss = -torch.min(pl1, pl2).mean()
                unclipped = (values - rollout_data.returns) ** 2
                v_clip = rollout_data.old_values + torch.clamp(
                    values - rollout_data.old_values, -clip_range, clip_range
                )
                clipped = (v_clip - rollout_data.returns) ** 2
                value_loss = 0.5 * torch.max(unclipped, clipped).mean()
                entropy_loss = -torch.mean(entropy) if entropy is not None else torch.mean(log_prob)
                loss = policy_loss + self.ent_coef * entropy_loss + self.vf_coef * value_loss
                self.policy.optimizer.zero_grad()
                loss.backward()
                torch.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
                self.policy.optimizer.step()
            self._n_updates += 1


class CurveCallback(BaseCallback):
    """Every finished training episode (the Monitor wrappers' `episode` infos)
    with the env steps taken so far, and the policy's std per rollout."""

    def __init__(self) -> None:
        super().__init__()
        self.steps: list[int] = []
        self.returns: list[float] = []
        self.lengths: list[int] = []
        self.std_steps: list[int] = []
        self.stds: list[list[float]] = []

    def _on_step(self) -> bool:
        for info in self.locals.get("infos", []):
            ep = info.get("episode")
            if ep is not None:
                self.steps.append(int(self.num_timesteps))
                self.returns.append(float(ep["r"]))
                self.lengths.append(int(ep["l"]))
        return True

    def _on_rollout_end(self) -> None:
        log_std = getattr(self.model.policy, "log_std", None)
        if log_std is not None:
            self.std_steps.append(int(self.num_timesteps))
            self.stds.append([float(x) for x in log_std.detach().exp().cpu().numpy().ravel()])


def observation_at(env, env_id: str, state) -> np.ndarray:
    """Puts a Gymnasium env, just reset, into `state` (stein-envs' internal
    state after its reset, the order of `env.unwrapped.state`) and returns the
    observation that state gives."""
    u = env.unwrapped
    u.state = np.array(state, dtype=np.float64)
    if env_id == "Pendulum-v1":
        return u._get_obs()
    if env_id == "CartPole-v1":
        return np.array(u.state, dtype=np.float32)
    raise SystemExit(f"no start states for {env_id}")


def evaluate(model, env_id: str, seed: int, starts: dict) -> list[float]:
    """pg-sanity's final_eval: one deterministic episode (the policy's mode,
    actions clipped to the box by `predict`) from each of the start states
    stein-envs' evaluation resets give seed `seed` (the --starts file, written by
    stein-pg's `evaluation_starts` example), so that both libraries are scored
    from the same states."""
    rows = starts["starts"][env_id].get(str(seed))
    if rows is None:
        raise SystemExit(f"--starts has no start states for {env_id} seed {seed}")
    out = []
    for c, state in enumerate(rows):
        env = gym.make(env_id)
        env.reset(seed=starts["first_evaluation_seed"] + starts["stride"] * seed + c)
        obs = observation_at(env, env_id, state)
        total, done = 0.0, False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, r, term, trunc, _ = env.step(action)
            total += float(r)
            done = term or trunc
        env.close()
        out.append(total)
    return out


def run_one(algo: str, spec: dict, seed: int, total_steps: int, starts: dict, args) -> dict[str, Any]:
    env = make_vec_env(spec["env_id"], n_envs=spec["n_envs"], seed=seed, vec_env_cls=DummyVecEnv)
    kwargs = dict(spec["kwargs"])
    kwargs["policy_kwargs"] = dict(kwargs["policy_kwargs"])
    if algo == "ppo":
        cls = SteinValueLossPPO if args.ppo_value_loss == "stein" else PPO
    else:
        cls = A2C
        kwargs["use_rms_prop"] = args.a2c_optimizer == "rmsprop"
        if args.a2c_optimizer == "adam":
            kwargs["policy_kwargs"]["optimizer_class"] = torch.optim.Adam
            kwargs["policy_kwargs"]["optimizer_kwargs"] = dict(eps=1e-5)
    model = cls("MlpPolicy", env, seed=seed, device="cpu", verbose=0, **kwargs)
    cb = CurveCallback()
    t0 = time.time()
    model.learn(total_timesteps=total_steps, callback=cb)
    train_s = time.time() - t0
    t1 = time.time()
    ev = evaluate(model, spec["env_id"], seed, starts)
    if args.models:
        model.save(os.path.join(args.models, f"{algo}-{spec['env_id']}-s{seed}.zip"))
    eval_s = time.time() - t1
    env.close()
    last = cb.returns[-10:]
    return dict(
        seed=seed,
        eval_returns=ev,
        eval_mean=float(np.mean(ev)),
        train_mean_last10=float(np.mean(last)) if last else None,
        env_steps=int(model.num_timesteps),
        train_s=round(train_s, 2),
        eval_s=round(eval_s, 2),
        curve=dict(global_step=cb.steps, episodic_return=cb.returns, episodic_length=cb.lengths),
        policy_std=dict(global_step=cb.std_steps, std=cb.stds) if cb.stds else None,
    )


def jsonable(x):
    if isinstance(x, dict):
        return {k: jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, type):
        return f"{x.__module__}.{x.__qualname__}"
    return x


def summarise(entry: dict[str, Any]) -> None:
    means = [x["eval_mean"] for x in entry["runs"]]
    entry["eval_mean_over_seeds"] = float(np.mean(means))
    entry["eval_min_over_seeds"] = float(np.min(means))


def merge(paths: list[str], out: str) -> int:
    """Joins fixtures of the same settings run over different seeds (for
    instance in parallel processes) into one, runs sorted by seed. Refuses
    fixtures whose settings or library versions differ, and seeds given twice."""
    merged: dict[str, Any] = {}
    for path in paths:
        with open(path) as f:
            part = json.load(f)
        meta = {k: v for k, v in part["meta"].items() if k not in ("argv", "created")}
        if "meta" not in merged:
            merged["meta"] = dict(meta, merged_from=[])
        elif {k: v for k, v in merged["meta"].items() if k != "merged_from"} != meta:
            raise SystemExit(f"{path}: other versions or evaluation than the first fixture")
        merged["meta"]["merged_from"].append(dict(argv=part["meta"]["argv"], created=part["meta"]["created"]))
        for key, entry in part.items():
            if key == "meta":
                continue
            if key not in merged:
                merged[key] = dict(config=entry["config"], runs=[])
            elif merged[key]["config"] != entry["config"]:
                raise SystemExit(f"{path}: {key} ran with other settings than the first fixture")
            seeds = {r["seed"] for r in merged[key]["runs"]}
            for r in entry["runs"]:
                if r["seed"] in seeds:
                    raise SystemExit(f"{path}: {key} seed {r['seed']} is given twice")
                merged[key]["runs"].append(r)
    for key, entry in merged.items():
        if key != "meta":
            entry["runs"].sort(key=lambda r: r["seed"])
            summarise(entry)
    with open(out + ".tmp", "w") as f:
        json.dump(merged, f)
    os.replace(out + ".tmp", out)
    return 0


def main() -> int:
    if len(sys.argv) > 1 and sys.argv[1] == "merge":
        mp = argparse.ArgumentParser(prog="sb3_reference.py merge", description=merge.__doc__)
        mp.add_argument("--out", required=True)
        mp.add_argument("fixtures", nargs="+")
        margs = mp.parse_args(sys.argv[2:])
        return merge(margs.fixtures, margs.out)
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, nargs="+", default=list(range(10)))
    ap.add_argument("--out", required=True, help="JSON fixture path (rewritten after every run)")
    ap.add_argument("--algos", nargs="+", choices=["ppo", "a2c"], default=["ppo", "a2c"])
    ap.add_argument("--profile", choices=["quick", "paper"], default="quick",
                    help="pg-sanity's profile: PPO 300k (quick) or 500k (paper) steps; A2C 200k either way")
    ap.add_argument("--total-steps", type=int, default=None, help="override every run's budget (smoke tests)")
    ap.add_argument("--ppo-value-loss", choices=["sb3", "stein"], default="sb3")
    ap.add_argument("--a2c-optimizer", choices=["adam", "rmsprop"], default="rmsprop")
    ap.add_argument("--starts", default=os.path.join(os.path.dirname(os.path.abspath(__file__)),
                                                      "..", "fixtures", "evaluation_starts.json"),
                    help="the evaluation's start states (stein-pg's evaluation_starts example)")
    ap.add_argument("--models", default=None, help="folder to keep each trained model in (not part of the fixture)")
    args = ap.parse_args()
    with open(args.starts) as f:
        starts = json.load(f)
    if args.models:
        os.makedirs(args.models, exist_ok=True)

    specs = {"ppo": ("ppo_pendulum", PPO_PENDULUM), "a2c": ("a2c_cartpole", A2C_CARTPOLE)}
    fixture: dict[str, Any] = dict(
        meta=dict(
            script="crates/stein-pg/scripts/sb3_reference.py",
            argv=sys.argv[1:],
            created=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            stable_baselines3=sb3.__version__,
            torch=torch.__version__,
            gymnasium=gym.__version__,
            numpy=np.__version__,
            python=platform.python_version(),
            torch_threads=torch.get_num_threads(),
            evaluation=dict(
                episodes=starts["episodes"],
                stride=starts["stride"],
                first_evaluation_seed=starts["first_evaluation_seed"],
                protocol="mean return of one deterministic episode from each start state stein-envs' "
                         "evaluation resets give the seed (pg-sanity's final_eval), set into Gymnasium's env",
            ),
        )
    )
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    for algo in args.algos:
        key, spec = specs[algo]
        steps = args.total_steps or spec["steps"][args.profile]
        cfg = dict(env_id=spec["env_id"], n_envs=spec["n_envs"], total_steps=steps, **spec["kwargs"])
        if algo == "ppo":
            cfg["value_loss"] = args.ppo_value_loss
            if args.ppo_value_loss == "stein":
                cfg["clip_range_vf"] = "stein-pg: 0.5 * max(unclipped, clipped at +-clip_range)"
        else:
            cfg["optimizer"] = args.a2c_optimizer
        entry = dict(config=jsonable(cfg), runs=[])
        fixture[key] = entry
        for seed in args.seeds:
            r = run_one(algo, spec, seed, steps, starts, args)
            entry["runs"].append(r)
            summarise(entry)
            print(f"{key} seed {seed}: eval {r['eval_mean']:.1f} "
                  f"(train last10 {r['train_mean_last10']}), {r['train_s']:.0f}s train", flush=True)
            tmp = args.out + ".tmp"
            with open(tmp, "w") as f:
                json.dump(fixture, f)
            os.replace(tmp, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
