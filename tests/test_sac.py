"""SAC (protocol 3): the env it trains and acts in passes SB3's env checker, ``contirob train sac``
trains it through the one trainer, the runner drives it as PPO (one env step = one evaluation,
stopped at the budget, deterministic), and RL methods are tuned by ``benchmark.tuning.tune``."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import yaml

pytest.importorskip("stable_baselines3", reason="stable-baselines3 is needed for the SAC method")

import gymnasium as gym

import contirob_gym  # noqa: F401  (registers the envs)
from contirob_gym.benchmark import tuning
from contirob_gym.benchmark.config import ConfigError, load_method_config
from contirob_gym.benchmark.methods._policy import ENV_IDS
from contirob_gym.benchmark.methods.sac import SACAgent, SACSettings
from contirob_gym.benchmark.protocol import get_method
from contirob_gym.benchmark.runner import TrialSpec, run_in_process
from contirob_gym.cli import main as cli_main
from contirob_gym.learned.records import TrainingRecord, record_path
from contirob_gym.tasks import get_task

CONFIGS = Path(__file__).resolve().parents[1] / "configs" / "methods" / "protocol3"
TINY = {"total_timesteps": 200, "learning_starts": 100, "batch_size": 32, "buffer_size": 1000,
        "net_arch": [16], "curve_every": 100}  # fmt: skip


def _config(folder: Path, models: int = 2, method: str = "sac", train: dict | None = None) -> Path:
    path = folder / f"{method}-tiny.yaml"
    settings = {"task": "paper", "protocol": 3,
                "models": [f"{method}-tiny.seed{i}.zip" for i in range(models)]}  # fmt: skip
    path.write_text(yaml.safe_dump({"method": method, "settings": settings,
                                    "train": train or TINY}))  # fmt: skip
    return path


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> Path:
    config = _config(tmp_path_factory.mktemp("sac"))
    assert cli_main(["train", "sac", str(config), "--no-progress"]) == 0
    return config


def test_the_env_sac_uses_passes_the_sb3_env_checker():
    from stable_baselines3.common.env_checker import check_env

    assert SACAgent.env_id == ENV_IDS[3] == "ContinuumFitPhysical-v1"
    env = gym.make(ENV_IDS[3], task=get_task("paper", 3), split="train")
    try:
        with _no_warning():
            check_env(env.unwrapped, warn=True)
    finally:
        env.close()


class _no_warning:
    """Fail on any warning of SB3's env checker (an unusual space, a bad dtype, ...)."""

    def __enter__(self) -> None:
        import warnings

        self._ctx = warnings.catch_warnings()
        self._ctx.__enter__()
        warnings.simplefilter("error", UserWarning)

    def __exit__(self, *exc: object) -> None:
        self._ctx.__exit__(*exc)


def test_train_sac_writes_one_model_per_seed(trained):
    entry = load_method_config(trained)
    assert None not in entry.settings["models_sha256"]
    seeds = []
    for model in entry.settings["models"]:
        rec = TrainingRecord.read(record_path(model), what="sac")
        assert rec.task == "paper" and rec.split == "train" and rec.timesteps >= 200
        assert rec.extra["env"] == "ContinuumFitPhysical-v1" and rec.extra["algorithm"] == "SAC"
        seeds.append(rec.seed)
    assert seeds == [0, 1]  # model i: train.seed + i
    cost = SACAgent.training_cost(entry.settings)
    assert cost["models"] == 2 and cost["evaluations"] >= 200


def _specs(entry, split: str = "test", budget: int = 20) -> list[TrialSpec]:
    shapes = get_task("paper", 3).targets(split)
    return [TrialSpec("sac", "sac", entry.settings, "paper", split, i, str(shapes.ids[i].item()),
                      r, budget, (0, i, r), "t", protocol=3)
            for i in range(2) for r in range(2)]  # fmt: skip


def test_sac_through_the_runner_on_two_targets_at_budget_20(trained):
    entry = load_method_config(trained)
    assert get_method("sac").cls.repeats(entry.settings, 5) == 2  # one trial per model
    results = [run_in_process(spec) for spec in _specs(entry)]
    for res in results:
        assert res.status == "ok", res.error
        assert res.evaluations == 20  # one env step = one evaluation, never past the budget
    again = [run_in_process(spec) for spec in _specs(entry)]
    assert [(r.fitness, r.coeffs) for r in results] == [(r.fitness, r.coeffs) for r in again]
    assert results[0].coeffs != results[1].coeffs  # repeat r acts with model r


