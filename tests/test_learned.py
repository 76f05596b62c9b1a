"""The learned-models layer: one training record for every model (round trip, the shipped records
of the published rows still load), and the one SB3 trainer (PPO and SAC on a tiny budget: two
seeded trainings give the same policy, the curve and record it writes, torch's threads restored)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3", reason="stable-baselines3 is needed for the RL trainer")

import torch

import contirob_gym  # noqa: F401  (registers the envs)
from contirob_gym.learned import sb3
from contirob_gym.learned.records import (
    TrainingRecord,
    checked_sha256,
    curve_path,
    file_sha256,
    record_path,
)
from contirob_gym.learned.torch_state import deterministic_torch, torch_threads
from contirob_gym.tasks import get_task

CONFIGS = Path(__file__).resolve().parents[1] / "configs" / "methods"
ENV = "ContinuumFitPhysical-v1"
TINY_PPO = sb3.PPOTrainSettings(total_timesteps=256, n_envs=2, n_steps=64, batch_size=64,
                                n_epochs=1, net_arch=[16], seed=3)  # fmt: skip
TINY_SAC = sb3.SACTrainSettings(total_timesteps=200, learning_starts=100, batch_size=32,
                                buffer_size=1000, net_arch=[16], curve_every=100,
                                seed=3)  # fmt: skip


def _env_kwargs() -> dict:
    return {"task": get_task("paper", 3), "split": "train", "max_step": 0.2, "start": "zeros"}


def test_record_round_trip(tmp_path):
    rec = TrainingRecord(what="sac", task="paper", split="train", seed=4, timesteps=300,
                         evaluations=300, wall_time_s=1.5, versions={"torch": "x"},
                         model_sha256="ab" * 32, curve="m.training.csv",
                         extra={"train": {"gamma": 0.99}, "env": ENV})  # fmt: skip
    path = rec.write(tmp_path / "m.training.json")
    data = json.loads(path.read_text())
    assert data["method"] == "sac" and data["timesteps"] == 300 and data["env"] == ENV  # flat
    assert TrainingRecord.read(path) == rec
    assert TrainingRecord.read(path, what="sac") == rec
    with pytest.raises(ValueError, match="record of method 'sac', not 'ppo'"):
        TrainingRecord.read(path, what="ppo")
    with pytest.raises(ValueError, match="repeat the record's own keys"):
        rec.replace(extra={"seed": 1})
    with pytest.raises(ValueError, match="timesteps, evaluations >= 0"):
        rec.replace(evaluations=-1)
    (tmp_path / "bad.json").write_text("{")
    with pytest.raises(ValueError, match="not valid JSON"):
        TrainingRecord.read(tmp_path / "bad.json")
    with pytest.raises(ValueError, match=r"keys \['wall_time_s'\] are missing"):
        TrainingRecord.from_dict({"timesteps": 1}, what="ppo")


@pytest.mark.parametrize("path", sorted(CONFIGS.glob("*.training.json")), ids=lambda p: p.name)
def test_every_shipped_record_loads(path):
    """The records behind the published rows (PPO's written before the schema, without
    ``method``, ``seed`` or ``evaluations``) load with the costs the rows report."""
    data = json.loads(path.read_text())
    what = "ppo" if path.name.startswith("ppo") else None
    rec = TrainingRecord.read(path, what=what)
    assert rec.wall_time_s == data["wall_time_s"] and rec.timesteps == data["timesteps"]
    if rec.what == "ppo":  # a policy's cost: one evaluation per env step
        assert rec.evaluations == rec.timesteps > 0 and rec.seed == data["train"]["seed"]
    else:
        assert rec.what in ("regressor", "nearest-neighbour") and rec.evaluations == 0
    assert rec.to_dict() == {**data, "method": rec.what, "evaluations": rec.evaluations,
                             **({"seed": rec.seed} if rec.seed is not None else {})}  # fmt: skip
    model = path.with_name(path.name.removesuffix(".training.json") + ".zip")
    if model.is_file():  # the published model is the one its record names
        assert checked_sha256(model, rec.task, "retrain") == rec.model_sha256


def test_torch_state_is_restored():
    before, det = torch.get_num_threads(), torch.are_deterministic_algorithms_enabled()
    with pytest.raises(RuntimeError), deterministic_torch(1):
        assert torch.get_num_threads() == 1 and torch.are_deterministic_algorithms_enabled()
        raise RuntimeError
    assert (torch.get_num_threads(), torch.are_deterministic_algorithms_enabled()) == (before, det)
    with pytest.raises(ValueError, match="positive integer"), torch_threads(0):
        pass


def _params(model_path: Path, algorithm: str) -> dict:
    cls = sb3.algorithm_class(algorithm)
    return cls.load(model_path, device="cpu").policy.state_dict()


@pytest.mark.parametrize("settings", [TINY_PPO, TINY_SAC], ids=["ppo", "sac"])
def test_trainer_is_seeded_and_writes_model_curve_record(settings, tmp_path):
    threads = torch.get_num_threads()
    runs = []
    for name in ("a", "b"):
        out = sb3.train(settings, ENV, _env_kwargs(), tmp_path / f"{name}.zip",
                        what=settings.algorithm.lower(), task="paper", progress=False,
                        extra={"config": "x.yaml"})  # fmt: skip
        assert torch.get_num_threads() == threads  # the training's thread count is undone
        runs.append(out)
    a, b = (_params(r["model"], settings.algorithm) for r in runs)
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)  # same seed
    other = sb3.train(settings.__class__(**{**_fields(settings), "seed": 4}), ENV, _env_kwargs(),
                      tmp_path / "c.zip", what="x", task="paper", progress=False)  # fmt: skip
    c = _params(other["model"], settings.algorithm)
    assert not all(torch.equal(a[k], c[k]) for k in a)  # another seed, another policy
    model = runs[0]["model"]
    assert runs[0]["training curve"] == curve_path(model)
    assert runs[0]["training cost"] == record_path(model)
    rows = list(csv.DictReader(curve_path(model).open()))
    assert list(rows[0]) == ["timesteps", "episodes", "mean_return", "median_best_fitness",
                             "wall_time"]  # fmt: skip
    steps = [int(r["timesteps"]) for r in rows]
    assert steps == sorted(steps) and steps[-1] >= settings.total_timesteps
    every = settings.curve_every() if callable(settings.curve_every) else settings.curve_every
    assert steps[0] == every
    rec = TrainingRecord.read(record_path(model), what=settings.algorithm.lower())
    assert rec.model_sha256 == file_sha256(model) and rec.curve == curve_path(model).name
    assert rec.timesteps == rec.evaluations == steps[-1] and rec.seed == 3
    assert rec.extra["algorithm"] == settings.algorithm and rec.extra["env"] == ENV
    assert rec.extra["train"]["seed"] == 3 and rec.extra["config"] == "x.yaml"
    obs = np.zeros(_obs_dim(), dtype=np.float32)
    pa = sb3.algorithm_class(settings.algorithm).load(model, device="cpu")
    pb = sb3.algorithm_class(settings.algorithm).load(runs[1]["model"], device="cpu")
    assert np.array_equal(pa.predict(obs, deterministic=True)[0],
                          pb.predict(obs, deterministic=True)[0])  # fmt: skip


def _fields(settings: object) -> dict:
    import dataclasses

    return {f.name: getattr(settings, f.name) for f in dataclasses.fields(settings)}


def _obs_dim() -> int:
    import gymnasium as gym

    env = gym.make(ENV, **_env_kwargs())
    try:
        return int(env.observation_space.shape[0])
    finally:
        env.close()


def test_settings_refuse_what_sb3_would_misread():
    with pytest.raises(ValueError, match="ent_coef must be a float or 'auto"):
        sb3.SACTrainSettings(ent_coef="fixed")
    with pytest.raises(ValueError, match="batch_size must be an integer >= 1"):
        sb3.SACTrainSettings(batch_size=0)
    with pytest.raises(ValueError, match="unknown SB3 algorithm 'DQN'"):
        sb3.algorithm_class("DQN")
    assert sb3.SACTrainSettings(total_timesteps=500).algorithm_kwargs()["buffer_size"] == 500
    with pytest.raises(ValueError, match=r"ends in \.zip"):
        sb3.train(TINY_PPO, ENV, _env_kwargs(), Path("m.pt"), what="ppo", task="paper")
