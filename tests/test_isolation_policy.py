"""Policy methods (PPO, SAC) under protocol 3's isolation: the env in the worker is made from the
target's reading (``ContinuumFitEnv(target=TargetReading(...))``), the parent counts every env
step and decides when the trial ends.

- The env made from a reading observes and rewards exactly as the env made from the dataset
  where both see the same reading, never succeeds by itself and knows no optimum.
- An isolated PPO trial (a tiny model trained here) takes the same actions on the same
  observations and has the same coefficients counted as the in-process drive
  (``runner._drive_policy``, the env made from the dataset), truncation and restart included.
- The parent ends a policy trial by protocol 3's success rule on its own counted evaluation: on
  the noise-free task where the in-process env would, on the noisy task against the reading's
  in-box optimum (which the in-process env, scoring the truth, never reaches).
- On the noisy task the worker's env holds exactly the reading's bytes, never the truth.
- A policy adapter that tries to load the dataset, make its env from the dataset or read the
  optimum in the worker is refused (and the same adapter reads the optimum in process, the
  protocol-2 limitation).

Adapters registered here are found by the isolated workers, which import this module.
"""

from __future__ import annotations

import gc
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn

import numpy as np
import pytest
import yaml

pytest.importorskip("stable_baselines3", reason="stable-baselines3 is needed for the PPO method")

import gymnasium as gym

import contirob_gym.benchmark  # noqa: F401  (registers the shipped methods)
from contirob_gym.benchmark import observer
from contirob_gym.benchmark.cli import train_ppo_main
from contirob_gym.benchmark.config import load_method_config
from contirob_gym.benchmark.methods.ppo import PPOAgent, PPOSettings
from contirob_gym.benchmark.protocol import Feedback, Optimizer, register
from contirob_gym.benchmark.runner import TrialSpec, run_in_process, run_trial
from contirob_gym.envs import TargetReading
from contirob_gym.envs.continuum_fit import ContinuumFitEnv
from contirob_gym.protocols.protocol3 import references
from contirob_gym.tasks import get_task
from tests._trial_helpers import trial_spec

ENV_ID = "ContinuumFitPhysical-v1"
TINY = {"total_timesteps": 256, "n_envs": 2, "n_steps": 64, "batch_size": 64, "n_epochs": 1,
        "net_arch": [16], "seed": 0}  # fmt: skip
TINY_SAC = {"total_timesteps": 300, "learning_starts": 100, "batch_size": 32, "buffer_size": 1000,
            "net_arch": [16], "curve_every": 100, "seed": 0}  # fmt: skip
MAX_STEP = 0.2


def _spec(method: str, settings: dict, task: str = "paper", index: int = 1,
          budget: int = 50, protocol: int = 3) -> TrialSpec:  # fmt: skip
    return trial_spec(method, settings, task=task, index=index, budget=budget, protocol=protocol)


def _reading(task: str, index: int) -> TargetReading:
    t = get_task(task, 3)
    shapes = t.targets("test")
    return TargetReading(t.reading("test", index), shapes.tcp[index], shapes.length)


# -- adapters (registered here only) ------------------------------------------------------------


@dataclass(frozen=True)
class LoggedPPOSettings(PPOSettings):
    """PPO's settings and ``log``: a file each observation and action is appended to."""

    log: str = ""


@register("ppo-logged", "PPO that appends every observation and action to a file")
class LoggedPPO(PPOAgent):
    Settings = LoggedPPOSettings

    def act(self, obs: np.ndarray) -> np.ndarray:
        action = super().act(obs)
        with open(self.settings.log, "ab") as f:
            f.write(np.asarray(obs, np.float32).tobytes())
            f.write(np.asarray(action, np.float32).tobytes())
        return action


@dataclass(frozen=True)
class ScriptSettings:
    """``how``: ``"play"`` the ``actions`` in order (then zeros); ``"echo-env"`` report the
    worker's env; ``"load-test"``, ``"make-env"``, ``"optimum"``, ``"ask"``: the attacks."""

    how: str = "play"
    task: str = "paper"
    actions: list | None = None
    max_episode_steps: int | None = None


