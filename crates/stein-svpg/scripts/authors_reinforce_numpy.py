"""The SVPG authors' released REINFORCE for one agent, in numpy, on rllab's
Box2D cart-pole swing-up: an implementation apart from this repository's Rust
one, to check what the released code's settings learn.

What it runs, read from `largelymfs/svpg_REINFORCE` (`main_benchmark.py`,
`multi_sampler.py`) and rllab (Duan et al. 2016): a Gaussian MLP policy
100-50-25 tanh with a state-independent log-std starting at 0 (std 1), every
weight matrix Glorot-uniform and every bias 0 (rllab's MLP over lasagne);
actions in [-1, 1] scaled to a force of 10 a N and clipped (rllab's
`normalize`); whole paths of at most 500 steps until the batch holds 5000
samples (rllab's batch sampler); advantages = discounted returns (gamma 0.99)
standardised over the batch (`center_adv`); loss -mean(log pi(a|s) A); one Adam
step per iteration (beta 0.9, 0.999, eps 1e-8). The environment is the pybox2d
rebuild of rllab's `CartpoleSwingupEnv` in stein-envs'
`scripts/rllab_cartpole_box2d.py`, rllab's reset included.

`python3 authors_reinforce_numpy.py [iterations 1000] [adam step 5e-3] [seed 100] [CSV]`
(`--check` tests the backward against finite differences instead; with CSV,
every iteration's `AverageReturn` is also written there, one per line).
`python3 authors_reinforce_numpy.py --peak CSV...` reads such files, one per
agent of one run, and prints the SVPG authors' statistic (their plotting
notebook's): the best agent's `AverageReturn` at each iteration, maximum over
iterations, and each agent's own maximum. With `REDUCED=1` in the
environment it learns on stein-envs' reduced model from the sampled state
instead of on Box2D.
prints, every 50 iterations, the mean undiscounted return of the iteration's
paths (rllab's `AverageReturn` for one agent), how many paths there were and how
many left the track. Needs `pip install box2d numpy`.
"""
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "stein-envs", "scripts"))
from rllab_cartpole_box2d import box2d_step, build, observe, reduced_step, reset_sample, rllab_reset  # noqa: E402

HIDDEN = (100, 50, 25)
BATCH, HORIZON, GAMMA, WORLDS = 5000, 500, 0.99, 10


def glorot(rng, fan_in, fan_out):
    b = np.sqrt(6.0 / (fan_in + fan_out))
    return rng.uniform(-b, b, (fan_in, fan_out))


