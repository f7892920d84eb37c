"""Training from Python: a learning threshold at fixed seeds, the callback,
Ctrl-C, policies acting on numpy observations, saving and loading, bad input."""

import os
import signal
import threading

import numpy as np
import pytest

import steinrl

# A small SVPG over A2C on CartPole-v1 with the released recipe: 4 particles
# of 2 episodes each per iteration. Tuned on seeds 100-111, where the default
# particle's deterministic test return after 150 iterations (10 episodes from
# the run's own evaluation starts) was at least 499.5 (500 on 10 of the 12
# seeds); on seeds 0-3 it is 500 each.
SMALL_SVPG = dict(
    estimator="a2c", preset="released", particles=4, episodes_per_particle=2, iterations=150
)


@pytest.mark.parametrize("seed", [0, 1])
def test_svpg_learns_cartpole(seed):
    run = steinrl.svpg.train("steinrl/CartPole-v1", seed=seed, **SMALL_SVPG)
    assert not run.stopped and len(run.history) == 150
    assert run.policy.particles == 4 and run.policy.algorithm == "svpg"
    test = run.policy.evaluate(10)
    # Ours, below CartPole-v1's 475 "solved" threshold so that one late
    # wobble does not fail the test: the policy balances for most of the
    # 500 steps of every test episode.
    assert test[run.policy.best_particle] >= 400.0, test
    # The metrics carry what the paper's Fig. 2 plots and the kernel's figures.
    last = run.history[-1]
    assert last["iteration"] == 149 and len(last["returns"]) == 4
    assert last["best_return"] == max(last["returns"])
    assert last["bandwidth"] > 0.0 and 0.0 < last["mean_kernel"] <= 1.0


def test_callback_sees_each_iteration_and_can_stop():
    seen = []

    def callback(metrics):
        seen.append(metrics["iteration"])
        return metrics["iteration"] == 2

    run = steinrl.svpg.train("CartPole-v1", **{**SMALL_SVPG, "iterations": 50}, callback=callback)
    assert run.stopped and seen == [0, 1, 2] and len(run.history) == 3
    assert [m["iteration"] for m in run.history] == seen


def test_callback_errors_propagate_and_other_answers_are_type_errors():
    class Boom(Exception):
        pass

    def boom(metrics):
        raise Boom("from the callback")

    with pytest.raises(Boom):
        steinrl.svpg.train("CartPole-v1", **{**SMALL_SVPG, "iterations": 5}, callback=boom)
    with pytest.raises(TypeError, match="True .stop., False or None"):
        steinrl.svpg.train("CartPole-v1", **{**SMALL_SVPG, "iterations": 5}, callback=lambda m: 1)


class CtrlC:
    """Sends this process SIGINT, as Ctrl-C does, every 0.2 s from `after`
    seconds on until the block ends, and raises KeyboardInterrupt for the
    first one only. A single signal can be lost to the run: the interpreter
    handles a pending signal wherever it next runs bytecode, and an object
    finaliser that the collector happens to run from Rust swallows the
    KeyboardInterrupt it raises there. Later signals are ignored, so none
    escapes the `pytest.raises` block."""

    def __init__(self, after):
        self.after, self.done, self.raised = after, threading.Event(), False

    def handler(self, signum, frame):
        if not self.raised:
            self.raised = True
            raise KeyboardInterrupt

    def send(self):
        if self.done.wait(self.after):
            return
        while not self.done.is_set():
            os.kill(os.getpid(), signal.SIGINT)
            self.done.wait(0.2)

    def __enter__(self):
        self.old = signal.signal(signal.SIGINT, self.handler)
        self.thread = threading.Thread(target=self.send)
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.done.set()
        self.thread.join()
        signal.signal(signal.SIGINT, self.old)
        return False