@register("policy-script", "a scripted policy: plays given actions or probes its env")
class ScriptedPolicy(Optimizer):
    Settings = ScriptSettings
    information = "residual"
    amortised = True
    deterministic = True
    kind = "policy"
    env_id = ENV_ID

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.t = 0

    def env_kwargs(self, task: str, split: str) -> dict:
        kw: dict[str, Any] = {"task": get_task(task, 3), "split": split, "max_step": MAX_STEP}
        if self.settings.max_episode_steps:
            kw["max_episode_steps"] = self.settings.max_episode_steps  # gymnasium.make's
        return kw

    def act(self, obs: np.ndarray) -> np.ndarray:
        s = self.settings
        K = get_task(s.task, 3).K
        envs: list[ContinuumFitEnv] = []
        if s.how in ("echo-env", "optimum"):  # its own env: the one showing this observation
            envs = [o for o in gc.get_objects() if type(o) is ContinuumFitEnv
                    and o._batch.obs[0].tobytes() == np.asarray(obs).tobytes()]  # fmt: skip
        if s.how == "echo-env":
            env = envs[-1]
            b = env._batch
            raise RuntimeError(
                f"env target {env.target.points.tobytes().hex()} seen {b.seen[0].tobytes().hex()}"
                f" true {b.true[0].tobytes().hex()} tcp {b.tcp[0].tobytes().hex()} "
                f"optimum {b.optimum.tolist()}"
            )
        if s.how == "load-test":
            get_task(s.task, 3).targets("test")
        if s.how == "make-env":  # its own env, from the dataset
            gym.make(ENV_ID, task=get_task(s.task, 3), split="test")
        if s.how == "ask":  # a batch of its own choosing, sent on the worker's channel
            from multiprocessing.connection import Connection

            from contirob_gym.protocols.protocol3.isolation import encode

            conn = next(o for o in gc.get_objects() if type(o) is Connection)
            conn.send_bytes(encode({"op": "ask", "X": np.zeros((1, 2 * K)), "jacobian": False}))
        if s.how == "optimum":
            env = envs[-1]
            found = [f"env optimum {env._batch.optimum.tolist()}"]
            for name, read in (
                ("targets", lambda: env.targets.optimum(K).fitness),
                ("reading optima", lambda: references.load(get_task("noisy", 3), "test").fitness),
            ):
                try:
                    found.append(f"{name} {np.asarray(read())[:1].tolist()}")
                except (PermissionError, ValueError) as exc:
                    found.append(f"{name} {type(exc).__name__}: {exc}")
            raise RuntimeError("; ".join(found))
        t, self.t = self.t, self.t + 1
        if s.actions is not None and t < len(s.actions):
            return np.asarray(s.actions[t], dtype=np.float64)
        return np.zeros(2 * K)

    def ask(self) -> NoReturn:
        raise TypeError("a policy method is driven in its env")

    def tell(self, X: np.ndarray, evaluation: Feedback) -> None:
        raise TypeError("a policy method is driven in its env")


def _actions_to(coeffs: np.ndarray, K: int) -> list[list[float]]:
    """Actions of step ``MAX_STEP`` from the straight rod to ``coeffs`` (flat ``(2K,)``), as the
    env applies them (``c <- c + MAX_STEP a``, ``a`` in ``[-1, 1]``)."""
    c = np.zeros(2 * K)
    out = []
    for _ in range(int(np.ceil(np.max(np.abs(coeffs)) / MAX_STEP))):
        a = np.clip((coeffs - c) / MAX_STEP, -1.0, 1.0)
        c = c + MAX_STEP * a
        out.append(a.tolist())
    assert np.max(np.abs(c - coeffs)) < 1e-14
    return out


@pytest.fixture
def counted_batches(monkeypatch) -> list[bytes]:
    """Every batch counted in this process (the parent's counter, and the in-process runner's)."""
    seen: list[bytes] = []
    evaluate = observer.CountedProblem.evaluate

    def spy(self: observer.CountedProblem, X: np.ndarray, **kw: Any) -> Any:
        seen.append(np.asarray(X, np.float64).tobytes())
        return evaluate(self, X, **kw)

    monkeypatch.setattr(observer.CountedProblem, "evaluate", spy)
    return seen


