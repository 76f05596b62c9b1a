"""``contirob tune``: fair, seeded tuning of a method's settings on the ``val`` split.

docs/design.md §5, "settings are tuned fairly": every method with hyperparameters (a non-empty
:attr:`~contirob_gym.benchmark.protocol.Optimizer.search_space`) gets the same tuning budget, on
the ``val`` split only, with a seeded Optuna TPE sampler whose study is stored.

The tuning budget (the same for every method)
    ``n_trials`` Optuna trials (default 30). Each trial runs the method with its settings on the
    first ``targets`` shapes of the task's ``val`` split (default 20) x ``repeats`` seeds (default
    2; deterministic methods: 1) at ``budget`` evaluations (default 200), each run through
    :func:`~contirob_gym.benchmark.runner.run_trial`, so every evaluation is counted exactly as in
    a benchmark trial. Trial 0 is the method config's own settings (``study.enqueue_trial``), so
    the tuned settings are never worse than the default on ``val``; the best trial replaces the
    default only when it is better by more than :data:`MIN_IMPROVEMENT` (else it is noise).

The objective (lower is better)
    ``mean over targets t of [mean over seeds of log10(max(f, 1e-300) / max(f*_t, 1e-12))]``,
    where ``f`` is the run's final (best-so-far) fitness ``MSE1 + MSE2`` at the budget and ``f*_t``
    the target's reference optimum: the per-trial score ``log10(fitness / optimum)`` of the
    leaderboard, aggregated over targets first (0 means every run found the optimum).

Seeds
    The runs' seeds are those of the runner (:func:`~contirob_gym.benchmark.runner.trial_seed`)
    with the run seed :func:`tuning_run_seed` ``(seed)``, derived from the fixed
    :data:`TUNING_SEED`, so they differ from any benchmark trial's seeds (whose run seeds are the
    configs' small integers). Every Optuna trial uses the same run seeds (common random numbers):
    two settings are compared on the same targets and the same seeds.

Files, beside the method config ``<dir>/<stem>.yaml``
    ``<dir>/tuned/<task>/<stem>.study.sqlite`` (the Optuna study ``<stem>@<task>``) and
    ``<dir>/tuned/<task>/<stem>.yaml``, the tuned method config: the same method with every
    setting spelled out and a comment header saying how it was tuned.

Determinism
    Optuna trials run one after another; with ``workers > 1`` the runs of one trial go to a
    process pool and are gathered in plan order, so the same command gives the same study values
    whatever the number of workers. Re-running with an existing study continues it up to
    ``n_trials`` finished trials (Optuna ``load_if_exists``); the sampler is then seeded with
    ``(seed, finished trials)``, so a continued study is deterministic too, but not identical to
    one run in a single invocation.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import tempfile
import time
import warnings
import zlib
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import yaml

from contirob_gym._config_io import add_config_arguments, resolve_config, working_copy
from contirob_gym.benchmark.config import (
    BenchmarkConfig,
    ConfigError,
    MethodEntry,
    load_method_config,
)
from contirob_gym.benchmark.protocol import Optimizer, Param, get_method
from contirob_gym.benchmark.runner import TrialResult, TrialSpec, plan_trials, run_trial

if TYPE_CHECKING:
    import optuna

#: The only split tuning reads (never ``test``).
TUNING_SPLIT = "val"
#: The fixed seed the tuning runs' seeds derive from (``"tune"`` in ASCII).
TUNING_SEED = 0x74756E65
#: Defaults of the tuning budget: the same for every method (docs/design.md §5).
DEFAULT_TRIALS = 30
DEFAULT_TARGETS = 20
DEFAULT_REPEATS = 2
DEFAULT_BUDGET = 200
#: Floors of the objective's ``log10(max(f, FITNESS_FLOOR) / max(optimum, OPTIMUM_FLOOR))``.
FITNESS_FLOOR = 1e-300
OPTIMUM_FLOOR = 1e-12
#: One line naming the objective (study attribute, YAML header, summary).
OBJECTIVE = (
    "mean over targets of the per-target mean over seeds of "
    "log10(max(f, 1e-300) / max(optimum, 1e-12)) at the budget (lower is better)"
)
#: A trial replaces the default settings only when it lowers the objective by more than this
#: (decades of fitness / optimum); smaller differences are noise (e.g. two settings that both
#: reach every optimum), and the default is kept.
MIN_IMPROVEMENT = 1e-3
#: User attribute marking the Optuna trial of the config's own settings.
DEFAULT_ATTR = "contirob_default"
#: Study attributes that must match when a stored study is continued.
STUDY_KEYS = ("method", "base_settings", "task", "split", "targets", "repeats", "budget", "seed")
#: More of them for a trained (RL) method: its training settings and the proxy length.
TRAINED_STUDY_KEYS = ("base_train", "timesteps", "train_seed")
#: Prefix of a training setting in a method's ``training_search_space`` (``train.learning_rate``).
TRAIN_PREFIX = "train."
#: The training seed of every tuning trial of a trained method (common random numbers: settings
#: are compared with the same seed), away from the final trainings' seeds (0, 1, 2).
TUNING_TRAIN_SEED = 1000


class TuningError(ValueError):
    """The method cannot be tuned with these options (message says why)."""


@dataclasses.dataclass
class TuneOutcome:
    """What :func:`tune` did.

    Attributes
    ----------
    method, task : str
        Registry name of the method and the task tuned on.
    study_path, config_path : Path
        The SQLite study and the tuned method config written.
    study_name : str
        ``<stem>@<task>``.
    n_trials : int
        Finished trials in the study (complete or failed).
    ran, failed : int
        Trials run by this invocation, and failed trials in the study.
    runs_per_trial : int
        Method runs per trial (targets x seeds).
    default_value, best_value : float
        Objective of the config's own settings (trial 0) and of the chosen trial.
    default_settings, best_settings : dict
        The corresponding full settings (``best_settings`` are the tuned config's).
    best_trial : int
        Number of the chosen trial: the best one, or the default's when no trial beats it by more
        than :data:`MIN_IMPROVEMENT`.
    top_trial, top_value : int, float
        The best trial and its objective, whether chosen or not.
    wall_time : float
        Seconds spent by this invocation.
    """

    method: str
    task: str
    study_path: Path
    study_name: str
    config_path: Path
    n_trials: int
    ran: int
    failed: int
    runs_per_trial: int
    default_value: float
    best_value: float
    default_settings: dict
    best_settings: dict
    best_trial: int
    wall_time: float
    top_trial: int = 0
    top_value: float = math.nan


def tuning_run_seed(seed: int) -> int:
    """The run seed of the tuning runs: ``crc32("<TUNING_SEED>/<seed>")``, a 32-bit integer far
    from the small run seeds of benchmark configs (and never one of ``0..2**16``, tested)."""
    return zlib.crc32(f"{TUNING_SEED}/{int(seed)}".encode())


def tuning_paths(method_config: str | Path, task: str) -> tuple[Path, Path, str]:
    """``(study path, tuned config path, study name)`` of tuning ``method_config`` on ``task``."""
    path = Path(method_config)
    folder = path.parent / "tuned" / task
    return folder / f"{path.stem}.study.sqlite", folder / f"{path.stem}.yaml", f"{path.stem}@{task}"


def run_score(result: TrialResult) -> float:
    """``log10(max(f, 1e-300) / max(optimum, 1e-12))`` of one run (its final fitness)."""
    assert result.fitness is not None and result.optimum is not None  # (an ok run)
    f = max(float(result.fitness), FITNESS_FLOOR)
    return math.log10(f / max(float(result.optimum), OPTIMUM_FLOOR))


def objective_value(specs: Sequence[TrialSpec], results: Sequence[TrialResult]) -> float:
    """The tuning objective: mean over targets of the per-target mean of :func:`run_score`."""
    per_target: dict[str, list[float]] = {}
    for spec, result in zip(specs, results, strict=True):
        per_target.setdefault(spec.target_id, []).append(run_score(result))
    return float(np.mean([np.mean(v) for v in per_target.values()]))


def plan(
    entry: MethodEntry,
    task: str,
    targets: int,
    repeats: int,
    budget: int,
    seed: int,
    protocol: int = 2,
) -> list[TrialSpec]:
    """The runs of one tuning trial of ``entry`` (its settings), in a fixed order: the first
    ``targets`` shapes of the ``val`` split x ``repeats`` seeds (one for deterministic methods;
    one per trained model for a policy method), at ``budget``, with the run seed
    :func:`tuning_run_seed` ``(seed)``, under ``protocol``."""
    config = BenchmarkConfig(
        name=f"tune-{entry.label}-{task}",
        task=task,
        split=TUNING_SPLIT,
        targets=targets,
        repeats=repeats,
        seed=tuning_run_seed(seed),
        budget=budget,
        methods=(entry,),
        source=entry.source,
        protocol=protocol,
        budgets=(budget,),
    )
    specs = plan_trials(config)
    if any(s.split != TUNING_SPLIT for s in specs):  # never tune on test (belt and braces)
        raise AssertionError("tuning planned a trial outside the val split")
    return specs


class _Runs:
    """Runs the specs of one Optuna trial, in this process or on a persistent process pool;
    results come back in plan order whatever the workers, so the objective is deterministic."""

    def __init__(self, workers: int) -> None:
        self._pool: ProcessPoolExecutor | None = None
        if workers > 1:
            import multiprocessing

            ctx = multiprocessing.get_context("spawn")
            self._pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx)

    def __call__(self, specs: Sequence[TrialSpec], tick: Callable[[], object]) -> list[TrialResult]:
        if self._pool is None:
            out = []
            for spec in specs:
                out.append(_run(spec))
                tick()
            return out
        futures = [self._pool.submit(_run, spec) for spec in specs]
        out = []
        for fut in futures:  # plan order
            out.append(fut.result())
            tick()
        return out

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(cancel_futures=True)


def _run(spec: TrialSpec) -> TrialResult:
    """One tuning run through the runner. A policy method under protocol 3 runs in this process
    (:func:`~contirob_gym.benchmark.runner.run_in_process`): protocol 3's isolated workers do
    not drive policies yet (their env reads its targets from the dataset); tuning reads ``val``
    only, and the benchmark's test trials of such a method are refused until they do."""
    from contirob_gym.benchmark.runner import run_in_process

    if spec.protocol >= 3 and get_method(spec.method).cls.kind == "policy":
        return run_in_process(spec)
    return run_trial(spec)


def tuning_space(cls: type[Optimizer]) -> dict[str, Param]:
    """What :func:`tune` tunes of a method class: its ``search_space`` (settings) and, for a
    trained method, its ``training_search_space`` (names ``train.*`` are training settings)."""
    return {**cls.search_space, **getattr(cls, "training_search_space", {})}


def _recordable(value: object, param: Param) -> bool:
    """Whether the default trial can record ``value`` as ``param`` for the sampler: not null and
    inside its range or choices. The default trial runs the config's exact settings either way;
    a value outside (PPO's ``ent_coef`` 0 on a log range) stays out of its parameters, as a null
    one does."""
    if value is None:
        return False
    if param.kind == "categorical":
        return value in param.choices
    return isinstance(value, int | float) and param.low <= value <= param.high


def _split(values: dict) -> tuple[dict, dict]:
    """``(settings, train settings)`` of a trial's values (``train.*`` names to the latter)."""
    settings = {k: v for k, v in values.items() if not k.startswith(TRAIN_PREFIX)}
    train = {k.removeprefix(TRAIN_PREFIX): v for k, v in values.items()
             if k.startswith(TRAIN_PREFIX)}  # fmt: skip
    return settings, train


def trained_entry(
    source: Path,
    entry: MethodEntry,
    values: dict,
    folder: Path,
    timesteps: int | None,
    seed: int = TUNING_TRAIN_SEED,
) -> MethodEntry:
    """``entry`` with ``values`` (settings and ``train.*``), one model trained for ``timesteps``
    (``None``: the full length) with ``seed`` into ``folder``, loaded as a method config.

    The model is trained by the policy method's own trainer
    (:func:`contirob_gym.benchmark.methods._policy.train_one`) on the task's ``train`` split.
    """
    from contirob_gym.benchmark.methods._policy import train_one

    settings, train = _split(values)
    raw = yaml.safe_load(source.read_text()) or {}
    raw_settings = {**(raw.get("settings") or {}), **settings, "models": ["trial.zip"]}
    for key in ("models_sha256", "model_sha256"):
        raw_settings.pop(key, None)
    if "model" in raw_settings:
        raw_settings["model"] = "trial.zip"
    train = {**(entry.train or {}), **train}
    if "n_steps" in train and "n_envs" in train:  # PPO: a batch never exceeds a rollout
        train["batch_size"] = min(int(train["batch_size"]), int(train["n_steps"] * train["n_envs"]))
    config = folder / "trial.yaml"
    data = {
        "method": entry.method,
        "settings": {k: _yaml_value(v) for k, v in raw_settings.items()},
        "train": {k: _yaml_value(v) for k, v in train.items()},
    }
    config.write_text(yaml.safe_dump(data, sort_keys=False))
    unresolved = load_method_config(config)
    train_one(unresolved, config, folder / "trial.zip", seed, timesteps, progress=False)
    return load_method_config(config)


class _TrialFailed(RuntimeError):
    """A run of the trial failed: the Optuna trial is marked failed and tuning goes on."""


def _finished(study: optuna.Study) -> list[optuna.trial.FrozenTrial]:
    from optuna.trial import TrialState

    return [t for t in study.trials if t.state in (TrialState.COMPLETE, TrialState.FAIL)]


def _stale_to_failed(study: optuna.Study, storage: optuna.storages.BaseStorage) -> None:
    """Mark trials left ``RUNNING`` by an interrupted invocation as failed (one tune per study at
    a time), so the sampler does not treat them as pending."""
    from optuna.trial import TrialState

    for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        storage.set_trial_state_values(t._trial_id, TrialState.FAIL)  # FrozenTrial has no public id


def _needs_default(study: optuna.Study) -> bool:
    """No trial of the config's own settings is complete or waiting (fresh or interrupted)."""
    from optuna.trial import TrialState

    ok = (TrialState.COMPLETE, TrialState.WAITING)
    return not any(t.user_attrs.get(DEFAULT_ATTR) and t.state in ok for t in study.trials)


def _check_study(study: optuna.Study, attrs: dict, study_path: Path) -> None:
    stored = study.user_attrs
    if not stored:
        for key, value in attrs.items():
            study.set_user_attr(key, value)
        return
    keys = STUDY_KEYS + tuple(k for k in TRAINED_STUDY_KEYS if k in attrs)
    diff = [k for k in keys if stored.get(k) != attrs[k]]
    if diff:
        detail = ", ".join(f"{k}: stored {stored.get(k)!r}, now {attrs[k]!r}" for k in diff)
        raise TuningError(
            f"{study_path}: the stored study was made with other options ({detail}); delete it "
            "or tune with the same options"
        )


def _yaml_value(value: object) -> object:
    """Plain YAML scalars (numpy and tuples to builtins)."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, tuple):
        return list(value)
    return value


def write_tuned_config(
    path: Path,
    entry: MethodEntry,
    source: Path,
    outcome: TuneOutcome,
    seed: int,
    targets: int,
    repeats: int,
    budget: int,
    description: str,
    timesteps: int | None = None,
) -> None:
    """Write the tuned method config (every setting spelled out, a header saying how).

    A trained method's (``training_search_space``, ``train.*`` names) goes to ``train`` and its
    models are renamed ``<stem>-tuned.seed<i>.zip``, to be retrained at full length.
    """
    seeds = f"{repeats} seed{'s' if repeats != 1 else ''}"
    chosen, tuned_train = _split(outcome.best_settings)
    trained = bool(tuned_train)
    defaults = {**entry.settings, **{TRAIN_PREFIX + k: v for k, v in (entry.train or {}).items()}}
    changed = [k for k in outcome.best_settings if outcome.best_settings[k] != defaults.get(k)]
    header = [
        f"Tuned settings of {source.as_posix()} ({entry.method}) on task {outcome.task},",
        "written by `contirob tune` (contirob_gym.benchmark.tuning; docs/design.md §5).",
        f"Seeded Optuna TPE (seed {seed}), {outcome.n_trials} trials ({outcome.failed} failed);",
        f"study {outcome.study_name} in {outcome.study_path.name}. Each trial: the first "
        f"{targets} targets",
        f"of the val split (never test) x {seeds} at a budget of {budget} evaluations.",
        "Objective: mean over targets of the per-target mean over seeds of",
        "  log10(max(f, 1e-300) / max(optimum, 1e-12)), f the final fitness (lower is better).",
        f"Default settings (trial 0): {outcome.default_value:.4f}; tuned (trial "
        f"{outcome.best_trial}): {outcome.best_value:.4f}.",
    ]
    if outcome.best_trial != outcome.top_trial:
        header.append(
            f"The best trial ({outcome.top_trial}: {outcome.top_value:.4f}) is within "
            f"{MIN_IMPROVEMENT:g} of the default: the default is kept."
        )
    header.append(f"Changed from the default: {', '.join(changed) if changed else 'nothing'}.")
    settings = {k: _yaml_value(v) for k, v in chosen.items()}
    train = dict(entry.train) if entry.train is not None else None
    if trained:
        full = (train or {}).get("total_timesteps")
        header.append(
            f"Each trial trained one model (seed {TUNING_TRAIN_SEED}) for {timesteps or full} "
            f"env steps (full length {full}). Retrain: contirob train {entry.method} <this file>."
        )
        raw = yaml.safe_load(source.read_text()) or {}
        raw_settings = raw.get("settings") or {}
        for key in ("models_sha256", "model_sha256"):
            settings.pop(key, None)
        n_models = len(raw_settings.get("models") or [None])
        models = [f"{source.stem}-tuned.seed{i}.zip" for i in range(n_models)]
        settings["models"] = models
        if "model" in settings:
            settings["model"] = models[0]
        train = {**(train or {}), **tuned_train}
        if "n_steps" in train and "n_envs" in train:
            train["batch_size"] = min(
                int(train["batch_size"]), int(train["n_steps"] * train["n_envs"])
            )
    data = {"method": entry.method, "description": description, "settings": settings}
    if train is not None:
        data["train"] = {k: _yaml_value(v) for k, v in train.items()}
    text = "".join(f"# {line}\n" for line in header)
    text += yaml.safe_dump(data, sort_keys=False, default_flow_style=False)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)


def tune(
    method_config: str | Path,
    task: str,
    n_trials: int = DEFAULT_TRIALS,
    targets: int = DEFAULT_TARGETS,
    repeats: int = DEFAULT_REPEATS,
    budget: int = DEFAULT_BUDGET,
    workers: int = 1,
    seed: int = 0,
    progress: bool = True,
    timesteps: int | None = None,
) -> TuneOutcome:
    """Tune a method config's :attr:`search_space` on ``task``'s ``val`` split (module docstring).

    A trained method (an RL policy, with a ``training_search_space``) is tuned the same way:
    each Optuna trial trains one model with the trial's settings on the ``train`` split
    (:func:`trained_entry`, seed :data:`TUNING_TRAIN_SEED` for every trial) for ``timesteps``
    env steps (a training-length proxy; ``None``: the config's full length; how well a proxy
    ranks settings as full training does is measured by :func:`proxy_rank_correlation`), and
    the model is scored on ``val`` as above (one run per target: one model).

    Parameters
    ----------
    method_config : str or Path
        Method YAML (``configs/methods/cmaes.yaml``); its settings are the default (trial 0) and
        every setting outside the search space stays as it is.
    task : str
        Protocol-2 task (:func:`contirob_gym.tasks.get_task`).
    n_trials : int
        Finished Optuna trials the study should hold (an existing study is continued).
    targets : int
        First ``targets`` shapes of the ``val`` split.
    repeats : int
        Seeds per target (deterministic methods: 1).
    budget : int
        Evaluations per run.
    workers : int
        Processes for the runs of one trial (1: this process). Never changes a value.
    seed : int
        Seed of the TPE sampler and of the runs (:func:`tuning_run_seed`).
    progress : bool
        Show a tqdm bar of the runs.
    timesteps : int, optional
        Training length of each trial of a trained method (ignored by the others).

    Returns
    -------
    TuneOutcome

    Raises
    ------
    TuningError
        The method has nothing to tune, is unbudgeted, or the options are invalid / differ from a
        stored study's.
    ConfigError
        The method config is invalid.
    """
    import optuna
    from tqdm import tqdm

    from contirob_gym.tasks import get_task

    for name, value, low in [("n_trials", n_trials, 1), ("targets", targets, 1),
                             ("repeats", repeats, 1), ("budget", budget, 1),
                             ("workers", workers, 1), ("seed", seed, 0)]:  # fmt: skip
        if not isinstance(value, int) or isinstance(value, bool) or value < low:
            raise TuningError(f"{name} must be an integer >= {low}, got {value!r}")
    source = Path(method_config)
    entry = load_method_config(source)
    info = get_method(entry.method)
    space = tuning_space(info.cls)
    trained = bool(getattr(info.cls, "training_search_space", {}))
    if not space:
        raise TuningError(f"method {entry.method!r} has nothing to tune (empty search_space)")
    if not info.budgeted:
        raise TuningError(f"method {entry.method!r} is an unbudgeted reference; it is not tuned")
    if timesteps is not None and (not isinstance(timesteps, int) or timesteps < 1):
        raise TuningError(f"timesteps must be an integer >= 1, got {timesteps!r}")
    protocol = int(entry.settings.get("protocol", 2)) if trained else 2
    try:
        get_task(task, protocol)
    except ValueError as exc:
        raise TuningError(str(exc)) from None
    if trained and task != entry.settings.get("task"):
        raise TuningError(f"{source} trains on task {entry.settings.get('task')!r}, not {task!r}")
    n_val = len(get_task(task, protocol).targets(TUNING_SPLIT).ids)
    if targets > n_val:
        raise TuningError(f"targets={targets} but the {task} val split has {n_val} shapes")
    base = dict(entry.settings)
    base_train = dict(entry.train or {})
    if trained:
        base.update({TRAIN_PREFIX + k: v for k, v in base_train.items()})
        n_runs = targets  # one trained model: one run per target
    else:
        n_runs = len(plan(entry, task, targets, repeats, budget, seed))
    eff_repeats = n_runs // targets

    study_path, config_path, study_name = tuning_paths(source, task)
    study_path.parent.mkdir(parents=True, exist_ok=True)
    attrs = {
        "method": entry.method,
        "base_settings": base,
        "source": source.as_posix(),
        "task": task,
        "split": TUNING_SPLIT,
        "targets": targets,
        "repeats": eff_repeats,
        "budget": budget,
        "seed": seed,
        "run_seed": tuning_run_seed(seed),
        "objective": OBJECTIVE,
        "protocol": protocol,
    }
    if trained:
        attrs.update({"base_settings": dict(entry.settings), "base_train": base_train,
                      "timesteps": timesteps, "train_seed": TUNING_TRAIN_SEED})  # fmt: skip
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    storage = optuna.storages.RDBStorage(f"sqlite:///{study_path.resolve()}")
    # load first (to know how many trials are finished), then seed the sampler with that count
    study = optuna.create_study(
        storage=storage, study_name=study_name, direction="minimize", load_if_exists=True
    )
    _check_study(study, attrs, study_path)
    _stale_to_failed(study, storage)
    done_before = len(_finished(study))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        sampler = optuna.samplers.TPESampler(
            seed=int(np.random.SeedSequence([seed, done_before]).generate_state(1)[0]),
            multivariate=True,
            group=True,  # the default trial lacks settings whose default is null
        )
    study = optuna.load_study(study_name=study_name, storage=storage, sampler=sampler)
    if _needs_default(study):
        fixed = {k: _yaml_value(base[k]) for k in space if _recordable(base[k], space[k])}
        study.enqueue_trial(fixed, user_attrs={DEFAULT_ATTR: True})

    runs = _Runs(workers)
    to_run = max(0, n_trials - done_before)
    bar = tqdm(
        total=to_run * n_runs,
        unit="run",
        desc=study_name,
        disable=not progress,
        dynamic_ncols=True,
    )

    def objective(trial: optuna.Trial) -> float:
        if trial.user_attrs.get(DEFAULT_ATTR):
            settings = dict(base)
            for name, param in space.items():  # record the fixed values (null ones stay out)
                if _recordable(base[name], param):
                    param.suggest(trial, name)
        else:
            settings = {**base, **{n: p.suggest(trial, n) for n, p in space.items()}}
        settings = {k: _yaml_value(v) for k, v in settings.items()}
        trial.set_user_attr("settings", settings)
        with tempfile.TemporaryDirectory(prefix="contirob-tune-") as tmp:
            start = time.perf_counter()
            try:
                if trained:
                    values = {k: settings[k] for k in space}
                    trial_entry = trained_entry(source, entry, values, Path(tmp), timesteps)
                else:
                    trial_entry = load_method_config(source, {k: settings[k] for k in space})
            except (ConfigError, ValueError) as exc:  # a combination the adapter rejects
                trial.set_user_attr("error", str(exc))
                raise _TrialFailed(str(exc)) from None
            specs = plan(trial_entry, task, targets, repeats, budget, seed, protocol)
            results = runs(specs, lambda: bar.update(1))
        trial.set_user_attr("seconds", round(time.perf_counter() - start, 3))
        trial.set_user_attr("evaluations", int(sum(r.evaluations for r in results)))
        failed = [r for r in results if r.status != "ok"]
        if failed:
            trial.set_user_attr("error", failed[0].error)
            raise _TrialFailed(f"{len(failed)} run(s) failed; first:\n{failed[0].error}")
        return objective_value(specs, results)

    def show(study: optuna.Study, frozen: optuna.trial.FrozenTrial) -> None:
        if frozen.user_attrs.get(DEFAULT_ATTR) and frozen.value is None:
            study.stop()  # the default settings failed: reported below, no point going on
        try:
            best = f"{study.best_value:.4f}"
        except ValueError:
            best = "-"
        bar.set_postfix_str(f"trial {frozen.number + 1}/{n_trials} best {best}")

    start = time.perf_counter()
    try:
        if to_run:
            study.optimize(objective, n_trials=to_run, catch=(_TrialFailed,), callbacks=[show])
    finally:
        bar.close()
        runs.close()
    wall = time.perf_counter() - start

    finished = _finished(study)
    complete = [t for t in finished if t.value is not None]
    tried = [t for t in finished if t.user_attrs.get(DEFAULT_ATTR)]
    defaults = [t for t in tried if t.value is not None]
    if not defaults:
        error = tried[-1].user_attrs.get("error", "") if tried else "the default trial did not run"
        raise TuningError(f"the default settings of {source} failed on {task}/val:\n{error}")
    default = defaults[0]
    top = min(complete, key=lambda t: (t.value, t.number))
    assert default.value is not None and top.value is not None  # (complete trials)
    best = top if default.value - top.value > MIN_IMPROVEMENT else default
    assert best.value is not None
    outcome = TuneOutcome(
        method=entry.method,
        task=task,
        study_path=study_path,
        study_name=study_name,
        config_path=config_path,
        n_trials=len(finished),
        ran=len(finished) - done_before,
        failed=len(finished) - len(complete),
        runs_per_trial=n_runs,
        default_value=float(default.value),
        best_value=float(best.value),
        default_settings=dict(default.user_attrs["settings"]),
        best_settings=dict(best.user_attrs["settings"]),
        best_trial=best.number,
        wall_time=wall,
        top_trial=top.number,
        top_value=float(top.value),
    )
    data = yaml.safe_load(source.read_text()) or {}
    what = str(data.get("description") or entry.method)
    description = f"{what}; tuned on {task}/val"
    write_tuned_config(
        config_path,
        entry,
        source,
        outcome,
        seed,
        targets,
        eff_repeats,
        budget,
        description,
        timesteps=timesteps if trained else None,
    )
    load_method_config(config_path)  # the written config must load
    return outcome


def _fmt(settings: dict, names: Sequence[str]) -> str:
    parts = []
    for name in names:
        value = settings[name]
        parts.append(f"{name}={value:.4g}" if isinstance(value, float) else f"{name}={value}")
    return " ".join(parts)


def summary(outcome: TuneOutcome) -> str:
    """The printed summary of a tuning."""
    names = list(tuning_space(get_method(outcome.method).cls))
    delta = outcome.best_value - outcome.default_value
    lines = [
        f"## {outcome.study_name}: {outcome.n_trials} trials ({outcome.ran} run now, "
        f"{outcome.failed} failed), {outcome.runs_per_trial} runs per trial on val",
        f"objective: {OBJECTIVE}",
        f"default (trial 0): {outcome.default_value:9.4f}  {_fmt(outcome.default_settings, names)}",
        f"tuned (trial {outcome.best_trial}):".ljust(19)
        + f"{outcome.best_value:9.4f}  {_fmt(outcome.best_settings, names)}",
        f"improvement: {-delta:.4f} decades of fitness / optimum"
        + (
            f" (best trial {outcome.top_trial} at {outcome.top_value:.4f} is within "
            f"{MIN_IMPROVEMENT:g} of the default: default kept)"
            if outcome.best_trial != outcome.top_trial
            else ""
        ),
        f"study:  {outcome.study_path} (study {outcome.study_name})",
        f"config: {outcome.config_path}",
        f"wall time: {outcome.wall_time:.1f} s",
    ]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None, prog: str = "contirob tune") -> int:
    """``contirob tune``: exit code 0 on success, 2 on bad options or an untunable method."""
    parser = argparse.ArgumentParser(
        prog=prog,
        description=(
            "Tune a method's settings (its search_space) on a task's val split with a seeded "
            "Optuna TPE (never on test). Every method gets the same tuning budget: N trials, "
            "each on the first M val targets x R seeds (deterministic methods: 1) at budget B; "
            "trial 0 is the config's own settings, kept unless a trial beats it by more than "
            f"{MIN_IMPROVEMENT:g}. Objective (lower is better): mean over "
            "targets of the per-target mean of log10(max(f, 1e-300) / max(optimum, 1e-12)), "
            "f the final fitness. Writes <config dir>/tuned/<task>/<stem>.study.sqlite (study "
            "<stem>@<task>) and the tuned method config <config dir>/tuned/<task>/<stem>.yaml. "
            "Re-running with an existing study continues it up to N finished trials "
            "(load_if_exists); the options must match the stored study's."
        ),
    )
    add_config_arguments(parser, "cmaes", "tune")
    parser.add_argument("--task", required=True, help="protocol-2 task, e.g. paper, synthetic")
    parser.add_argument("--trials", type=int, default=DEFAULT_TRIALS,
                        help=f"Optuna trials in the study (default: {DEFAULT_TRIALS})")  # fmt: skip
    parser.add_argument("--targets", type=int, default=DEFAULT_TARGETS,
                        help=f"first M val targets (default: {DEFAULT_TARGETS})")  # fmt: skip
    parser.add_argument("--repeats", type=int, default=DEFAULT_REPEATS,
                        help=f"seeds per target (default: {DEFAULT_REPEATS}; "
                        "deterministic methods: 1)")  # fmt: skip
    parser.add_argument("--budget", type=int, default=DEFAULT_BUDGET,
                        help=f"evaluations per run (default: {DEFAULT_BUDGET})")  # fmt: skip
    parser.add_argument("--workers", type=int, default=2,
                        help="processes for the runs of a trial (default: 2); never changes a "
                        "value")  # fmt: skip
    parser.add_argument("--seed", type=int, default=0,
                        help="seed of the sampler and of the runs (default: 0)")  # fmt: skip
    parser.add_argument("--timesteps", type=int, default=None,
                        help="training length of each trial of an RL method (a proxy for the "
                        "full length; default: the config's total_timesteps)")  # fmt: skip
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    args = parser.parse_args(None if argv is None else list(argv))
    try:
        outcome = tune(
            working_copy(resolve_config(args.config, "method"), args.out),
            args.task,
            n_trials=args.trials,
            targets=args.targets,
            repeats=args.repeats,
            budget=args.budget,
            workers=args.workers,
            seed=args.seed,
            progress=not args.no_progress,
            timesteps=args.timesteps,
        )
    except (ConfigError, TuningError) as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return 2
    print()
    print(summary(outcome))
    return 0


def rl_tune_main(argv: Sequence[str], prog: str, method: str) -> int:
    """``contirob tune-ppo CONFIG``: :func:`tune` of an RL config on its own task with
    ``tune-ppo``'s options (``--timesteps`` default a tenth of the full length)."""
    from contirob_gym.commands.benchmark import tune_ppo_parser

    args = tune_ppo_parser(prog).parse_args(list(argv))
    try:
        source = working_copy(resolve_config(args.config, "method"), args.out)
        entry = load_method_config(source)
        if entry.method != method:
            raise TuningError(f"{source}: method must be {method!r}, got {entry.method!r}")
        assert entry.train is not None  # a trained method's entry always has train settings
        timesteps = int(args.timesteps or max(int(entry.train["total_timesteps"]) // 10, 1))
        outcome = tune(source, entry.settings["task"], n_trials=args.trials,
                       targets=args.targets, repeats=1, budget=args.budget, workers=1,
                       seed=args.seed, progress=not args.no_progress,
                       timesteps=timesteps)  # fmt: skip
    except (ConfigError, TuningError) as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return 2
    print()
    print(summary(outcome))
    return 0


def val_score(
    method_config: str | Path,
    values: dict,
    timesteps: int | None,
    targets: int = DEFAULT_TARGETS,
    budget: int = DEFAULT_BUDGET,
    seed: int = 0,
) -> float:
    """The tuning objective on ``val`` of an RL config with ``values`` (settings and
    ``train.*``), one model trained for ``timesteps`` (``None``: full length) with
    :data:`TUNING_TRAIN_SEED`: what one Optuna trial of :func:`tune` computes."""
    source = Path(method_config)
    entry = load_method_config(source)
    protocol = int(entry.settings.get("protocol", 2))
    with tempfile.TemporaryDirectory(prefix="contirob-proxy-") as tmp:
        trial_entry = trained_entry(source, entry, values, Path(tmp), timesteps)
        specs = plan(trial_entry, entry.settings["task"], targets, 1, budget, seed, protocol)
        results = [_run(spec) for spec in specs]
    failed = [r for r in results if r.status != "ok"]
    if failed:
        raise RuntimeError(f"{len(failed)} val run(s) failed; first:\n{failed[0].error}")
    return objective_value(specs, results)


def proxy_rank_correlation(
    method_config: str | Path,
    settings: Sequence[dict],
    proxy_timesteps: int,
    full_timesteps: int | None = None,
    targets: int = DEFAULT_TARGETS,
    budget: int = DEFAULT_BUDGET,
    seed: int = 0,
) -> dict:
    """How well trainings of ``proxy_timesteps`` rank settings as full trainings do.

    Each of ``settings`` (values of the method's tuning space: settings and ``train.*``) is
    trained at both lengths and scored on ``val`` (:func:`val_score`); the agreement is
    Spearman's rank correlation ``rho = 1 - 6 sum d_i^2 / (n (n^2 - 1))`` of the two score lists
    (``scipy.stats.spearmanr``, with ties averaged). A proxy is fit for tuning only where ``rho``
    is high (issue 22 item 3: measured and shown).

    Parameters
    ----------
    method_config : str or Path
        An RL method config (``ppo``, ``sac``).
    settings : sequence of dict, at least 3
        The settings compared.
    proxy_timesteps : int
        Training length of the proxy.
    full_timesteps : int, optional
        Full training length (default: the config's ``train.total_timesteps``).
    targets, budget, seed
        Of the ``val`` runs, as in :func:`tune`.

    Returns
    -------
    dict
        ``rho``, ``pvalue``, ``proxy`` and ``full`` (the scores, in the order of ``settings``).
    """
    from scipy.stats import spearmanr

    if len(settings) < 3:
        raise ValueError(f"a rank correlation needs at least 3 settings, got {len(settings)}")
    proxy = [val_score(method_config, s, proxy_timesteps, targets, budget, seed) for s in settings]
    full = [val_score(method_config, s, full_timesteps, targets, budget, seed) for s in settings]
    result = spearmanr(proxy, full)
    return {"rho": float(result.statistic), "pvalue": float(result.pvalue), "proxy": proxy,
            "full": full}  # fmt: skip


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
