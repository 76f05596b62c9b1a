"""The sensing contract (issue 21 §2): every consumer builds from ``Task.sensing`` and refuses
what it cannot honour; nothing cached is shared across tasks that sense differently.

Each seam runs several tasks in ONE process, in an order that would expose a cache keyed without
the sensing: ``helical`` (all eight points) first, then ``sparse`` and ``fewer`` (same dataset,
robot and ``K``, fewer points), then ``helical`` again, and ``noisy`` (noise, all points).
"""

from __future__ import annotations

import dataclasses
import zlib
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import contirob_gym  # noqa: F401  (registers the envs)
from contirob_gym import datasets, scoring
from contirob_gym.benchmark.methods import amortised
from contirob_gym.benchmark.methods._models import file_sha256
from contirob_gym.benchmark.methods.amortised import (
    NearestNeighbourSettings,
    Regressor,
    RegressorSettings,
    shape_features,
)
from contirob_gym.benchmark.problem import SearchSpace, ShapeFitProblem
from contirob_gym.benchmark.runner import TrialSpec, _targets, make_problem, run_trial
from contirob_gym.learned.lookup import build_table
from contirob_gym.tasks import SPARSE_POINTS, Sensing, get_task
from contirob_gym.tracking import StraightTracker, Tracker, track
from contirob_gym.tracking.run import SENSING, sensed_frames

CONFIGS = Path(__file__).resolve().parents[1] / "configs" / "methods"
#: helical first, then the partial-sensing tasks of the same robot and K, then helical again
ORDER = ("helical", "sparse", "fewer", "helical", "noisy")


def _spec(method: str, settings: dict, task: str, index: int, budget: int = 10) -> TrialSpec:
    target = str(_targets(task, "test").ids[index].item())
    return TrialSpec(method, method, settings, task, "test", index, target, 0, budget,
                     (0, 1, index, 0), "t")  # fmt: skip


# -- the value itself ---------------------------------------------------------------------------


def test_task_sensing_values_keys_and_validation():
    helical, sparse, fewer = (get_task(t).sensing for t in ("helical", "sparse", "fewer"))
    noisy, noisy_wide = get_task("noisy").sensing, get_task("noisy-wide").sensing
    assert helical.exact and not helical.partial and helical.model == "none"
    assert sparse.sensed == SPARSE_POINTS and sparse.partial and not sparse.exact
    assert np.array_equal(sparse.mask, np.isin(np.arange(8), SPARSE_POINTS))
    assert noisy.model == "per-target" and noisy.seed == "noisy" and noisy.noise == 0.01
    keys = {s.key for s in (helical, sparse, fewer, noisy, noisy_wide)}
    assert len(keys) == 5  # every sensing its own identity
    assert noisy.inputs_key == noisy_wide.inputs_key  # same distribution, another seed
    assert get_task("paper").sensing == helical and get_task("paper").sensing.key == helical.key
    assert Sensing((7, 2, 5)).key == sparse.key  # stable: sorted, the same in every process
    for bad in ({"sensed": ()}, {"sensed": (8,)}, {"sensed": (1, 1)}, {"noise": 0.1},
                {"noise": 0.01}, {"model": "per-step"}, {"noise": 0.01, "model": "per-target"},
                {"model": "gaussian"}):  # fmt: skip
        with pytest.raises(ValueError):
            Sensing(**bad)


def test_task_reading_is_the_contracts_and_unchanged():
    """Task.reading goes through the contract, with the published arithmetic (bit for bit)."""
    for name in ("noisy", "noisy-wide", "sparse", "helical"):
        task = get_task(name)
        shapes = task.targets("test")
        for i in (0, 7):
            expected = np.array(shapes.division_points[i], dtype=np.float64)
            if task.sensor_noise:
                tid = str(shapes.ids[i].item())
                rng = np.random.default_rng(zlib.crc32(f"{task.name}/test/{tid}".encode()))
                expected = expected + task.sensor_noise * shapes.length * rng.standard_normal(
                    expected.shape
                )
            if task.mask is not None:
                expected[~task.mask] = 0.0
            assert task.reading("test", i).tobytes() == expected.tobytes()