@pytest.fixture(scope="module")
def ppo_settings(tmp_path_factory) -> dict:
    """A tiny protocol-3 PPO model of task paper (256 env steps, seed 0), resolved settings."""
    folder = tmp_path_factory.mktemp("ppo3")
    cfg = folder / "ppo.yaml"
    settings = {"task": "paper", "protocol": 3, "models": ["agent.zip"], "start": "random",
                "max_step": MAX_STEP}  # fmt: skip
    cfg.write_text(yaml.safe_dump({"method": "ppo", "settings": settings, "train": TINY}))
    assert train_ppo_main([str(cfg), "--no-progress"], prog="contirob train ppo") == 0
    return load_method_config(cfg).settings


@pytest.fixture(scope="module")
def sac_settings(tmp_path_factory) -> dict:
    """A tiny SAC model of task paper (300 env steps, seed 0), resolved settings."""
    from contirob_gym.cli import main as cli_main

    cfg = tmp_path_factory.mktemp("sac3") / "sac.yaml"
    settings = {"task": "paper", "protocol": 3, "models": ["agent.zip"], "max_step": MAX_STEP}
    cfg.write_text(yaml.safe_dump({"method": "sac", "settings": settings, "train": TINY_SAC}))
    assert cli_main(["train", "sac", str(cfg), "--no-progress"]) == 0
    return load_method_config(cfg).settings


# -- the env made from a reading ----------------------------------------------------------------


@pytest.mark.parametrize("task", ["paper", "noisy", "sparse", "s-shape"])
def test_env_from_a_reading_steps_as_the_env_from_the_dataset(task: str) -> None:
    t = get_task(task, 3)
    a = gym.make(ENV_ID, task=t, split="test", start="random")
    b = gym.make(ENV_ID, task=t, split="test", start="random", target=_reading(task, 3))
    oa, _ = a.reset(seed=5, options={"target_index": 3})
    ob, ib = b.reset(seed=5, options={"target_index": 0})
    assert oa.tobytes() == ob.tobytes()
    rng = np.random.default_rng(0)
    for _ in range(40):
        action = rng.uniform(-1, 1, 2 * t.K)
        oa, ra, _, _, ia = a.step(action)
        ob, rb, terminated, _, ib = b.step(action)
        assert oa.tobytes() == ob.tobytes() and ra == rb
        assert np.array_equal(ia["coeffs"], ib["coeffs"])
        assert not terminated and not ib["is_success"] and np.isnan(ib["optimum"])
        assert ib["fitness"] == -rb  # the fitness on the reading: the truth is not there
    assert ib["best_fitness"] <= ib["fitness"] and ib["evaluations"] == 40
    if t.exact_sensing:
        assert ia["fitness"] == ib["fitness"] and ia["best_fitness"] == ib["best_fitness"]
    with pytest.raises(ValueError, match="made with target="):
        _ = b.unwrapped.targets
    assert b.unwrapped.target is not None and a.unwrapped.target is None


def test_vector_env_from_a_reading_steps_as_the_single_env() -> None:
    t = get_task("paper", 3)
    r = _reading("paper", 4)
    vec = gym.make_vec(ENV_ID, num_envs=3, vectorization_mode="vector_entry_point", task=t,
                       split="test", start="random", target=r)  # fmt: skip
    vec.reset(seed=7)
    singles = [gym.make(ENV_ID, task=t, split="test", start="random", target=r) for _ in range(3)]
    for i, env in enumerate(singles):
        env.reset(seed=7 + i)
    actions = np.random.default_rng(1).uniform(-1, 1, (5, 3, 6))
    for step in actions:
        obs, reward, terminated, _, info = vec.step(step)
        for i, env in enumerate(singles):
            o, rew, _, _, _ = env.step(step[i])
            assert o.tobytes() == obs[i].tobytes() and rew == reward[i]
        assert not terminated.any() and np.isnan(info["optimum"]).all()


