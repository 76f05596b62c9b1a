"""The amortised gradient methods (``nearest-neighbour``, ``regressor``): learned starts through the
runner, deterministic training on train/val only, one trial per model, refusal of other tasks."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import torch

import contirob_gym.datasets as datasets
import contirob_gym.tasks as tasks_mod
from contirob_gym.benchmark.config import BenchmarkConfig, MethodEntry, load_method_config
from contirob_gym.benchmark.methods import amortised
from contirob_gym.benchmark.methods.amortised import (
    NearestNeighbour,
    NearestNeighbourSettings,
    Regressor,
)
from contirob_gym.benchmark.protocol import get_method
from contirob_gym.benchmark.runner import TrialSpec, plan_trials, run_trial
from contirob_gym.kinematics import JACOBIAN_COST
from contirob_gym.learned import features, lookup, regressor, regressor_training
from contirob_gym.learned.features import shape_features
from contirob_gym.learned.records import record_path
from contirob_gym.learned.regressor_training import RegressorTrainSettings
from contirob_gym.tasks import Task, get_task

CONFIGS = Path(__file__).resolve().parents[1] / "configs" / "methods"
TINY = {"seeds": [0, 1], "hidden": [8], "epochs": 5, "patience": 5, "torch_threads": 1}


def _spec(method: str, settings: dict, task: str, split: str, index: int, budget: int,
          repeat: int = 0) -> TrialSpec:  # fmt: skip
    target = str(get_task(task).targets(split).ids[index].item())
    return TrialSpec(method, method, settings, task, split, index, target, repeat, budget,
                     (0, 1, index, repeat), "t")  # fmt: skip


def _nn_settings(task: str = "paper") -> dict:
    return dataclasses.asdict(NearestNeighbourSettings(task=task))


@pytest.fixture(scope="module")
def tiny_regressor(tmp_path_factory) -> MethodEntry:
    """A regressor config with two tiny models (seeds 0, 1) trained by the CLI entry."""
    folder = tmp_path_factory.mktemp("regressor")
    config = folder / "regressor-tiny.yaml"
    config.write_text(
        "method: regressor\nsettings:\n  task: paper\n"
        "  models: [tiny.seed0.pt, tiny.seed1.pt]\n"
        f"train: {json.dumps(TINY)}\n"
    )
    assert amortised.main([str(config)], prog="test") == 0
    return load_method_config(config)


def test_features_are_the_residual_scaling():
    shapes = get_task("paper").targets("train")
    f = shape_features(shapes.division_points[:2], shapes.tcp[:2], shapes.length)
    assert f.shape == (2, 27)
    # squared feature distance = MSE1 + MSE2 of one shape's data against the other's
    dp = (shapes.division_points[0] - shapes.division_points[1]) / shapes.length
    expected = np.sum(dp**2) / 8 + np.sum((shapes.tcp[0] - shapes.tcp[1]) ** 2)
    assert np.sum((f[0] - f[1]) ** 2) == pytest.approx(expected, rel=1e-12)


def test_nearest_neighbour_on_a_train_shape_starts_at_its_stored_optimum():
    task = get_task("paper")
    shapes = task.targets("train")
    index = 11
    res = run_trial(_spec("nearest-neighbour", _nn_settings(), "paper", "train", index, 100))
    assert res.status == "ok", res.error
    at, fitness = res.curve[0][:2]
    assert at == JACOBIAN_COST  # the first ask: the start with its Jacobian
    assert fitness == pytest.approx(float(shapes.optimum(3).fitness[index]), rel=1e-9)
    assert res.fitness <= fitness and res.evaluations <= 100
    # with no budget for more, the result is the stored optimum's coefficients themselves
    res = run_trial(_spec("nearest-neighbour", _nn_settings(), "paper", "train", index, 1))
    stored = np.asarray(shapes.optimum(3).coeffs[index]).reshape(-1)
    assert res.evaluations == 1 and np.array_equal(res.coeffs, stored)


def test_nearest_neighbour_accepts_the_wide_variant_and_is_deterministic():
    a = run_trial(_spec("nearest-neighbour", _nn_settings(), "paper-wide", "test", 3, 50))
    b = run_trial(_spec("nearest-neighbour", _nn_settings(), "paper-wide", "test", 3, 50))
    assert a.status == "ok", a.error
    assert a.curve == b.curve and a.coeffs == b.coeffs
    assert NearestNeighbour.repeats(_nn_settings(), 5) == 1


@pytest.mark.parametrize(
    ("setting", "trial", "message"),
    [
        ("paper", "s-shape", "K=3 (6 coefficients)"),
        ("s-shape", "paper", "K=5 (10 coefficients)"),
        ("paper", "synthetic", "L = 0.2"),
    ],
)
def test_a_trial_of_another_task_is_refused(setting, trial, message):
    res = run_trial(_spec("nearest-neighbour", _nn_settings(setting), trial, "test", 0, 20))
    assert res.status == "failed"
    assert message in res.error and "setting 'task'" in res.error
    assert "ValueError" in res.error.strip().splitlines()[-1]


def test_regressor_refuses_another_k(tiny_regressor):
    res = run_trial(_spec("regressor", tiny_regressor.settings, "s-shape", "test", 0, 20))
    assert res.status == "failed" and "K=3 (6 coefficients)" in res.error


def test_regressor_training_is_deterministic():
    t = RegressorTrainSettings(**TINY)
    a, info_a = regressor_training.fit("paper", 3, t)
    b, info_b = regressor_training.fit("paper", 3, t)
    c, _ = regressor_training.fit("paper", 4, t)
    assert a["state_dict"].keys() == b["state_dict"].keys()
    assert all(torch.equal(a["state_dict"][k], b["state_dict"][k]) for k in a["state_dict"])
    assert info_a == info_b
    assert not torch.equal(a["state_dict"]["net.0.weight"], c["state_dict"]["net.0.weight"])


def test_training_never_reads_the_test_split(monkeypatch):
    targets, load = Task.targets, datasets.load

    def guarded_targets(self, split="test"):
        if split == "test":
            raise AssertionError("the test split was read during training")
        return targets(self, split)

    def guarded_load(version="v0", split="test", robot="one_segment"):
        if split == "test":
            raise AssertionError("the test split was loaded during training")
        return load(version, split=split, robot=robot)

    monkeypatch.setattr(Task, "targets", guarded_targets)
    monkeypatch.setattr(datasets, "load", guarded_load)
    monkeypatch.setattr(tasks_mod, "load", guarded_load)
    datasets.clear_cache()
    with pytest.raises(AssertionError, match="test split"):
        get_task("paper").targets("test")  # the guard is in place
    t = RegressorTrainSettings(**TINY)
    for task in ("paper", "noisy"):  # noisy: the seeded readings of train and val shapes
        _, info = regressor_training.fit(task, 0, t)
        assert info["n_train"] == 2000 and info["n_val"] == 200
    datasets.clear_cache()  # the table is built now, under the guard
    assert lookup.lookup_table("paper").features.shape == (2000, 27)
    with pytest.raises(ValueError, match="not 'test'"):
        features.training_pairs("paper", "test")


def test_noisy_training_inputs_follow_the_task_noise_model():
    task = get_task("noisy")
    X, _ = features.training_pairs("noisy", "train")
    shapes = task.targets("train")
    assert np.array_equal(X[5], shape_features(task.reading("train", 5), shapes.tcp[5], 0.2))
    clean = shape_features(shapes.division_points[5], shapes.tcp[5], 0.2)
    assert not np.array_equal(X[5], clean)


def test_regressor_one_trial_per_model_each_starting_at_its_prediction(tiny_regressor):
    s = tiny_regressor.settings
    assert Regressor.repeats(s, 7) == 2
    config = BenchmarkConfig("t", "paper", "test", 2, 5, 0, 20, (tiny_regressor,), "t.yaml")
    specs = plan_trials(config)
    assert [(sp.target_index, sp.repeat) for sp in specs] == [(0, 0), (0, 1), (1, 0), (1, 1)]
    problem_shapes = get_task("paper").targets("test")
    feature = shape_features(problem_shapes.division_points[2], problem_shapes.tcp[2], 0.2)
    lo, hi = get_task("paper").bounds()
    for repeat in (0, 1):
        res = run_trial(_spec("regressor", s, "paper", "test", 2, 1, repeat))
        assert res.status == "ok", res.error
        model = regressor.load_model(s["models"][repeat], s["models_sha256"][repeat])
        assert np.allclose(res.coeffs, np.clip(model.predict(feature), lo, hi), atol=0, rtol=0)
    assert get_method("regressor").cls is Regressor
    with pytest.raises(ValueError, match="repeat 2 has no model"):
        Regressor(None, 20, None, amortised.RegressorSettings(**s), repeat=2)


@pytest.mark.parametrize("budget", [1, JACOBIAN_COST - 1, 2 * JACOBIAN_COST + 3, 20, 57])
def test_regressor_respects_the_budget_through_jacobians(tiny_regressor, budget):
    res = run_trial(_spec("regressor", tiny_regressor.settings, "paper", "test", 4, budget))
    assert res.status == "ok", res.error
    # never more than the budget; LM with restarts spends it all except when it ends inside a
    # Jacobian (the runner then evaluates the start plainly and ends the trial)
    assert budget - JACOBIAN_COST < res.evaluations <= budget
    first = 1 if budget < JACOBIAN_COST else JACOBIAN_COST  # the prediction, with its Jacobian
    assert res.curve[0][0] == first


def test_training_files_and_cost(tiny_regressor):
    s = tiny_regressor.settings
    cost = Regressor.training_cost(s)
    assert cost["evaluations"] == 0 and len(cost["seconds_per_model"]) == 2
    for model, sha in zip(s["models"], s["models_sha256"], strict=True):
        data = json.loads(record_path(model).read_text())
        assert data["model_sha256"] == sha and data["split"] == "train"
        assert data["early_stopping"] == "val" and data["timesteps"] == 0
        assert {"wall_time_s", "epochs", "train_loss", "val_loss", "versions"} <= set(data)
    ident = Regressor.identity_settings(s)
    assert "models" not in ident and ident["models_sha256"] == s["models_sha256"]


@pytest.mark.parametrize("task", ["paper", "s-shape", "noisy", "synthetic"])
def test_shipped_configs_have_their_models_and_costs(task):
    suffix = "" if task == "paper" else f"-{task}"
    reg = load_method_config(CONFIGS / f"regressor{suffix}.yaml")
    assert reg.settings["task"] == task and len(reg.settings["models"]) == 3
    assert all(sha is not None for sha in reg.settings["models_sha256"])
    assert all(Path(m).stat().st_size < 1_000_000 for m in reg.settings["models"])
    assert Regressor.training_cost(reg.settings)["evaluations"] == 0
    nn = load_method_config(CONFIGS / f"nearest-neighbour{suffix}.yaml")
    assert nn.settings["task"] == task and Path(nn.settings["cost_file"]).is_file()
    cost = NearestNeighbour.training_cost(nn.settings)
    assert cost["evaluations"] == 0 and cost == NearestNeighbour.training_cost(nn.settings)
    assert "cost_file" not in NearestNeighbour.identity_settings(nn.settings)