def test_success_rule_is_one_definition():
    assert get_task("sparse").success_rule() == (scoring.SUCCESS_FACTOR, scoring.SUCCESS_ATOL)
    assert get_task("paper", protocol=1).success_rule() == (1.1, 1e-6)
    assert scoring.success_rule(2) == (2.0, 1e-9)
    assert scoring.success_rule(3) == (2.0, 1e-9)  # protocol 3 keeps the rule (its own module)
    with pytest.raises(ValueError, match="unknown protocol"):
        scoring.success_rule(4)


# -- problems and the runner --------------------------------------------------------------------


def test_problem_from_task_and_the_runner_build_the_same_sensed_problem():
    for name in ORDER:
        task = get_task(name)
        spec = _spec("random", {}, name, 4)
        seen, _, truth = make_problem(spec)
        problem = ShapeFitProblem.from_task(task, "test", 4)
        assert problem.sensing == task.sensing
        assert np.array_equal(problem.ideal_points, seen.ideal_points)
        assert np.array_equal(problem.ideal_points, task.reading("test", 4))
        if task.sensing.partial:
            assert np.array_equal(problem.mask, task.sensing.mask)
            assert np.all(problem.ideal_points[~problem.mask] == 0.0)
        else:
            assert problem.mask is None
        full = ShapeFitProblem.from_task(task, "test", 4, truth=True)
        assert full.mask is None
        assert np.array_equal(full.ideal_points, task.targets("test").division_points[4])
        if truth is not None:
            assert np.array_equal(full.ideal_points, truth.ideal_points)
        x = np.zeros((1, 2 * task.K))
        assert problem.evaluate_batch(x).F.tolist() == seen.evaluate_batch(x).F.tolist()
    assert ShapeFitProblem.from_task(get_task("sparse"), "test", 0).mask is not None


# -- amortised: the look-up table and nearest neighbour -----------------------------------------


def test_lookup_tables_are_never_shared_across_sensings():
    datasets.clear_cache()
    tables = {}
    for name in ORDER:
        table = amortised.lookup_table(name)
        task = get_task(name)
        assert table.sensing == task.sensing
        fresh = build_table(name)  # built from scratch, no cache
        assert np.array_equal(table.features, fresh.features)
        points = table.features[:, :24].reshape(-1, 8, 3)
        zero_rows = np.all(points == 0.0, axis=(0, 2))
        assert np.array_equal(zero_rows, ~task.sensing.mask), name
        if name in tables:  # cached per sensing: the same table again
            assert table is tables[name]
        tables[name] = table
    assert tables["helical"] is not tables["sparse"] and tables["sparse"] is not tables["fewer"]


def test_nearest_neighbour_on_each_task_and_refusing_another_sensing():
    for name in ORDER:
        res = run_trial(_spec("nearest-neighbour", dataclasses.asdict(
            NearestNeighbourSettings(task=name)), name, 2, 1))  # fmt: skip
        assert res.status == "ok", res.error
        # the start is the optimum of the train shape nearest to the task's own reading
        task = get_task(name)
        shapes = task.targets("test")
        table = amortised.lookup_table(name)
        feature = shape_features(task.reading("test", 2), shapes.tcp[2], shapes.length)
        row = int(np.argmin(np.sum((table.features - feature) ** 2, axis=1)))
        lo, hi = task.bounds()
        assert np.array_equal(res.coeffs, np.clip(table.coeffs[row], lo, hi))
    for method_task, trial_task in (("helical", "sparse"), ("sparse", "helical"),
                                    ("sparse", "fewer")):  # fmt: skip
        settings = dataclasses.asdict(NearestNeighbourSettings(task=method_task))
        res = run_trial(_spec("nearest-neighbour", settings, trial_task, 2, 1))
        assert res.status == "failed" and "senses differently" in res.error, res.error


# -- amortised: the regressor ---------------------------------------------------------------------


def _models(task: str) -> list[str]:
    return [str(CONFIGS / f"regressor-{task}.seed{i}.pt") for i in range(3)]