@pytest.mark.skipif(not hasattr(signal, "SIGINT"), reason="needs SIGINT")
def test_ctrl_c_interrupts_a_run_in_rust():
    # Far more iterations than the test could wait for: only the interrupt
    # ends these runs. The signal arrives while Rust runs detached from the
    # interpreter and is raised at the next iteration's (SQL: episode's) end.
    with CtrlC(after=0.5):
        with pytest.raises(KeyboardInterrupt):
            steinrl.svpg.train("CartPole-v1", **{**SMALL_SVPG, "iterations": 10**9})
    with CtrlC(after=0.5):
        with pytest.raises(KeyboardInterrupt):
            steinrl.sql.train("Pendulum-v1", steps=10**9)


def test_policies_act_on_numpy_and_round_trip_through_checkpoints(tmp_path):
    run = steinrl.svpg.train("CartPole-v1", **{**SMALL_SVPG, "iterations": 3})
    policy = run.policy
    obs, _ = steinrl.make("CartPole-v1").reset(seed=0)
    a = policy.act(obs)
    assert a.shape == () and a.dtype == np.int64 and 0 <= int(a) < 2
    batch = np.random.default_rng(0).normal(size=(7, 4))
    actions = policy.act(batch)
    assert actions.shape == (7,)
    for i in range(policy.particles):
        single = [int(policy.act(row, particle=i)) for row in batch]
        assert single == list(policy.act(batch, particle=i))
    path = tmp_path / "svpg.safetensors"
    policy.save(str(path))
    loaded = steinrl.load_policy(path)
    assert loaded.recipe_json == policy.recipe_json
    assert loaded.best_particle == policy.best_particle
    for i in range(policy.particles):
        np.testing.assert_array_equal(loaded.act(batch, particle=i), policy.act(batch, particle=i))
    assert loaded.evaluate(3, seed=5) == policy.evaluate(3, seed=5)


def test_continuous_policies_act_inside_the_box(tmp_path):
    run = steinrl.svpg.train(
        "Pendulum-v1", estimator="reinforce", particles=2, episodes_per_particle=1, iterations=2
    )
    obs = np.random.default_rng(1).normal(size=(50, 3)).astype(np.float32)
    for deterministic in (True, False):
        a = run.policy.act(obs, deterministic=deterministic)
        assert a.shape == (50, 1) and a.dtype == np.float32
        assert np.all(np.abs(a) <= 2.0)
    assert run.policy.act(obs[0]).shape == (1,)


def test_soft_q_learning_trains_stops_and_round_trips(tmp_path):
    episodes = []

    def callback(metrics):
        episodes.append((metrics["global_step"], metrics["episode_return"]))
        return len(episodes) == 6

    run = steinrl.sql.train("steinrl/Pendulum-v1", steps=5000, eval_episodes=2, callback=callback)
    # Pendulum-v1's episodes are 200 steps; the first 1000 are the warm-up.
    assert run.stopped and [s for s, _ in episodes] == [200 * k for k in range(1, 7)]
    assert run.history[-1]["updates"] > 0 and "losses/q_loss" in run.history[-1]
    assert np.isfinite(run.final_return) and -16.3 * 200 <= run.final_return <= 0.0
    # Before any action is drawn, the trained policy's draws are those of a
    # fresh one of its seed (0).
    trained_test = run.policy.evaluate(2, seed=9)
    obs = np.random.default_rng(2).normal(size=(20, 3))
    a = run.policy.act(obs)
    assert a.shape == (20, 1) and np.all(np.abs(a) <= 2.0)
    with pytest.raises(ValueError, match="no mode"):
        run.policy.act(obs, deterministic=True)
    path = tmp_path / "sql.safetensors"
    run.policy.save(str(path))
    a1 = steinrl.load_policy(path, seed=3).act(obs)
    a2 = steinrl.load_policy(path, seed=3).act(obs)
    np.testing.assert_array_equal(a1, a2)
    # The sampler's parameters came back: the loaded policy's evaluation is the
    # trained one's, on the same episodes and draws.
    assert steinrl.load_policy(path, seed=0).evaluate(2, seed=9) == trained_test


