"""Stable-Baselines3's SAC on Pendulum-v1 at rl-zoo's hyperparameters, the
reference beside stein-sql's SAC: per seed, the deterministic evaluation
return every 2,000 steps (10 episodes) and after training (100 episodes),
each episode from the start states stein-envs' evaluation resets give that
seed (crates/stein-pg/fixtures/evaluation_starts.json, as pg-sanity scores
both libraries), and the training episodes' returns.

rl-zoo's `hyperparams/sac.yml` sets, for Pendulum-v1, 20,000 steps and a
learning rate of 1e-3; everything else is SB3's SAC default (256-256 ReLU
networks, buffer 1e6, batch 256, tau 0.005, gamma 0.99, one update per step
after 100 random steps, the entropy coefficient learned towards -|A|).

    pip install stable-baselines3==2.9.2 gymnasium
    python crates/stein-sql/scripts/sb3_sac_pendulum.py --seeds 0-4 --out part0.json
    python crates/stein-sql/scripts/sb3_sac_pendulum.py --seeds 5-9 --out part1.json
    python crates/stein-sql/scripts/sb3_sac_pendulum.py --merge part0.json part1.json \
        --out crates/stein-sql/fixtures/sb3_sac_pendulum.json
"""

import argparse
import json
import os
import sys
import time

import gymnasium
import numpy as np
import stable_baselines3
import torch
from stable_baselines3 import SAC
from stable_baselines3.common.callbacks import BaseCallback

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "..", "stein-pg", "scripts"))
from sb3_reference import evaluate  # noqa: E402  (pg-sanity's evaluation from the shared starts)

ENV = "Pendulum-v1"
ZOO = dict(learning_rate=1e-3)
STEPS = 20_000
EVAL_EVERY = 2_000
CURVE_EPISODES = 10


def starts_of(starts: dict, seed: int, episodes: int) -> dict:
    """`starts` with seed `seed`'s first `episodes` start states only."""
    rows = starts["starts"][ENV][str(seed)][:episodes]
    return dict(starts, starts={ENV: {str(seed): rows}})


class EvalCurve(BaseCallback):
    """The deterministic evaluation every EVAL_EVERY steps, and the training
    episodes' returns."""

    def __init__(self, seed: int, starts: dict):
        super().__init__()
        self.seed_, self.starts = seed, starts_of(starts, seed, CURVE_EPISODES)
        self.eval_steps, self.eval_returns = [], []
        self.train_steps, self.train_returns = [], []

    def _on_step(self) -> bool:
        for info in self.locals.get("infos", []):
            if "episode" in info:
                self.train_steps.append(int(self.num_timesteps))
                self.train_returns.append(float(info["episode"]["r"]))
        if self.num_timesteps % EVAL_EVERY == 0:
            ev = evaluate(self.model, ENV, self.seed_, self.starts)
            self.eval_steps.append(int(self.num_timesteps))
            self.eval_returns.append(float(np.mean(ev)))
        return True


def run(seed: int, starts: dict) -> dict:
    model = SAC("MlpPolicy", ENV, seed=seed, device="cpu", verbose=0, **ZOO)
    cb = EvalCurve(seed, starts)
    t0 = time.time()
    model.learn(total_timesteps=STEPS, callback=cb)
    train_s = time.time() - t0
    final = evaluate(model, ENV, seed, starts)
    return dict(
        seed=seed,
        eval_mean=float(np.mean(final)),
        eval_returns=final,
        curve=dict(global_step=cb.eval_steps, eval_return=cb.eval_returns),
        training=dict(global_step=cb.train_steps, episodic_return=cb.train_returns),
        train_s=round(train_s, 1),
    )


def seed_list(text: str) -> list[int]:
    out = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        out.extend(range(int(a), int(b or a) + 1))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0-9")
    ap.add_argument("--out", required=True)
    ap.add_argument("--merge", nargs="*", help="join these partial fixtures into --out")
    ap.add_argument("--starts", default=os.path.join(HERE, "..", "..", "stein-pg", "fixtures",
                                                     "evaluation_starts.json"))
    ap.add_argument("--threads", type=int, default=1, help="torch's intra-op threads")
    args = ap.parse_args()
    if args.merge:
        parts = [json.load(open(p)) for p in args.merge]
        meta = parts[0]["meta"]
        if any(p["meta"] != meta for p in parts):
            raise SystemExit("the partial fixtures were made with different settings")
        runs = sorted((r for p in parts for r in p["runs"]), key=lambda r: r["seed"])
        seeds = [r["seed"] for r in runs]
        if len(set(seeds)) != len(seeds):
            raise SystemExit(f"a seed appears twice: {seeds}")
        means = [r["eval_mean"] for r in runs]
        out = dict(meta=meta, runs=runs, eval_mean_over_seeds=float(np.mean(means)),
                   eval_sd_over_seeds=float(np.std(means, ddof=1)) if len(means) > 1 else 0.0)
    else:
        torch.set_num_threads(args.threads)
        starts = json.load(open(args.starts))
        runs = [run(s, starts) for s in seed_list(args.seeds)]
        out = dict(meta=dict(env=ENV, steps=STEPS, eval_every=EVAL_EVERY,
                             curve_episodes=CURVE_EPISODES, final_episodes=starts["episodes"],
                             hyperparameters=dict(ZOO, rest="SB3 2.9.2's SAC defaults"),
                             stable_baselines3=stable_baselines3.__version__,
                             torch=torch.__version__, gymnasium=gymnasium.__version__,
                             made_by="python crates/stein-sql/scripts/sb3_sac_pendulum.py"),
                   runs=runs)
    with open(args.out, "w") as f:
        json.dump(out, f, indent=1)
        f.write("\n")


if __name__ == "__main__":
    main()
