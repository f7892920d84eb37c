#!/usr/bin/env python3
"""Record Gymnasium reference trajectories for the stein-envs replay tests.

Usage (from the crate root, crates/stein-envs):

    python3 -m venv /tmp/gymvenv && /tmp/gymvenv/bin/pip install gymnasium numpy
    /tmp/gymvenv/bin/python scripts/gen_fixtures.py

writes tests/fixtures/<env>.json for CartPole-v1, Pendulum-v1,
MountainCarContinuous-v0 and Acrobot-v1; tests/gymnasium_fixtures.rs replays them.

Protocol (the same for every env):
* Each env has 4 runs of 200 steps. A run is a sequence of segments. A segment
  starts with `env.reset(seed=...)` on the env built by `gym.make` (so the TimeLimit
  wrapper's counter restarts), then sets `env.unwrapped.state` explicitly to a start
  state recorded in the fixture, then applies recorded actions until the episode
  terminates or is truncated or the run's 200 steps are used up. When a segment ends
  early, the next segment starts from a new explicit state (we stop at termination;
  stepping a terminated env is undefined in Gymnasium and an error in stein-envs).
* Actions are random from a seeded numpy Generator, sometimes mixed with a simple
  controller so that episodes also terminate (MountainCar, Acrobot) or last long
  (CartPole). Continuous actions are float32 and partly outside the action space,
  to exercise Gymnasium's clipping.
* Recorded per step: the action, `env.unwrapped.state` after the step, the
  observation, reward, terminated and truncated. Floats are written with Python's
  repr (shortest round trip of the double; float32 values are widened exactly).
"""

import json
import os
import sys

import gymnasium as gym
import numpy as np

STEPS_PER_RUN = 200
RUNS = 4
OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests", "fixtures")


def f(x):
    return float(x)


def cartpole_start(rng, run):
    return np.array(rng.uniform(-0.15, 0.15, size=4), dtype=np.float64)


def cartpole_action(rng, run, state):
    x, xd, th, thd = state
    if run >= 2 and rng.uniform() < 0.85:
        # A PD balance controller keeps episodes long.
        return int(th + 0.5 * thd + 0.05 * x + 0.1 * xd > 0)
    return int(rng.integers(0, 2))


def pendulum_start(rng, run):
    return np.array([rng.uniform(-np.pi, np.pi), rng.uniform(-1.0, 1.0)], dtype=np.float64)


def pendulum_action(rng, run, state):
    return np.array([rng.uniform(-2.5, 2.5)], dtype=np.float32)


def mountaincar_start(rng, run):
    if run == 0:
        # Exactly what reset produces: a float64 position and velocity 0.
        return np.array([rng.uniform(-0.6, -0.4), 0])
    # What a step produces: float32 values.
    return np.array([rng.uniform(-1.1, 0.4), rng.uniform(-0.05, 0.05)], dtype=np.float32)


def mountaincar_action(rng, run, state):
    if run >= 1 and rng.uniform() < 0.8:
        # Pump energy: push along the velocity (reaches the goal within 200 steps).
        a = np.sign(state[1]) * rng.uniform(0.7, 1.3) if state[1] != 0 else 1.0
        return np.array([a], dtype=np.float32)
    return np.array([rng.uniform(-1.3, 1.3)], dtype=np.float32)


def acrobot_start(rng, run):
    if run == 0:
        # What reset produces: float32 values.
        return rng.uniform(-0.1, 0.1, size=4).astype(np.float32)
    return np.array(
        [rng.uniform(-np.pi, np.pi), rng.uniform(-np.pi, np.pi), rng.uniform(-3, 3), rng.uniform(-5, 5)],
        dtype=np.float64,
    )


def acrobot_action(rng, run, state):
    if run >= 1 and rng.uniform() < 0.8:
        # Pump energy with the elbow: torque along the first link's velocity.
        return 2 if state[2] > 0 else 0
    return int(rng.integers(0, 3))


ENVS = [
    ("CartPole-v1", cartpole_start, cartpole_action),
    ("Pendulum-v1", pendulum_start, pendulum_action),
    ("MountainCarContinuous-v0", mountaincar_start, mountaincar_action),
    ("Acrobot-v1", acrobot_start, acrobot_action),
]


def record(name, start_fn, action_fn, env_index):
    env = gym.make(name)
    segments = []
    for run in range(RUNS):
        rng = np.random.default_rng(1000 * env_index + run)
        left = STEPS_PER_RUN
        while left > 0:
            env.reset(seed=int(rng.integers(0, 2**31)))
            start = start_fn(rng, run)
            env.unwrapped.state = start.copy()
            seg = {
                "run": run,
                "start": [f(v) for v in start],
                "actions": [],
                "states": [],
                "obs": [],
                "rewards": [],
                "terminated": [],
                "truncated": [],
            }
            while left > 0:
                action = action_fn(rng, run, np.asarray(env.unwrapped.state, dtype=np.float64))
                obs, reward, terminated, truncated, _ = env.step(action)
                left -= 1
                if isinstance(action, np.ndarray):
                    seg["actions"].append([f(v) for v in action])
                else:
                    seg["actions"].append(int(action))
                seg["states"].append([f(v) for v in env.unwrapped.state])
                seg["obs"].append([f(v) for v in obs])
                seg["rewards"].append(f(reward))
                seg["terminated"].append(bool(terminated))
                seg["truncated"].append(bool(truncated))
                if terminated or truncated:
                    break
            segments.append(seg)
    return {
        "env": name,
        "gymnasium": gym.__version__,
        "numpy": np.__version__,
        "max_episode_steps": env.spec.max_episode_steps,
        "steps_per_run": STEPS_PER_RUN,
        "segments": segments,
    }


def main():
    os.makedirs(OUT, exist_ok=True)
    for i, (name, start_fn, action_fn) in enumerate(ENVS):
        data = record(name, start_fn, action_fn, i)
        path = os.path.join(OUT, f"{name}.json")
        with open(path, "w") as fh:
            json.dump(data, fh, separators=(",", ":"))
            fh.write("\n")
        n_term = sum(sum(s["terminated"]) for s in data["segments"])
        n_trunc = sum(sum(s["truncated"]) for s in data["segments"])
        print(
            f"{name}: {len(data['segments'])} segments, {n_term} terminations, "
            f"{n_trunc} truncations, {os.path.getsize(path)} bytes",
            file=sys.stderr,
        )


if __name__ == "__main__":
    main()