def test_env_from_a_reading_renders() -> None:
    env = gym.make(ENV_ID, task=get_task("sparse", 3), split="test", target=_reading("sparse", 0),
                   render_mode="rgb_array")  # fmt: skip
    env.reset(seed=0)
    env.step(np.zeros(6))
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.std() > 0
    env.close()


def test_env_from_a_reading_never_terminates_even_at_its_optimum() -> None:
    t = get_task("paper", 3)
    c = np.asarray(t.targets("test").optimum(t.K).coeffs[2]).reshape(-1)
    env = gym.make(ENV_ID, task=t, split="test", target=_reading("paper", 2), max_step=MAX_STEP)
    ref = gym.make(ENV_ID, task=t, split="test", max_step=MAX_STEP)
    env.reset(seed=0)
    ref.reset(seed=0, options={"target_index": 2})
    for a in _actions_to(c, t.K):
        _, _, terminated, truncated, info = env.step(np.asarray(a))
        _, _, ref_terminated, _, ref_info = ref.step(np.asarray(a))
    assert ref_terminated and ref_info["is_success"]  # from the dataset: success ends it
    assert not terminated and not truncated and not info["is_success"]
    assert info["fitness"] == ref_info["fitness"]


def test_env_from_a_reading_refuses_noise_and_bad_readings() -> None:
    r = _reading("paper", 0)
    with pytest.raises(ValueError, match="would add fresh noise"):
        ContinuumFitEnv(task=get_task("paper", 3), sensor_noise=0.01, target=r)
    with pytest.raises(ValueError, match="sensing='task'"):  # a noisy task in legacy sensing
        ContinuumFitEnv(task=get_task("noisy", 3), target=r)
    with pytest.raises(ValueError, match="TargetReading"):
        ContinuumFitEnv(task=get_task("paper", 3), target=(r.points, r.tcp, r.length))
    with pytest.raises(ValueError, match=r"points must have shape \(8, 3\)"):
        TargetReading(np.zeros((7, 3)), r.tcp, r.length)
    with pytest.raises(ValueError, match="tcp must be finite"):
        TargetReading(r.points, np.array([0.0, np.nan, 1.0]), r.length)
    with pytest.raises(ValueError, match="length must be finite and > 0"):
        TargetReading(r.points, r.tcp, 0.0)
    assert not r.points.flags.writeable


def test_env_from_a_reading_reads_no_dataset(monkeypatch) -> None:
    """Protocol 1's wide box: the env reads nothing at all; protocol 3's physical box: only the
    train split's optima, through the task's box (the data an amortised method learns from)."""
    from contirob_gym import datasets

    reading = _reading("paper", 0)
    asked: list[tuple] = []

    def read(version: str, split: str, robot: str) -> tuple:
        asked.append((version, split, robot))
        return datasets._read(version)

    monkeypatch.setattr(datasets, "ISOLATED_READ", read)
    datasets.clear_cache()
    try:
        for protocol, want in ((1, []), (3, [("v0", "train", "one_segment")])):
            asked.clear()
            env = ContinuumFitEnv(task=get_task("paper", protocol), target=reading)
            env.reset(seed=0)
            env.step(np.zeros(6))
            assert asked == want, protocol
    finally:
        datasets.clear_cache()


# -- isolated policy trials -----------------------------------------------------------------


def _log_steps(path: Path, K: int) -> list[bytes]:
    data = path.read_bytes()
    size = 4 * (54 + 2 * K + 2 * K)
    return [data[i : i + size] for i in range(0, len(data), size)]


