"""Export a run folder's database into a raw results file (``leaderboards/raw/<run>.csv``).

Reads ``RUN_DIR/results.sqlite`` (:class:`~contirob_gym.benchmark.store.RunStore`: trials, curves,
invocations) and writes one row per trial (:data:`~contirob_gym.leaderboard.raw.COLUMNS`), failed
trials included (with the last line of their traceback). The written file is read back with
:func:`~contirob_gym.leaderboard.raw.read_raw` before it replaces any earlier export, so an export
is always a valid raw file. Per trial it adds what the leaderboard needs and the store does not
keep as a column: the env id and dataset checksum (:func:`~contirob_gym.leaderboard.reference.
reference`), the evaluations to reach twice the optimum (from the best-so-far curve) and, for
learned methods, the training cost: the ``<model stem>.training.json`` that ``contirob train ppo``
wrote beside the evaluated model (checked against its SHA-256), or one given with
``training_costs``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

import yaml

from contirob_gym.leaderboard._common import write_export
from contirob_gym.leaderboard.raw import PROTOCOL, read_raw, write_raw
from contirob_gym.leaderboard.reference import first_reaching, reference

if TYPE_CHECKING:
    from contirob_gym.benchmark.store import RunStore

RESULTS_DB = "results.sqlite"


class ExportError(ValueError):
    """A run folder cannot be exported; the message names the folder and the trial."""


def _is_learned(method: str) -> bool:
    from contirob_gym.benchmark.protocol import get_method

    return get_method(method).cls.TrainSettings is not None


def load_training_cost(path: str | Path, model_sha256: str | None = None) -> tuple[int, float]:
    """``(env steps, seconds)`` of a training-cost JSON written by ``contirob train ppo``.

    Parameters
    ----------
    path : str or Path
        The JSON (keys ``timesteps`` and ``wall_time_s``).
    model_sha256 : str, optional
        When given, the JSON's ``model_sha256`` must match (the cost is of the evaluated model).
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise ExportError(f"{path}: cannot read the training cost JSON: {exc}") from None
    if not isinstance(data, dict) or "timesteps" not in data or "wall_time_s" not in data:
        raise ExportError(f"{path}: a training cost needs the keys 'timesteps' and 'wall_time_s'")
    if model_sha256 is not None and data.get("model_sha256") != model_sha256:
        raise ExportError(
            f"{path}: training cost of model {data.get('model_sha256')!r}, but the trials "
            f"evaluated model {model_sha256!r}"
        )
    return int(data["timesteps"]), float(data["wall_time_s"])


def training_cost_path(settings: dict) -> Path | None:
    """Where ``contirob train ppo`` wrote the cost of a learned method's model, if anywhere:
    ``<model stem>.training.json`` beside ``settings["model"]``."""
    model = settings.get("model")
    if not model:
        return None
    path = Path(model)
    return path.with_name(path.name.removesuffix(".zip") + ".training.json")


def open_run(run_dir: str | Path) -> RunStore:
    """The :class:`RunStore` of a run folder (``ExportError`` for a missing folder or database)."""
    from contirob_gym.benchmark.store import RunStore

    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise ExportError(f"run folder {str(run_dir)!r} not found")
    db = run_dir / RESULTS_DB
    if not db.is_file():
        raise ExportError(
            f"{run_dir}: no {RESULTS_DB}; not a run folder (make one with `contirob run CONFIG "
            f"--out {run_dir}`)"
        )
    return RunStore(db, readonly=True)