def _regressor(setting_task: str, model_task: str) -> Regressor:
    models = _models(model_task)
    settings = RegressorSettings(task=setting_task, models=models,
                                 models_sha256=[file_sha256(m) for m in models])  # fmt: skip
    space = SearchSpace(*get_task(setting_task).bounds())
    return Regressor(space, 20, np.random.SeedSequence(0), settings)


def test_regressor_models_follow_their_tasks_sensing():
    for name in ("helical", "sparse", "fewer", "helical", "noisy"):
        _regressor(name, name)  # a model on its own task
        res = run_trial(_spec("regressor", {"task": name, "models": _models(name)}, name, 3, 1))
        assert res.status == "ok", res.error
    _regressor("noisy-wide", "noisy")  # the same sensing distribution: accepted
    for setting_task, model_task in (("sparse", "helical"), ("helical", "sparse"),
                                     ("fewer", "sparse"), ("noisy", "paper")):  # fmt: skip
        with pytest.raises(ValueError, match="sensing"):
            _regressor(setting_task, model_task)
    # a model configured for its own task, run on a trial that senses other points
    res = run_trial(_spec("regressor", {"task": "helical", "models": _models("helical")},
                          "sparse", 3, 1))  # fmt: skip
    assert res.status == "failed" and "senses differently" in res.error


def test_load_model_hands_out_copies_nobody_can_corrupt():
    path = _models("sparse")[0]
    sha = file_sha256(path)
    a = amortised.load_model(path, sha)
    x_mean = a.x_mean.copy()
    with pytest.raises(ValueError, match="read-only"):
        a.x_mean[0] = 123.0
    a.x_mean.flags.writeable = True  # a caller that insists changes only its own copy
    a.x_mean[0] = 123.0
    a.layers[0][0].flags.writeable = True
    a.layers[0][0][0, 0] = 5.0
    b = amortised.load_model(path, sha)
    assert np.array_equal(b.x_mean, x_mean) and b.x_mean[0] != 123.0
    assert b.layers[0][0][0, 0] != 5.0
    assert not b.x_mean.flags.writeable and not b.layers[0][0].flags.writeable


# -- environments ---------------------------------------------------------------------------------


def _env(task: str, **kw) -> gym.Env:
    return gym.make("ContinuumFit-v1", task=task, split="test", sensing="task", **kw)


def test_env_observes_the_tasks_sensing_and_scores_with_the_leaderboards_rule():
    rng = np.random.default_rng(0)
    for name in ORDER:
        task = get_task(name)
        env = _env(name)
        obs, info = env.reset(seed=1, options={"target_index": 5})
        length = env.unwrapped.targets.length
        reading = task.reading("test", 5)
        assert np.array_equal(obs[:24], (reading / length).astype(np.float32).reshape(-1))
        assert np.all(obs[:24].reshape(8, 3)[~task.sensing.mask] == 0.0)
        problem = ShapeFitProblem.from_task(task, "test", 5)
        factor, atol = scoring.success_rule(2)
        for _ in range(3):
            obs, reward, terminated, _, info = env.step(rng.uniform(-1, 1, 2 * task.K))
            # the observation stays the task's fixed reading, step after step
            assert np.array_equal(obs[:24], (reading / length).astype(np.float32).reshape(-1))
            ev = problem.evaluate_batch(info["coeffs"][None, :])
            assert reward == pytest.approx(-(ev.mse1[0] + ev.mse2[0]), rel=1e-12, abs=1e-15)
            assert terminated == (info["fitness"] <= factor * info["optimum"] + atol)
        assert env.unwrapped._batch.state[0, 4] == factor * info["optimum"] + atol
        env.close()


def test_vector_env_agrees_with_the_single_env_on_each_sensing():
    for name in ("sparse", "noisy", "helical"):
        task = get_task(name)
        vec = gym.make_vec("ContinuumFit-v1", num_envs=2, vectorization_mode="vector_entry_point",
                           task=name, split="test", sensing="task")  # fmt: skip
        single = _env(name)
        vo, _ = vec.reset(seed=3, options={"target_index": 6})
        so, _ = single.reset(seed=3, options={"target_index": 6})
        assert np.array_equal(vo[0], so)
        actions = np.random.default_rng(1).uniform(-1, 1, (4, 2 * task.K))
        for a in actions:
            vo, vr, *_ = vec.step(np.stack([a, a]))
            so, sr, *_ = single.step(a)
            assert np.array_equal(vo[0], so) and vr[0] == sr and vr[1] == sr
        vec.close()
        single.close()