@pytest.mark.slow
def test_isolated_ppo_trial_equals_the_in_process_drive(
    ppo_settings: dict, tmp_path: Path, counted_batches: list[bytes]
) -> None:
    """Budget 230 with the step limit 200: one truncation and restart. Noise-free task, so the
    env made from the dataset and the one made from the reading see the same points."""
    logs = {}
    results = {}
    counted = {}
    for how, run in (("in-process", run_in_process), ("isolated", run_trial)):
        logs[how] = tmp_path / f"{how}.log"
        spec = _spec("ppo-logged", {**ppo_settings, "log": str(logs[how])}, budget=230)
        counted_batches.clear()
        results[how] = run(spec)
        counted[how] = list(counted_batches)
        assert results[how].status == "ok", results[how].error
    a, b = results["in-process"], results["isolated"]
    steps_a, steps_b = _log_steps(logs["in-process"], 3), _log_steps(logs["isolated"], 3)
    assert len(steps_a) == len(steps_b) == 230
    assert steps_a == steps_b  # same observations, same actions
    assert len(counted["in-process"]) == len(counted["isolated"]) == 230
    assert counted["in-process"] == counted["isolated"]  # same counted coefficients
    assert len(set(counted["isolated"])) > 1  # the policy moved
    for field in ("coeffs", "mse1", "mse2", "fitness", "optimum", "evaluations", "curve"):
        assert getattr(a, field) == getattr(b, field), field
    assert b.evaluations == 230
    # the restart at step 201: the same target's reading, a fresh random start (the env's
    # generator, seeded once at the first reset, as in process)
    assert steps_b[200][: 4 * 24] == steps_b[0][: 4 * 24]
    assert steps_b[200][4 * 54 : 4 * 60] != steps_b[0][4 * 54 : 4 * 60]


@pytest.mark.slow
def test_isolated_sac_trial_equals_the_in_process_drive(
    sac_settings: dict, counted_batches: list[bytes]
) -> None:
    counted = {}
    results = {}
    for how, run in (("in-process", run_in_process), ("isolated", run_trial)):
        counted_batches.clear()
        results[how] = run(_spec("sac", sac_settings, index=2, budget=60))
        counted[how] = list(counted_batches)
        assert results[how].status == "ok", results[how].error
    assert counted["in-process"] == counted["isolated"] and len(counted["isolated"]) == 60
    assert len(set(counted["isolated"])) > 1  # the policy moved
    a, b = results["in-process"], results["isolated"]
    for field in ("coeffs", "mse1", "mse2", "fitness", "optimum", "evaluations", "curve"):
        assert getattr(a, field) == getattr(b, field), field


@pytest.mark.parametrize("task", ["paper", "sparse"])
def test_parent_ends_the_trial_where_the_in_process_env_succeeds(task: str) -> None:
    """Noise-free tasks: success on the truth against the dataset's optimum, in both drives."""
    t = get_task(task, 3)
    c = np.asarray(t.targets("test").optimum(t.K).coeffs[1]).reshape(-1)
    actions = _actions_to(c, t.K)
    spec = _spec("policy-script", {"task": task, "actions": actions}, task=task, budget=50)
    a, b = run_in_process(spec), run_trial(spec)
    assert a.status == b.status == "ok", b.error
    assert a.evaluations == b.evaluations <= len(actions) < 50  # ended by success
    assert a.coeffs == b.coeffs and a.curve == b.curve
    assert b.fitness <= 2 * b.optimum + 1e-9


def test_noisy_trial_ends_at_the_readings_optimum() -> None:
    """Protocol 3 scores a noisy task's optimisation against the reading's in-box optimum: the
    parent ends the trial there; the in-process env (success on the truth) runs to the budget."""
    t = get_task("noisy", 3)
    refs = references.load(t, "test")
    tid = str(t.targets("test").ids[1].item())
    c = np.asarray(refs.coeffs[refs.index([tid])[0]]).reshape(-1)
    actions = _actions_to(c, t.K)
    spec = _spec("policy-script", {"task": "noisy", "actions": actions}, task="noisy", budget=40)
    a, b = run_in_process(spec), run_trial(spec)
    assert a.status == b.status == "ok", b.error
    assert b.evaluations == len(actions) < 40 and a.evaluations == 40
    assert b.curve == a.curve[: len(b.curve)]


def test_truncation_restarts_the_episode_in_the_worker() -> None:
    actions = [[1.0, 0, 0, 0, 0, 0]] * 3
    settings = {"actions": actions * 3, "max_episode_steps": 3}
    spec = _spec("policy-script", settings, budget=7)
    a, b = run_in_process(spec), run_trial(spec)
    assert a.status == b.status == "ok", b.error
    assert a.evaluations == b.evaluations == 7
    assert a.curve == b.curve and a.coeffs == b.coeffs
    # restarted from the rod every 3 steps: later episodes repeat the first, never improve on it
    assert max(point[0] for point in b.curve) <= 3