@pytest.mark.parametrize("preset", ["ppo_si", "a2c_sil"])
def test_self_imitation_trains_and_round_trips(preset, tmp_path):
    run = steinrl.sidp.train("CartPole-v1", preset=preset, particles=2, steps=2048)
    assert run.history[-1]["global_step"] >= 2048 and run.policy.particles == 2
    path = tmp_path / "sidp.safetensors"
    run.policy.save(str(path))
    obs = np.random.default_rng(3).normal(size=(9, 4))
    for i in range(2):
        np.testing.assert_array_equal(
            steinrl.load_policy(path).act(obs, particle=i), run.policy.act(obs, particle=i)
        )


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(estimator="ppo"), "unknown variant `ppo`"),
        (dict(method="stein"), "unknown variant `stein`"),
        (dict(preset="fast"), "unknown variant `fast`"),
        (dict(particles=1), "particle"),
        (dict(alpha=-1.0), "alpha"),
        (dict(iterations=0), "iterations"),
        (dict(policy_lr=float("nan")), "lr"),
        (dict(particles=-1), "non-negative integer, got -1"),
        (dict(iterations=-3), "non-negative integer, got -3"),
    ],
)
def test_bad_svpg_settings_are_value_errors(kwargs, match):
    with pytest.raises(ValueError, match=match):
        steinrl.svpg.train("CartPole-v1", **{**SMALL_SVPG, "iterations": 1, **kwargs})


def test_bad_training_input_is_a_clear_exception(tmp_path):
    with pytest.raises(ValueError, match="NoSuchEnv"):
        steinrl.svpg.train("NoSuchEnv-v0", iterations=1)
    with pytest.raises(ValueError, match="continuous actions"):
        steinrl.sql.train("CartPole-v1", steps=10)
    with pytest.raises(ValueError, match="unknown variant `huge`"):
        steinrl.sql.train("Pendulum-v1", size="huge", steps=10)
    with pytest.raises(ValueError, match="unknown variant `ppo`"):
        steinrl.sidp.train("CartPole-v1", preset="ppo", steps=10)
    with pytest.raises(ValueError):
        steinrl.sidp.train("CartPole-v1", particles=0, steps=10)
    with pytest.raises(ValueError, match="seed"):
        steinrl.svpg.train("CartPole-v1", seed=-1, iterations=1)
    with pytest.raises(TypeError, match="non-negative integer, got float"):
        steinrl.svpg.train("CartPole-v1", particles=2.5, iterations=1)
    with pytest.raises(ValueError, match="non-negative integer"):
        steinrl.sql.train("Pendulum-v1", steps=-5)
    with pytest.raises(ValueError, match="non-negative integer"):
        steinrl.sidp.train("CartPole-v1", envs=-1, steps=10)
    policy = steinrl.svpg.train("CartPole-v1", **{**SMALL_SVPG, "iterations": 1}).policy
    with pytest.raises(ValueError, match=r"shape \(4,\) or \(B, 4\)"):
        policy.act(np.zeros(3))
    with pytest.raises(ValueError, match="non-finite"):
        policy.act(np.array([0.0, np.nan, 0.0, 0.0]))
    with pytest.raises(TypeError, match="float32 or float64"):
        policy.act(np.zeros(4, dtype=np.int32))
    with pytest.raises(ValueError, match="particle 4 of a policy of 4"):
        policy.act(np.zeros(4), particle=4)
    with pytest.raises(ValueError, match="non-negative integer"):
        policy.act(np.zeros(4), particle=-1)
    with pytest.raises(ValueError, match="non-negative integer"):
        policy.evaluate(-1)
    with pytest.raises(ValueError, match="at least 1"):
        policy.evaluate(0)
    with pytest.raises(OSError):
        steinrl.load_policy(tmp_path / "missing.safetensors")
    not_a_policy = tmp_path / "other.safetensors"
    not_a_policy.write_bytes(b"\x08\x00\x00\x00\x00\x00\x00\x00{}      ")
    with pytest.raises(ValueError, match="not a steinrl policy"):
        steinrl.load_policy(not_a_policy)