def test_sac_refuses_other_protocols_and_missing_models(tmp_path):
    with pytest.raises(ValueError, match="protocol 3 only"):
        SACSettings(models=["a.zip"], protocol=2)
    with pytest.raises(ValueError, match="needs models"):
        SACSettings()
    path = tmp_path / "p2.yaml"
    path.write_text("method: sac\nsettings: {protocol: 2, models: [a.zip]}\n")
    with pytest.raises(ConfigError, match="protocol 3 only"):
        load_method_config(path)
    entry = load_method_config(_config(tmp_path))
    res = run_in_process(_specs(entry)[0])
    assert res.status == "failed" and "contirob train sac" in res.error


@pytest.mark.parametrize("name", ["ppo-paper", "sac-paper", "ppo-s-shape", "sac-s-shape"])
def test_shipped_protocol3_configs_load(name):
    entry = load_method_config(CONFIGS / f"{name}.yaml")
    info = get_method(entry.method)
    s = info.settings_cls(**entry.settings)
    t = info.cls.TrainSettings(**entry.train)
    assert s.protocol == 3 and len(s.models) == 3 and t.seed == 0
    assert entry.settings["task"] == name.split("-", 1)[1]


@pytest.mark.slow
def test_tune_trains_each_trial_and_writes_a_retrainable_config(tmp_path):
    config = _config(tmp_path, models=3)
    outcome = tuning.tune(config, "paper", n_trials=2, targets=2, repeats=1, budget=20,
                          seed=0, progress=False, timesteps=200)  # fmt: skip
    assert outcome.n_trials == 2 and outcome.failed == 0 and outcome.runs_per_trial == 2
    assert outcome.default_settings["train.learning_rate"] == 3e-4  # trial 0: the config's
    tuned = yaml.safe_load(outcome.config_path.read_text())
    assert tuned["settings"]["models"] == [f"sac-tiny-tuned.seed{i}.zip" for i in range(3)]
    for name in SACAgent.training_search_space:
        where, key = ("train", name[6:]) if name.startswith("train.") else ("settings", name)
        assert tuned[where][key] == outcome.best_settings[name]
    assert "Each trial trained one model (seed 1000) for 200 env steps" in \
        outcome.config_path.read_text()  # fmt: skip
    load_method_config(outcome.config_path)  # loads (models not trained yet)
    again = tuning.tune(config, "paper", n_trials=2, targets=2, repeats=1, budget=20,
                        seed=0, progress=False, timesteps=200)  # fmt: skip
    assert again.ran == 0 and again.best_value == outcome.best_value  # stored study continued
    with pytest.raises(tuning.TuningError, match=r"other options.*timesteps"):
        tuning.tune(config, "paper", n_trials=3, targets=2, repeats=1, budget=20,
                    seed=0, progress=False, timesteps=100)  # fmt: skip


@pytest.mark.slow
def test_tune_ppo_alias_and_the_proxy_rank_correlation(tmp_path, capsys):
    train = {"total_timesteps": 1280, "n_envs": 2, "n_steps": 64, "batch_size": 64,
             "n_epochs": 1, "net_arch": [16]}  # fmt: skip
    config = _config(tmp_path, models=3, method="ppo", train=train)
    data = yaml.safe_load(config.read_text())
    data["settings"]["model"] = data["settings"]["models"][0]
    config.write_text(yaml.safe_dump(data))
    argv = ["tune-ppo", str(config), "--trials", "2", "--targets", "2", "--budget", "20",
            "--no-progress"]  # fmt: skip
    assert cli_main(argv) == 0
    out = capsys.readouterr().out
    assert "ppo-tiny@paper: 2 trials" in out and "train.learning_rate=" in out
    study = tuning.tuning_paths(config, "paper")[0]
    import optuna

    stored = optuna.load_study(study_name="ppo-tiny@paper", storage=f"sqlite:///{study}")
    assert stored.user_attrs["timesteps"] == 128  # a tenth of the full length
    settings = [{"max_step": m} for m in (0.05, 0.2, 0.4)]
    result = tuning.proxy_rank_correlation(config, settings, 128, 256, targets=2, budget=20)
    assert -1.0 <= result["rho"] <= 1.0 and len(result["proxy"]) == len(result["full"]) == 3
    assert result["proxy"][1] == tuning.val_score(config, settings[1], 128, 2, 20)  # seeded
    with pytest.raises(ValueError, match="at least 3 settings"):
        tuning.proxy_rank_correlation(config, settings[:2], 128)


def test_every_rl_knob_names_a_field():
    for name in ("ppo", "sac"):
        info = get_method(name)
        train_fields = {f.name for f in dataclasses.fields(info.cls.TrainSettings)}
        for knob in info.cls.training_search_space:
            if knob.startswith("train."):
                assert knob[6:] in train_fields, knob
            else:
                assert knob in {f.name for f in dataclasses.fields(info.settings_cls)}, knob