def test_legacy_env_refuses_what_it_cannot_honour_and_keeps_its_ids():
    for name in ("sparse", "fewer"):
        with pytest.raises(ValueError, match="senses only division points"):
            gym.make("ContinuumFit-v1", task=name)
    with pytest.raises(ValueError, match="noise"):
        gym.make("ContinuumFit-v1", task="noisy")  # noise-free unless its sensor_noise
    with pytest.raises(ValueError, match="sensing must be one of"):
        gym.make("ContinuumFit-v1", sensing="exact")
    with pytest.raises(ValueError, match="success rule"):
        _env("paper", success_factor=1.5)
    with pytest.raises(ValueError, match="the noise is task"):
        _env("noisy", sensor_noise=0.02)
    # the registered ids keep their documented rules
    noisy = gym.make("ContinuumFitNoisy-v1")
    assert noisy.unwrapped.config.sensing.model == "per-step"
    assert noisy.unwrapped.config.success_factor == scoring.V1_SUCCESS_FACTOR
    for env_id in ("ContinuumFit-v0", "ContinuumFitNoisy-v0", "ContinuumFit-v1"):
        cfg = gym.make(env_id).unwrapped.config
        assert cfg.sensing_mode == "legacy"
        assert (cfg.success_factor, cfg.success_atol) == (1.1, 1e-6)
    # sensing="task" on protocol 1's task keeps protocol 1's rule
    cfg = gym.make("ContinuumFit-v0", sensing="task").unwrapped.config
    assert (cfg.success_factor, cfg.success_atol) == scoring.success_rule(1)


# -- trackers -------------------------------------------------------------------------------------


class _Spy(Tracker):
    """Records what each frame's update is given."""

    name = "spy"

    def __init__(self) -> None:
        super().__init__()
        self.seen: list[tuple[np.ndarray, np.ndarray | None]] = []

    def update(self, points, tcp, mask):
        self.seen.append((np.array(points), None if mask is None else np.array(mask)))
        self.evaluations = 0
        return np.zeros((2, self.K))


def test_trackers_are_given_each_contracts_readings():
    trajectories = datasets.load_trajectories("v1", split="test", robot="one_segment_helical")
    n_frames = len(trajectories) * trajectories.n_frames
    contracts = [get_task(t).sensing for t in ("helical", "sparse", "fewer", "helical")]
    contracts += [SENSING["noisy"], SENSING["sparse"]]
    for sensing in contracts:
        spy = _Spy()
        rec = track(spy, trajectories, 3, sensing)
        assert len(spy.seen) == n_frames and rec.fitness.shape == (n_frames,)
        contract = sensing.contract(trajectories.robot) if hasattr(sensing, "contract") else sensing
        frames = sensed_frames(trajectories, 1, sensing)
        first = spy.seen[trajectories.n_frames]  # trajectory 1, frame 0
        assert np.array_equal(first[0], frames[0], equal_nan=True)
        if contract.partial:
            assert np.array_equal(first[1], contract.mask)
            assert np.all(np.isnan(first[0][~contract.mask]))
        else:
            assert first[1] is None and not np.isnan(first[0]).any()
    # the tracking leaderboard's noisy variant: its published seeding
    points = np.array(trajectories.division_points[1], dtype=np.float64)
    key = f"track/noisy/one_segment_helical/test/{int(trajectories.ids[1])}"
    rng = np.random.default_rng(zlib.crc32(key.encode()))
    noisy = points + 0.01 * trajectories.length * rng.standard_normal(points.shape)
    assert sensed_frames(trajectories, 1, SENSING["noisy"]).tobytes() == noisy.tobytes()
    with pytest.raises(ValueError, match="per-step"):
        track(StraightTracker(), trajectories, 3, Sensing(noise=0.01, model="per-step"))