class Policy:
    def __init__(self, rng):
        sizes = (4,) + HIDDEN + (1,)
        self.params = []
        for i, o in zip(sizes[:-1], sizes[1:]):
            self.params += [glorot(rng, i, o), np.zeros(o)]
        self.params.append(np.zeros(1))  # log-std

    def forward(self, x):
        """The mean and the layers' outputs (for the backward)."""
        hs = [x]
        for k in range(0, len(self.params) - 1, 2):
            z = hs[-1] @ self.params[k] + self.params[k + 1]
            hs.append(np.tanh(z) if k < len(self.params) - 3 else z)
        return hs[-1][:, 0], hs

    def grad_log_prob_weighted(self, obs, act, weight):
        """d/dparams of mean_i weight_i log pi(act_i | obs_i)."""
        mu, hs = self.forward(obs)
        log_std = self.params[-1][0]
        var = np.exp(2 * log_std)
        n = len(act)
        d_mu = weight * (act - mu) / var / n
        d_log_std = np.sum(weight * ((act - mu) ** 2 / var - 1.0)) / n
        grads = [None] * len(self.params)
        delta = d_mu[:, None]
        for k in range(len(self.params) - 3, -1, -2):
            grads[k] = hs[k // 2].T @ delta
            grads[k + 1] = delta.sum(0)
            if k > 0:
                delta = (delta @ self.params[k].T) * (1 - hs[k // 2] ** 2)
        grads[-1] = np.array([d_log_std])
        return grads


class ReducedWorld:
    """The reduced model of stein-envs (`reduced_step`) from the sampled state,
    in place of Box2D (`REDUCED=1` in the environment)."""

    def reset(self, rng):
        self.s = reset_sample(rng)

    def observe(self):
        return self.s

    def step(self, force):
        self.s = reduced_step(self.s, force)
        return self.s


class Box2dWorld:
    def __init__(self):
        self.w = build()

    def reset(self, rng):
        rllab_reset(*self.w, reset_sample(rng))

    def observe(self):
        return observe(self.w[1], self.w[2])

    def step(self, force):
        world, cart, pole, _ = self.w
        return box2d_step(world, cart, pole, force)


def sample_paths(policy, worlds, rng):
    """Whole paths until the batch holds BATCH samples (rllab's sampler)."""
    paths = []
    live = []
    for w in worlds:
        w.reset(rng)
        live.append({"w": w, "obs": [], "act": [], "rew": [], "done": False})
    while live:
        obs = np.array([p["w"].observe() for p in live])
        mu, _ = policy.forward(obs)
        act = mu + np.exp(policy.params[-1][0]) * rng.standard_normal(len(live))
        nxt = []
        for p, o, a in zip(live, obs, act):
            s = p["w"].step(10.0 * np.clip(a, -1, 1))
            done = abs(s[0]) > 3
            p["obs"].append(o)
            p["act"].append(a)
            p["rew"].append(-100.0 if done else np.cos(s[2]))
            if done or len(p["rew"]) == HORIZON:
                p["done"] = done
                paths.append(p)
                if sum(len(q["rew"]) for q in paths) + sum(len(q["rew"]) for q in live if q is not p) < BATCH:
                    p["w"].reset(rng)
                    nxt.append({"w": p["w"], "obs": [], "act": [], "rew": [], "done": False})
            else:
                nxt.append(p)
        live = nxt
    return paths


def discounted(rew):
    out, g = np.zeros(len(rew)), 0.0
    for t in range(len(rew) - 1, -1, -1):
        g = rew[t] + GAMMA * g
        out[t] = g
    return out


def check_gradient():
    """The backward against central finite differences of the weighted mean
    log-likelihood, at random parameters and data."""
    rng = np.random.default_rng(0)
    policy = Policy(rng)
    policy.params[-1][0] = -0.3
    obs, act, w = rng.normal(size=(7, 4)), rng.normal(size=7), rng.normal(size=7)

    def objective():
        mu, _ = policy.forward(obs)
        log_std = policy.params[-1][0]
        log_prob = -0.5 * ((act - mu) / np.exp(log_std)) ** 2 - log_std - 0.5 * np.log(2 * np.pi)
        return np.mean(w * log_prob)

    grads = policy.grad_log_prob_weighted(obs, act, w)
    worst = 0.0
    for param, grad in zip(policy.params, grads):
        flat = param.reshape(-1)
        for i in rng.choice(flat.size, min(5, flat.size), replace=False):
            old = flat[i]
            flat[i] = old + 1e-6
            up = objective()
            flat[i] = old - 1e-6
            down = objective()
            flat[i] = old
            worst = max(worst, abs((up - down) / 2e-6 - grad.reshape(-1)[i]))
    print("largest |backward - finite difference|: %.2e" % worst)
    assert worst < 1e-6


def peak(files):
    runs = np.array([np.loadtxt(f) for f in files])
    best = runs.max(0)
    print("best agent's AverageReturn per iteration: maximum %.1f at iteration %d" % (best.max(), best.argmax() + 1))
    print("each agent's maximum:", " ".join("%.1f" % r.max() for r in runs))
    print("agents above 300 on some iteration: %d of %d" % (int((runs.max(1) > 300).sum()), len(runs)))


def main():
    if sys.argv[1:2] == ["--check"]:
        check_gradient()
        return
    if sys.argv[1:2] == ["--peak"]:
        peak(sys.argv[2:])
        return
    iterations = int(sys.argv[1]) if len(sys.argv) > 1 else 1000
    lr = float(sys.argv[2]) if len(sys.argv) > 2 else 5e-3
    seed = int(sys.argv[3]) if len(sys.argv) > 3 else 100
    log = open(sys.argv[4], "w") if len(sys.argv) > 4 else None
    rng = np.random.default_rng(seed)
    policy = Policy(rng)
    world = ReducedWorld if os.environ.get("REDUCED") else Box2dWorld
    worlds = [world() for _ in range(WORLDS)]
    m = [np.zeros_like(p) for p in policy.params]
    v = [np.zeros_like(p) for p in policy.params]
    for it in range(1, iterations + 1):
        paths = sample_paths(policy, worlds, rng)
        obs = np.concatenate([np.array(p["obs"]) for p in paths])
        act = np.concatenate([np.array(p["act"]) for p in paths])
        adv = np.concatenate([discounted(p["rew"]) for p in paths])
        adv = (adv - adv.mean()) / (adv.std() + 1e-8)
        grads = policy.grad_log_prob_weighted(obs, act, adv)  # ascent direction
        for k, g in enumerate(grads):
            m[k] = 0.9 * m[k] + 0.1 * g
            v[k] = 0.999 * v[k] + 0.001 * g * g
            mh, vh = m[k] / (1 - 0.9 ** it), v[k] / (1 - 0.999 ** it)
            policy.params[k] += lr * mh / (np.sqrt(vh) + 1e-8)
        returns = [sum(p["rew"]) for p in paths]
        if log:
            log.write("%.4f\n" % np.mean(returns))
            log.flush()
        if it % 50 == 0 or it == iterations:
            print("iteration %d: AverageReturn %.1f, MaxReturn %.1f, %d paths, %d left the track, log-std %.2f"
                  % (it, np.mean(returns), np.max(returns), len(paths), sum(p["done"] for p in paths),
                     policy.params[-1][0]), flush=True)


if __name__ == "__main__":
    main()