def run_rows(
    run_dir: str | Path, training_costs: dict[str, tuple[int | None, float | None]] | None = None
) -> tuple[list[dict], list[dict], dict]:
    """Raw rows, invocations and the last resolved config of a run folder."""
    training_costs = dict(training_costs or {})
    with open_run(run_dir) as store:
        trials = store.trials()
        invocations = store.invocations()
        curves = {t["key"]: store.curve(t["key"]) for t in trials if t["status"] == "ok"}
    if not trials:
        raise ExportError(f"{run_dir}: the run has no trials")
    config = stored_config(invocations)
    rows = []
    for t in trials:
        ref = reference(t["task"], t["split"])
        where = f"{run_dir}: trial {t['key']!r}"
        learned = _is_learned(t["method"])
        steps, secs = None, None
        if t["label"] in training_costs:
            if not learned:
                raise ExportError(f"{where}: training cost given for {t['label']!r}, not learned")
            steps, secs = training_costs[t["label"]]
        elif learned:
            settings = json.loads(t["settings"])
            cost = training_cost_path(settings)
            if cost is not None and cost.is_file():
                steps, secs = load_training_cost(cost, settings.get("model_sha256"))
        evals_2x = None
        if t["status"] == "ok":
            opt = ref.optimum_of(t["target_id"])
            if t["optimum"] != opt:
                raise ExportError(
                    f"{where}: stored optimum {t['optimum']!r} differs from the dataset's "
                    f"{opt!r}: the run was made on another build of dataset {ref.dataset}"
                )
            evals_2x = first_reaching(curves[t["key"]], ref.target_2x(opt))
        error = None
        if t["status"] != "ok":
            lines = [ln.strip() for ln in (t["error"] or "").splitlines() if ln.strip()]
            error = lines[-1] if lines else "failed without a traceback"
        rows.append(
            {
                "protocol": PROTOCOL,
                "env_id": ref.env_id,
                "task": t["task"],
                "dataset": ref.dataset,
                "dataset_checksum": ref.checksum,
                "split": t["split"],
                "K": ref.K,
                "budget": t["budget"],
                "run_seed": int(json.loads(t["seed"])[0]),
                "config_hash": t["config_hash"],
                "label": t["label"],
                "method": t["method"],
                "target_index": t["target_index"],
                "target_id": t["target_id"],
                "repeat": t["repeat"],
                "status": t["status"],
                "mse1": t["mse1"],
                "mse2": t["mse2"],
                "fitness": t["fitness"],
                "optimum": t["optimum"],
                "evaluations": t["evaluations"] if t["status"] == "ok" else None,
                "wall_time": t["wall_time"],
                "evals_to_2x": evals_2x,
                "learned": learned,
                "train_steps": steps,
                "train_time": secs,
                "error": error,
            }
        )
    unknown = sorted(set(training_costs) - {r["label"] for r in rows})
    if unknown:
        raise ExportError(f"{run_dir}: training cost given for unknown method label(s) {unknown}")
    return rows, invocations, config


def stored_config(invocations: list[dict]) -> dict:
    """The resolved config of a run's last invocation (``{}`` for a run without any)."""
    return yaml.safe_load(invocations[-1]["config"]) if invocations else {}


def run_protocol(config: dict) -> int:
    """Benchmark protocol of a run's resolved config (runs from before protocol 2 carry no
    ``protocol`` key: protocol 1)."""
    return int(config.get("protocol", 1))


def _stem(name: str | None, config: dict, run_dir: Path) -> str:
    name = name or str(config.get("name") or run_dir.name)
    if not name or "/" in name or name.startswith("."):
        raise ExportError(f"name must be a plain file stem, got {name!r}")
    return name


def export_run(
    run_dir: str | Path,
    root: str | Path = "leaderboards",
    name: str | None = None,
    training_costs: dict[str, tuple[int | None, float | None]] | None = None,
) -> Path:
    """Write ``<root>/raw/<name>.csv`` from a run folder; returns its path.

    The run's stored config decides the format: protocol 1 (this module's rows,
    :data:`~contirob_gym.leaderboard.raw.COLUMNS`), protocol 2
    (:mod:`~contirob_gym.leaderboard.export_v2`, :data:`~contirob_gym.leaderboard.raw_v2.COLUMNS`)
    or protocol 3 (:func:`contirob_gym.protocols.protocol3.board.export`:
    ``<root>/raw/protocol3/<name>.csv.gz``).

    Parameters
    ----------
    run_dir : str or Path
        A folder made by ``contirob run`` (holding ``results.sqlite``).
    root : str or Path
        The leaderboards folder.
    name : str, optional
        File stem (default: the run config's ``name``, else the folder name).
    training_costs : dict, optional
        Method label -> ``(env steps, seconds)`` of training, for learned (amortised) methods;
        protocol 2 otherwise asks the method's ``training_cost(settings)``.

    Raises
    ------
    ExportError
        Missing folder or database, a trial inconsistent with the dataset.
    RawResultsError
        The rows do not make a valid raw file (e.g. a run that mixes run seeds).
    """
    run_dir = Path(run_dir)
    with open_run(run_dir) as store:
        config = stored_config(store.invocations())
        if run_protocol(config) == 2:
            from contirob_gym.leaderboard.export_v2 import run_rows_v2, write_export_v2

            rows, invocations = run_rows_v2(run_dir, store, training_costs)
            return write_export_v2(run_dir, rows, invocations, root, _stem(name, config, run_dir))
        protocol = run_protocol(config)
    if protocol == 3:  # its own package: rows with coefficients and curves
        from contirob_gym.protocols.protocol3.board import export

        if training_costs:
            raise ExportError("protocol 3 reads training costs from the models' records")
        return export(run_dir, root, name)
    rows, invocations, config = run_rows(run_dir, training_costs)
    name = _stem(name, config, run_dir)
    return write_export(
        run_dir, rows, invocations, root, name, protocol=PROTOCOL, write=write_raw, read=read_raw
    )
