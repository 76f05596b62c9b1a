"""The viewer's model: one task's ideal shapes, the model backbone of given coefficients, a run.

Everything drawn comes from the Python package (docs/design.md §§1 and 2): the backbone from
:func:`~contirob_gym.kinematics.forward_kinematics`, the objectives from
:func:`~contirob_gym.metrics.mse1` and :func:`~contirob_gym.metrics.mse2` of its division points
and TCP (the numbers of :func:`~contirob_gym.metrics.evaluate_coefficients`, with one integration
per shape). The page only projects the points it gets.
Every method returns plain JSON-ready data; bad input raises ``ValueError`` naming the argument.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from contirob_gym import datasets
from contirob_gym.datasets import ShapeSet
from contirob_gym.kinematics import (
    DEFAULT_SEGMENTS,
    N_DIVISIONS,
    division_points,
    forward_kinematics,
    tcp_vector,
)
from contirob_gym.metrics import mse1, mse2
from contirob_gym.tasks import Task, get_task
from contirob_gym.viewer._defaults import DEFAULT_TASK
from contirob_gym.viewer.runs import RunError, RunReplay

#: Segments of the drawn population backbones (the slider's model uses DEFAULT_SEGMENTS).
POPULATION_SEGMENTS = 24
#: The slider's backbone is integrated once, on a grid that contains the division points, and
#: gives the drawn nodes, the division points, the TCP and both objectives.
assert DEFAULT_SEGMENTS % N_DIVISIONS == 0
#: Decimals kept for drawn coordinates (far below a pixel).
DRAW_DECIMALS = 6


class ViewerError(ValueError):
    """The viewer cannot start with these options; the message names the option."""


def _points(a: np.ndarray) -> list:
    return np.round(a, DRAW_DECIMALS).tolist()


def parse_coeffs(text: str, n: int) -> np.ndarray:
    """Parse ``"c0,c1,..."`` into a float64 vector of shape ``(n,)``.

    Raises
    ------
    ValueError
        Not ``n`` comma-separated finite numbers.
    """
    parts = [p for p in str(text).split(",") if p.strip()]
    try:
        values = np.array([float(p) for p in parts], dtype=np.float64)
    except ValueError:
        raise ValueError(f"coeffs must be {n} comma-separated numbers, got {text!r}") from None
    if values.shape != (n,):
        raise ValueError(f"coeffs must be {n} comma-separated numbers, got {len(parts)}")
    if not np.all(np.isfinite(values)):
        raise ValueError("coeffs must be finite, got NaN or infinity")
    return values


@dataclass
class ViewerApp:
    """State shared by all requests (read-only after construction, so thread-safe).

    Attributes
    ----------
    task : Task
        The task whose targets are shown.
    split : str
        Split of the targets.
    shapes : ShapeSet
        ``task.targets(split)``.
    target_id : str
        The target shown first.
    run : RunReplay or None
        The run to replay.
    method : str or None
        Method label whose trial is replayed by default (``None``: the preferred one).
    notice : str
        A message for the page (the run's :attr:`RunReplay.notice`), ``""`` for none.
    """

    task: Task
    split: str
    shapes: ShapeSet
    target_id: str
    run: RunReplay | None = None
    method: str | None = None
    notice: str = ""

    def __post_init__(self) -> None:
        self._index = {str(v.item()): i for i, v in enumerate(self.shapes.ids)}
        self.index_of(self.target_id)

    @property
    def ids(self) -> list[str]:
        """Target ids of the split, in dataset order."""
        return list(self._index)

    def index_of(self, target_id: str) -> int:
        """Row of ``target_id`` in the split (``ValueError`` listing some valid ids)."""
        try:
            return self._index[str(target_id)]
        except KeyError:
            some = ", ".join(self.ids[:5])
            raise ValueError(
                f"target: no shape with id {target_id!r} in {self.task.name}/{self.split} "
                f"({len(self.ids)} shapes, ids {some}, ...)"
            ) from None

    def info(self) -> dict:
        """Task, split, bounds, target ids and the run overview (``/api/info``)."""
        lo, hi = self.task.bounds()
        K = self.task.K
        names = [f"c_{a}{i}" for a in "xy" for i in range(K)]
        run = None
        if self.run is not None:
            run = {
                "folder": str(self.run.folder),
                "n_trials": len(self.run.trials),
                "target_ids": self.run.target_ids,
                "failed": [
                    {k: t[k] for k in ("key", "label", "target_id", "repeat", "error_summary")}
                    for t in self.run.failed
                ],
            }
        return {
            "task": self.task.name,
            "dataset": self.shapes.version,
            "robot": self.shapes.robot,
            "split": self.split,
            "K": K,
            "length": self.shapes.length,
            "names": names,
            "lower": lo.tolist(),
            "upper": hi.tolist(),
            "ids": self.ids,
            "target": self.target_id,
            "notice": self.notice,
            "run": run,
        }

    def target(self, target_id: str) -> dict:
        """The ideal shape and its reference optimum (``/api/target``)."""
        i = self.index_of(target_id)
        s = self.shapes
        opt = s.optima.get(self.task.K)
        return {
            "id": str(target_id),
            "length": s.length,
            "backbone": _points(s.backbone[i]),
            "division_points": _points(s.division_points[i]),
            "tcp": _points(s.tcp[i]),
            "optimum": None
            if opt is None
            else {
                "fitness": float(opt.fitness[i]),
                "mse1": float(opt.mse1[i]),
                "mse2": float(opt.mse2[i]),
                "coeffs": opt.coeffs[i].reshape(-1).tolist(),
            },
        }

    def warm_up(self) -> None:
        """Compute one shape, so that the first slider move does not wait for numba's cache."""
        self.shape(np.zeros(2 * self.task.K), self.target_id)

    def check_coeffs(self, coeffs: np.ndarray, name: str = "coeffs") -> np.ndarray:
        """Refuse coefficients outside the task's box (never clipped)."""
        lo, hi = self.task.bounds()
        bad = np.flatnonzero((coeffs < lo) | (coeffs > hi))
        if bad.size:
            j = int(bad[0])
            raise ValueError(
                f"{name}[{j}] = {coeffs[j]} is outside the task's bounds [{lo[j]}, {hi[j]}]"
            )
        return coeffs

    def shape(self, coeffs: np.ndarray, target_id: str) -> dict:
        """Model backbone, division points, TCP, MSE1 and MSE2 of ``coeffs`` (``/api/shape``).

        Parameters
        ----------
        coeffs : ndarray, shape (2K,)
            Flat coefficients ``(c_x0, .., c_y{K-1})``.
        target_id : str
            The ideal shape the objectives are measured against.
        """
        start = time.perf_counter()
        K = self.task.K
        coeffs = self.check_coeffs(np.asarray(coeffs, dtype=np.float64).reshape(2 * K))
        i = self.index_of(target_id)
        s = self.shapes
        # one integration for everything: the division points s_i = i L / 8 and the tip are
        # nodes of the grid, identical to metrics.evaluate_coefficients' strided integration
        res = forward_kinematics(coeffs, s.length, DEFAULT_SEGMENTS, K=K)
        points = division_points(res)
        tcp = tcp_vector(res)
        m1 = float(mse1(points, s.division_points[i], s.length))
        m2 = float(mse2(tcp, s.tcp[i]))
        opt = s.optima.get(K)
        optimum = None if opt is None else float(opt.fitness[i])
        return {
            "coeffs": coeffs.tolist(),
            "target": str(target_id),
            "backbone": _points(res.positions),
            "division_points": _points(points),
            "tcp": _points(tcp),
            "mse1": m1,
            "mse2": m2,
            "fitness": m1 + m2,
            "excess": None if optimum is None else m1 + m2 - optimum,
            "compute_ms": 1e3 * (time.perf_counter() - start),
        }

    def run_view(self, target_id: str, key: str | None = None) -> dict:
        """The target's trials and the replay of one of them (``/api/run``).

        Returns a dict with ``trials`` (every trial of the target, failed ones included), the
        ``selected`` key, its ``generations`` (each with ``X``, ``F``, drawn ``backbones`` and the
        ``best`` member by ``MSE1 + MSE2``) and a ``message`` when there is nothing to replay.
        """
        if self.run is None:
            raise ValueError("run: the viewer was started without --run RUN_DIR")
        self.index_of(target_id)
        trials = self.run.trials_for(target_id)
        out: dict = {"target": str(target_id), "trials": trials, "selected": None,
                     "generations": [], "message": ""}  # fmt: skip
        if not trials:
            out["message"] = (
                f"the run has no trial for target {target_id!r} "
                f"(its targets: {', '.join(self.run.target_ids[:10])})"
            )
            return out
        if key is None:
            label = self.method if any(t["label"] == self.method for t in trials) else None
            key = self.run.default_trial(target_id, label)
        trial = next((t for t in trials if t["key"] == key), None)
        if trial is None:
            raise ValueError(f"trial: target {target_id!r} has no trial with key {key!r}")
        out["selected"] = key
        n_failed = sum(t["status"] != "ok" for t in trials)
        if trial["status"] != "ok":
            out["message"] = f"trial {key} FAILED: {trial['error_summary']}"
            return out
        gens = self.run.generations(trial["key"])  # (the key asked for, or the default's)
        for g, n_eval, x_rows, f_rows in gens:
            X = np.asarray(x_rows, dtype=np.float64).reshape(-1, 2 * self.task.K)
            F = np.asarray(f_rows, dtype=np.float64)
            res = forward_kinematics(X, self.shapes.length, POPULATION_SEGMENTS, K=self.task.K)
            out["generations"].append({
                "generation": int(g),
                "evaluations": int(n_eval),
                "X": X.tolist(),
                "F": F.tolist(),
                "backbones": _points(res.positions),
                "best": int(np.argmin(F.sum(axis=1))),
            })  # fmt: skip
        if not gens:
            out["message"] = (
                f"trial {key} ({trial['method']}) records no populations; only its final "
                f"coefficients can be shown"
            )
        if n_failed:
            out["message"] = (out["message"] + "; " if out["message"] else "") + (
                f"{n_failed} of {len(trials)} trials of this target FAILED (listed below)"
            )
        return out


def _task(name: str | None) -> Task:
    """The task named (default :data:`DEFAULT_TASK`); an error when its dataset is not built."""
    task = get_task(DEFAULT_TASK if name is None else name)
    if task.dataset != "synthetic" and task.dataset not in datasets.available():
        raise ViewerError(
            f"--task {task.name}: dataset {task.dataset!r} is not built yet (no "
            f"{task.dataset}.zip in {datasets.data_dir()}); use --task synthetic or build it "
            f"with 'contirob generate-dataset configs/dataset_{task.dataset}.yaml'"
        )
    return task


def build_app(
    task: str | None = None,
    split: str | None = None,
    target: str | None = None,
    run: str | Path | None = None,
    method: str | None = None,
) -> ViewerApp:
    """Resolve the command-line options into a :class:`ViewerApp`.

    Parameters
    ----------
    task : str, optional
        Task name; default the run's task, else :data:`DEFAULT_TASK` (``"paper"``, whose dataset
        v0 ships with the package).
    split : str, optional
        Split; default the run's split, else ``"test"``.
    target : str, optional
        Target id shown first; default the run's first target, else the split's first shape.
    run : path, optional
        A folder written by ``contirob run``.
    method : str, optional
        Method label to replay by default (needs ``run``).

    Raises
    ------
    ViewerError
        Any inconsistent or invalid option; the message names it.
    """
    try:
        replay = None if run is None else RunReplay.open(run)
    except RunError as exc:
        raise ViewerError(str(exc)) from None
    if method is not None and replay is None:
        raise ViewerError("--method needs --run RUN_DIR")
    notice = ""
    if replay is not None:
        run_task, run_split = replay.task_split()
        for opt, given, have in (("--task", task, run_task), ("--split", split, run_split)):
            if given is not None and given != have:
                raise ViewerError(f"{opt} {given}: the run {str(run)!r} is of {opt[2:]} {have!r}")
        task_obj, split = get_task(run_task), run_split
        notice = replay.notice
    else:
        try:
            task_obj = _task(task)
        except ValueError as exc:
            raise ViewerError(str(exc) if str(exc).startswith("--") else f"--task: {exc}") from None
        split = split or "test"
    try:
        shapes = task_obj.targets(split)
    except ValueError as exc:
        raise ViewerError(f"--split/--task: {exc}") from None
    ids = [str(v.item()) for v in shapes.ids]
    if target is None:
        target = replay.target_ids[0] if replay is not None else ids[0]
    elif str(target) not in ids:
        raise ViewerError(
            f"--target {target}: no such shape in {task_obj.name}/{split} "
            f"({len(ids)} shapes, ids {', '.join(ids[:5])}, ...)"
        )
    if replay is not None:
        if str(target) not in replay.target_ids:
            raise ViewerError(
                f"--target {target}: the run {str(run)!r} has no trial for it; its targets: "
                f"{', '.join(replay.target_ids[:10])}"
            )
        missing = [t for t in replay.target_ids if t not in ids]
        if missing:
            raise ViewerError(
                f"--run: targets {missing[:5]} of the run are not in {task_obj.name}/{split}; "
                f"was the dataset rebuilt since the run?"
            )
        try:
            replay.default_trial(str(target), method)
        except RunError as exc:
            raise ViewerError(str(exc)) from None
    return ViewerApp(task_obj, split, shapes, str(target), replay, method, notice)