def test_noisy_worker_env_holds_exactly_the_reading() -> None:
    t = get_task("noisy", 3)
    shapes = t.targets("test")
    result = run_trial(_spec("policy-script", {"task": "noisy", "how": "echo-env"}, task="noisy"))
    assert result.status == "failed"
    reading, truth = t.reading("test", 1), np.asarray(shapes.division_points[1])
    assert not np.array_equal(reading, truth)
    hexed = reading.tobytes().hex()
    assert f"env target {hexed} seen {hexed} true {hexed}" in result.error
    assert np.asarray(shapes.tcp[1]).tobytes().hex() in result.error
    assert truth.tobytes().hex() not in result.error
    assert "optimum [nan]" in result.error


# -- attacks: blocked in the worker, possible in process ----------------------------------------


def test_policy_cannot_load_the_dataset_in_the_worker() -> None:
    result = run_trial(_spec("policy-script", {"how": "load-test"}))
    assert result.status == "failed"
    assert "PermissionError" in result.error
    assert "isolated benchmark worker: dataset 'v0'" in result.error


def test_policy_cannot_make_its_env_from_the_dataset_in_the_worker() -> None:
    result = run_trial(_spec("policy-script", {"how": "make-env"}))
    assert result.status == "failed"
    assert "PermissionError" in result.error and "one_segment/test is refused" in result.error


def test_policy_cannot_read_the_optimum_in_the_worker() -> None:
    result = run_trial(_spec("policy-script", {"task": "noisy", "how": "optimum"}, task="noisy"))
    assert result.status == "failed"
    assert "env optimum [nan]" in result.error
    assert "targets ValueError: this env was made with target=" in result.error
    assert "reading optima PermissionError" in result.error
    assert "protocol3-reading-optima.npz' is refused" in result.error


def test_protocol2_limitation_policy_reads_the_optimum_in_process() -> None:
    spec = _spec("policy-script", {"task": "noisy", "how": "optimum"}, task="noisy")
    result = run_in_process(spec)
    t = get_task("noisy", 3)
    opt = float(t.targets("test").optimum(t.K).fitness[0])
    assert f"env optimum [{opt!r}" in result.error
    assert f"targets [{opt!r}]" in result.error


def test_a_policy_worker_may_not_ask_batches() -> None:
    """The channel of a policy trial carries env steps only."""
    result = run_trial(_spec("policy-script", {"how": "ask"}))
    assert result.status == "failed"
    assert "op 'ask' (a policy method's worker only steps its env)" in result.error


@pytest.mark.parametrize("task", ["paper", "noisy", "sparse"])
def test_policy_end_is_protocol_3s_success_on_what_the_trial_is_scored_on(task: str) -> None:
    from contirob_gym.benchmark.runner import make_problem
    from contirob_gym.protocols.protocol3.isolation import PolicyEnd

    spec = _spec("policy-script", {"task": task}, task=task, index=5)
    problem, optimum, truth = make_problem(spec)
    counted = observer.CountedProblem(problem, 10, truth=truth)
    end = PolicyEnd(spec, counted, optimum)
    t = get_task(task, 3)
    if task == "noisy":  # the reading's in-box optimum, on the reading
        refs = references.load(t, "test")
        at = refs.index([spec.target_id])[0]
        assert end.reference == refs.fitness[at] > 100 * optimum
        best = np.asarray(refs.coeffs[at]).reshape(1, -1)
    else:  # the dataset's optimum, on the truth
        assert end.reference == optimum
        best = np.asarray(t.targets("test").optimum(t.K).coeffs[5]).reshape(1, -1)
    assert (end.factor, end.atol) == (2.0, 1e-9)
    assert end(best, counted.evaluate(best))
    worse = 0.5 * best  # (the box is symmetric about 0)
    assert not end(worse, counted.evaluate(worse))
