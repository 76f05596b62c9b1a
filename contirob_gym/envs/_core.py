"""Batched episode state and compiled step kernel shared by the single and the vector env.

:class:`ContinuumFitEnv` runs a :class:`Batch` of one row and
:class:`~contirob_gym.envs.vector.ContinuumFitVectorEnv` one of ``num_envs`` rows, so both apply
the same arithmetic in the same order and agree bit for bit. One :meth:`Batch.advance` call adds
the scaled actions to the coefficients (clipped to the task's box), integrates every row's
backbone (docs/design.md §1) and writes the two objectives of docs/design.md §2,

    MSE1 = (1/8) sum_{i=1}^{8} |p(s_i) - q_i|^2 / L^2,     MSE2 = |t(L) - t_ideal|^2,

with ``q_i`` the ideal points the reward sees (the noisy reading in the noisy-sensing variant), the
true fitness against the noise-free ideal points, the best-so-far fitness, the success flag and the
float32 observation. The compiled step is :func:`contirob_gym.kinematics.fused.advance` (kept
next to the integrator it calls, so that numba's disk cache sees every change).
"""

from __future__ import annotations

import sys
import warnings
from dataclasses import dataclass, field
from types import FrameType
from typing import Any, cast

import numba
import numpy as np

from contirob_gym.datasets import ShapeSet
from contirob_gym.envs.reading import TargetReading
from contirob_gym.kinematics import N_DIVISIONS, fused
from contirob_gym.tasks import Sensing, Task

#: Observation layout (flat float32): index ranges of the blocks; coefficients follow at 54.
IDEAL_POINTS = slice(0, 3 * N_DIVISIONS)
MODEL_POINTS = slice(3 * N_DIVISIONS, 6 * N_DIVISIONS)
IDEAL_TCP = slice(6 * N_DIVISIONS, 6 * N_DIVISIONS + 3)
MODEL_TCP = slice(6 * N_DIVISIONS + 3, 6 * N_DIVISIONS + 6)
COEFFS_START = 6 * N_DIVISIONS + 6
#: Box half-width of the (possibly noisy) ideal-point block of the observation, in units of L.
IDEAL_POINT_LIMIT = 2.0
#: Largest accepted ``sensor_noise`` (units of L): a 20-sigma reading still lies in the box.
MAX_SENSOR_NOISE = 0.05
#: Largest |coordinate| / L accepted in a target set (physics rods may stretch slightly).
MAX_TARGET_EXTENT = 1.5
#: Sensing modes of the env (its ``sensing`` keyword): ``"legacy"`` (the ``-v0``/``-v1`` ids' own
#: rules: every point observed, ``sensor_noise`` drawn afresh per step, ``success_factor`` and
#: ``success_atol``) or ``"task"`` (the task's sensing contract and its protocol's success rule).
SENSING_MODES = ("legacy", "task")
#: Start modes: straight backbone, or uniform in the central half of the coefficient box.
STARTS = ("zeros", "random")
RANDOM_START_FRACTION = 0.5
#: Keys that ``reset(options=...)`` accepts.
RESET_OPTIONS = ("target_index", "start")
#: Deprecated reset option names -> their current names (still accepted, with a warning).
DEPRECATED_RESET_OPTIONS = {"target_id": "target_index"}
#: Keys of every ``info`` dict, in order.
INFO_KEYS = (
    "mse1",
    "mse2",
    "fitness",
    "best_fitness",
    "optimum",
    "evaluations",
    "is_success",
    "target_index",
    "target_id",
    "coeffs",
)
# columns of Batch.state
_MSE1, _MSE2, _FIT, _BEST, _THRESH, _OPT = range(6)


def obs_size(K: int) -> int:
    """Length of the observation vector for ``K`` modes per axis: ``54 + 2K``."""
    return COEFFS_START + 2 * K


def load_targets(task: Task, split: str) -> ShapeSet:
    """The task's ideal shapes of ``split`` (read-only arrays).

    No cache of its own: dataset archives are cached by :mod:`contirob_gym.datasets` (keyed by
    data folder), so env copies stay cheap and never see stale or mutated targets.
    """
    return task.targets(split)


def clear_target_cache() -> None:
    """Empty the dataset cache (:func:`contirob_gym.datasets.clear_cache`)."""
    from contirob_gym import datasets

    datasets.clear_cache()


@dataclass(frozen=True)
class EnvConfig:
    """Validated constructor arguments of :class:`ContinuumFitEnv` (see its docstring)."""

    task: Task
    split: str
    max_step: float
    start: str
    sensor_noise: float
    success_factor: float
    success_atol: float
    n_segments: int
    sensing_mode: str = "legacy"
    sensing: Sensing = field(default_factory=Sensing)
    target: TargetReading | None = None

    @property
    def per_target(self) -> bool:
        """Whether the observed ideal points are the task's fixed reading of each target."""
        return self.sensing_mode == "task" and not self.sensing.exact


def _finite_float(value: Any, name: str, low: float, high: float = np.inf) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number in [{low}, {high}], got {value!r}") from None
    if not np.isfinite(out) or not low <= out <= high:
        raise ValueError(f"{name} must be a finite number in [{low}, {high}], got {value!r}")
    return out


class Batch:
    """State of ``n`` independent episodes of one :class:`EnvConfig`, stepped together.

    Parameters
    ----------
    config : EnvConfig
        Validated env arguments.
    n : int
        Number of rows (episodes).
    n_threads : int
        Threads of :meth:`advance`: the rows are split into up to ``n_threads`` chunks of at
        least 16 rows run in parallel (bit-identical results; 1 = the serial kernel).

    Attributes
    ----------
    coeffs : ndarray, shape (n, 2, K)
        Current coefficients.
    actions : ndarray, shape (n, 2K)
        Scratch buffer: the actions of the next :meth:`advance`.
    act : ndarray of bool, shape (n,)
        Which rows :meth:`advance` applies an action to (the others are only evaluated).
    state : ndarray, shape (n, 6)
        Per row: ``mse1, mse2, fitness, best_fitness, success threshold, optimum``.
    evals : ndarray of int64, shape (n,)
        Evaluations charged in the current episode.
    success : ndarray of bool, shape (n,)
        ``fitness <= threshold`` after the last action.
    target : ndarray of int64, shape (n,)
        Index of each row's ideal shape in the split (``info["target_index"]``).
    target_ids : ndarray of object, shape (n_targets,)
        The split's dataset ids as strings, ``str(shapes.ids[i].item())``
        (``info["target_id"]``).
    obs : ndarray of float32, shape (n, 54 + 2K)
        Observations (see the env's Observation Space table).
    shapes : ShapeSet or None
        The split the episodes draw from; ``None`` for a target given as data
        (``config.target``, a :class:`~contirob_gym.envs.reading.TargetReading`): then the one
        target is its reading (true and seen points alike, no sensor noise), no dataset is
        loaded, the optimum is unknown (``nan``) and no row ever succeeds.
    """

    def __init__(self, config: EnvConfig, n: int, n_threads: int = 1) -> None:
        self.config = config
        self.K = K = config.task.K
        reading = config.target
        self.shapes: ShapeSet | None
        if reading is None:
            self.shapes = shapes = load_targets(config.task, config.split)
            self.length = float(shapes.length)
            self.n_targets = len(shapes)
            self.target_ids = np.array([str(i) for i in shapes.ids.tolist()], dtype=object)
            self.ideal_points = np.ascontiguousarray(shapes.division_points, dtype=np.float64)
            self.ideal_tcp = np.ascontiguousarray(shapes.tcp, dtype=np.float64)
        else:
            self.shapes = None
            self.length = reading.length
            self.n_targets = 1
            self.target_ids = np.array([reading.target_id], dtype=object)
            points = np.array(reading.points[None], dtype=np.float64)
            if config.sensing_mode == "task" and config.sensing.partial:
                points[:, ~config.sensing.mask] = 0.0  # unsensed points read as 0 (Task.reading)
            self.ideal_points = points
            self.ideal_tcp = np.array(reading.tcp[None], dtype=np.float64)
        if self.ideal_points.shape != (self.n_targets, N_DIVISIONS, 3):
            raise ValueError(
                f"task {config.task.name!r}: division_points must have shape "
                f"({self.n_targets}, {N_DIVISIONS}, 3), got {self.ideal_points.shape}"
            )
        extent = np.abs(self.ideal_points).max() / self.length
        if not extent <= MAX_TARGET_EXTENT:
            raise ValueError(
                f"task {config.task.name!r}/{config.split}: ideal points reach {extent:.3g} L "
                f"from the base; at most {MAX_TARGET_EXTENT} L fits the observation space"
            )
        if reading is None:
            self.optimum = np.ascontiguousarray(shapes.optimum(K).fitness, dtype=np.float64)
        else:  # a reading carries no optimum: whoever holds it decides success
            self.optimum = np.full(1, np.nan)
        lo, hi = config.task.bounds()
        # rows: lower and upper bounds, centre, half-width, reciprocal half-width
        half = 0.5 * (hi - lo)
        self.box = np.ascontiguousarray(np.stack([lo, hi, 0.5 * (lo + hi), half, 1.0 / half]))
        self.coeffs = np.zeros((n, 2, K))
        self.actions = np.zeros((n, 2 * K))
        self.act = np.zeros(n, dtype=np.bool_)
        self.true = np.zeros((n, N_DIVISIONS, 3))
        # a target given as data is seen as given: the reading is both what the reward and the
        # info's fitness compare with (the truth is not here), and no noise is drawn
        separate = (config.sensor_noise > 0 or config.per_target) and reading is None
        self.seen = np.zeros((n, N_DIVISIONS, 3)) if separate else self.true
        # the task's readings of every target (sensing="task" on a task not exactly sensed)
        self.readings: np.ndarray | None = None
        if config.per_target and reading is None:
            readings = np.stack([config.task.reading(config.split, i) for i in range(len(shapes))])
            readings.flags.writeable = False
            self.readings = readings
        self.mask = config.sensing.mask
        self.partial = config.sensing_mode == "task" and config.sensing.partial
        self.tcp = np.zeros((n, 3))
        # structure-of-arrays work buffers of the kernel, in contiguous chunks of `per` rows
        self.n_chunks, self.cxs, self.cys, self.out_p, self.out_r = chunk_buffers(n, K, n_threads)
        self.state = np.zeros((n, 6))
        self.evals = np.zeros(n, dtype=np.int64)
        self.success = np.zeros(n, dtype=np.bool_)
        self.target = np.zeros(n, dtype=np.int64)
        self.obs = np.zeros((n, obs_size(K)), dtype=np.float32)
        self.stride = -(-config.n_segments // N_DIVISIONS)
        self.noise_scale = (
            0.0 if config.per_target or reading is not None else config.sensor_noise * self.length
        )
        self.basis = fused.gauss_basis(self.stride * N_DIVISIONS, K)

    # ------------------------------------------------------------------ reset
    def _target_index(self, value: Any) -> int:
        n = self.n_targets
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or not 0 <= value < n:
            raise ValueError(
                f"options['target_index'] must be an integer in [0, {n - 1}] (the "
                f"{self.config.split!r} split of task {self.config.task.name!r} has {n} shapes), "
                f"got {value!r}"
            )
        return int(value)

    def _start(self, value: Any, rng: np.random.Generator) -> np.ndarray:
        K = self.K
        if isinstance(value, str):
            if value == "zeros":
                return np.zeros((2, K))
            if value == "random":
                u = rng.uniform(-1.0, 1.0, 2 * K)
                return (self.box[2] + RANDOM_START_FRACTION * self.box[3] * u).reshape(2, K)
            raise ValueError(f"start must be one of {list(STARTS)} or coefficients, got {value!r}")
        try:
            c = np.array(value, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(
                f"options['start'] must be one of {list(STARTS)} or {2 * K} coefficients, "
                f"got {value!r}"
            ) from None
        if c.shape not in ((2 * K,), (2, K)):
            raise ValueError(
                f"options['start'] coefficients must have shape ({2 * K},) or (2, {K}), "
                f"got shape {c.shape}"
            )
        flat = c.reshape(-1)
        if not np.all(np.isfinite(flat)):
            raise ValueError("options['start'] coefficients must be finite, got NaN or infinity")
        if np.any(flat < self.box[0]) or np.any(flat > self.box[1]):
            raise ValueError(
                f"options['start'] coefficients must lie in the task's bounds "
                f"[{self.box[0].min():.6g}, {self.box[1].max():.6g}], got {flat.tolist()}"
            )
        return flat.reshape(2, K)

    def reset_row(self, b: int, rng: np.random.Generator, options: dict | None) -> None:
        """Start a new episode in row ``b``; random draws in the order target, start, reading.

        ``options`` as returned by :func:`reset_options` (current names only)."""
        opts = {} if options is None else options
        if not isinstance(opts, dict):
            raise ValueError(f"options must be a dict or None, got {type(opts).__name__}")
        unknown = sorted(set(opts) - set(RESET_OPTIONS), key=str)
        if unknown:
            raise ValueError(
                f"unknown reset option(s) {unknown}; valid options: {list(RESET_OPTIONS)}"
            )
        tid = opts.get("target_index")
        tid = int(rng.integers(self.n_targets)) if tid is None else self._target_index(tid)
        self.coeffs[b] = self._start(opts.get("start", self.config.start), rng)
        self._begin(b, tid)
        if self.noise_scale > 0:
            self.read(b, rng)

    def reset_rows(self, rows: np.ndarray, rngs: list[np.random.Generator]) -> None:
        """:meth:`reset_row` with default options for every row in ``rows`` (the autoreset).

        Each row draws from its own generator in :meth:`reset_row`'s order (target, start,
        reading), so the episodes are the same as row by row; the bookkeeping is vectorised.
        """
        tids = np.empty(len(rows), dtype=np.int64)
        random_start = self.config.start == "random"
        for k, (b, rng) in enumerate(zip(rows, rngs, strict=True)):
            tids[k] = rng.integers(self.n_targets)
            if random_start:
                self.coeffs[b] = self._start("random", rng)
        if not random_start:
            self.coeffs[rows] = 0.0
        self._begin(rows, tids)
        if self.noise_scale > 0:
            for b, rng in zip(rows, rngs, strict=True):
                self.read(b, rng)

    def _begin(self, rows: int | np.ndarray, tids: int | np.ndarray) -> None:
        """Point ``rows`` at the ideal shapes ``tids`` and clear their episode bookkeeping."""
        self.target[rows] = tids
        self.true[rows] = self.ideal_points[tids]
        if self.readings is not None:
            self.seen[rows] = self.readings[tids]
        self.tcp[rows] = self.ideal_tcp[tids]
        opt = self.optimum[tids]
        self.state[rows, _BEST] = np.inf
        self.state[rows, _THRESH] = self.config.success_factor * opt + self.config.success_atol
        if self.config.target is not None:  # no optimum: the env never succeeds by itself
            self.state[rows, _THRESH] = -np.inf
        self.state[rows, _OPT] = opt
        self.evals[rows] = 0
        self.success[rows] = False
        self.act[rows] = False

    def read(self, b: int, rng: np.random.Generator) -> None:
        """Draw row ``b``'s sensor reading: ideal points plus N(0, (sensor_noise L)^2) noise."""
        self.seen[b] = self.true[b] + self.noise_scale * rng.standard_normal((N_DIVISIONS, 3))

    # ------------------------------------------------------------------ step
    def check_actions(self) -> None:
        """Raise ``ValueError`` naming the first non-finite or out-of-range acting entry."""
        kind, b, j = fused.check_actions(self.actions, self.act)
        if kind:
            raise_bad_action(self.actions, kind, b, j)

    def advance(self, actions: np.ndarray | None = None) -> None:
        """Apply the actions of the acting rows, then evaluate and observe every row.

        ``actions`` ``(n, 2K)`` (checked) defaults to the :attr:`actions` buffer.
        """
        kernel = fused.advance_parallel if self.n_chunks > 1 else fused.advance
        refit = self.partial and self.config.target is not None
        best = self.state[:, _BEST].copy() if refit else None
        kernel(
            self.coeffs,
            self.actions if actions is None else actions,
            self.act,
            self.config.max_step,
            self.box,
            self.length,
            self.stride * N_DIVISIONS,
            self.stride,
            self.basis,
            self.seen,
            self.true,
            self.tcp,
            self.cxs,
            self.cys,
            self.out_p,
            self.out_r,
            self.state,
            self.evals,
            self.success,
            self.obs,
        )
        if self.partial:
            self._sensed_mse1()
        if best is not None:
            self._reading_fitness(best)

    def _reading_fitness(self, best: np.ndarray) -> None:
        """A partially sensed target given as data: every row's fitness (and the acting rows'
        best fitness, ``best`` ``(n,)`` as before the step) on the reading, ``MSE1 + MSE2``
        with ``MSE1`` over the sensed points, the only fitness the env can compute (the
        kernel's counts the unsensed points, read as 0)."""
        state = self.state
        fit = state[:, _MSE1] + state[:, _MSE2]
        state[:, _FIT] = fit
        state[:, _BEST] = np.where(self.act, np.minimum(best, fit), best)

    def _sensed_mse1(self) -> None:
        """On a partial-sensing task: every row's ``MSE1`` (what the reward sees) as the mean
        over the sensed points only, ``sum_{i sensed} |p(s_i) - q_i|^2 / (n_sensed L^2)``, as
        :class:`~contirob_gym.benchmark.problem.ShapeFitProblem` with the task's mask (the
        kernel's mean over all eight would count the unsensed points, read as 0)."""
        n = self.state.shape[0]
        n_chunks, _, _, per = self.out_p.shape
        model = self.out_p[:, 1:].transpose(0, 3, 1, 2).reshape(n_chunks * per, N_DIVISIONS, 3)
        d = model[:n, self.mask] - self.seen[:, self.mask]
        sq = np.einsum("nij,nij->n", d, d)
        self.state[:, _MSE1] = sq / (int(self.mask.sum()) * self.length**2)

    def model_points(self, b: int) -> np.ndarray:
        """Row ``b``'s model division points ``p(s_i)``, shape ``(8, 3)`` (a copy)."""
        per = self.cxs.shape[2]
        return self.out_p[b // per, 1:, :, b % per].copy()

    def info(self, b: int) -> dict[str, Any]:
        """The ``info`` dict of row ``b`` (fresh objects; keys :data:`INFO_KEYS`)."""
        mse1, mse2, fit, best, _, opt = self.state[b].tolist()
        return {
            "mse1": mse1,
            "mse2": mse2,
            "fitness": fit,
            "best_fitness": best,
            "optimum": opt,
            "evaluations": int(self.evals[b]),
            "is_success": bool(self.success[b]),
            "target_index": int(self.target[b]),
            "target_id": self.target_ids[self.target[b]],
            "coeffs": self.coeffs[b].reshape(-1).copy(),
        }

    def infos(self, mask: np.ndarray) -> dict[str, np.ndarray]:
        """Vector-env reset infos: Gymnasium's ``key`` / ``_key`` layout for the rows in ``mask``
        ``(n,)`` bool; unreported rows hold zeros (``None`` for the string ``target_id``), as in
        Gymnasium's ``SyncVectorEnv`` (the vector step builds its own)."""
        n = self.evals.shape[0]
        state = self.state
        out: dict[str, np.ndarray] = {}
        columns = (
            state[:, _MSE1],
            state[:, _MSE2],
            state[:, _FIT],
            state[:, _BEST],
            state[:, _OPT],
            self.evals,
            self.success,
            self.target,
            self.target_ids[self.target],
            self.coeffs.reshape(n, -1),
        )
        for key, col in zip(INFO_KEYS, columns, strict=True):
            arr = np.full(col.shape, None) if col.dtype == object else np.zeros_like(col)
            arr[mask] = col[mask]
            out[key] = arr
            out[f"_{key}"] = mask.copy()
        return out


def reset_options(options: dict[str, Any] | None) -> dict[str, Any]:
    """A copy of ``reset(options=...)`` with deprecated names replaced by current ones.

    ``options["target_id"]`` is the old name of ``target_index`` (the index into the split; the
    dataset's shape id is ``info["target_id"]``): it works the same and warns
    ``DeprecationWarning``. Other keys are checked by :meth:`Batch.reset_row`.
    """
    if options is None:
        return {}
    if not isinstance(options, dict):
        raise ValueError(f"options must be a dict or None, got {type(options).__name__}")
    out = dict(options)
    for old, new in DEPRECATED_RESET_OPTIONS.items():
        if old not in out:
            continue
        if new in out:
            raise ValueError(
                f"options {old!r} and {new!r} given together; pass only {new!r} ({old!r} is its "
                "deprecated name)"
            )
        warnings.warn(
            f"reset option {old!r} is deprecated, use {new!r} (the index of the ideal shape in "
            f"the split; info[{old!r}] is the dataset's shape id)",
            DeprecationWarning,
            stacklevel=_caller_stacklevel(),
        )
        out[new] = out.pop(old)
    return out


def _caller_stacklevel() -> int:
    """``stacklevel`` for a warning raised in a function of this module called by an env: the
    first frame outside Gymnasium and ``contirob_gym.envs`` (the user's call, through wrappers)."""
    # the caller of the function that warns (stacklevel 2)
    frame: FrameType | None = sys._getframe(2)
    level = 2
    while frame is not None and frame.f_globals.get("__name__", "").startswith(
        ("gymnasium.", "contirob_gym.envs.")
    ):
        frame = frame.f_back
        level += 1
    return level


#: Array kinds that actions must not have, and what the error calls them (real kinds "fiu" pass).
_WRONG_ACTION_KINDS = {
    "c": "complex numbers (the imaginary part would be dropped)",
    "O": "an object array",
    "U": "strings",
    "S": "byte strings",
    "b": "booleans",
    "M": "datetimes",
    "m": "timedeltas",
    "V": "structured values",
}


def as_actions(actions: Any, name: str) -> np.ndarray:
    """``np.asarray(actions)`` if its dtype is a real number kind (float, signed or unsigned
    integer), else ``ValueError`` naming the kind; nothing is converted or changed before."""
    a = np.asarray(actions)
    what = _WRONG_ACTION_KINDS.get(a.dtype.kind)
    if what is not None:
        raise ValueError(
            f"{name} must be real numbers (a float or integer array), got {what} (dtype {a.dtype})"
        )
    return a


def raise_bad_action(actions: np.ndarray, kind: int, b: int, j: int) -> None:
    """Raise the ``ValueError`` of :func:`~contirob_gym.kinematics.fused.check_actions`'s finding
    ``(kind, b, j)``."""
    where = f"action[{j}]" if actions.shape[0] == 1 else f"actions[{b}, {j}]"
    what = "finite" if kind == 1 else "in [-1, 1]"
    raise ValueError(f"{where} must be {what}, got {actions[b, j]!r}")


def make_config(
    task: str | Task,
    split: str,
    max_step: float,
    start: str,
    sensor_noise: float,
    success_factor: float,
    success_atol: float,
    n_segments: int,
    sensing: str = "legacy",
    target: TargetReading | None = None,
) -> EnvConfig:
    """Validate the env's constructor arguments (``ValueError`` naming the argument).

    ``sensing`` (:data:`SENSING_MODES`) decides what the env honours of the task's sensing
    contract (:attr:`Task.sensing <contirob_gym.tasks.Task.sensing>`); a task the chosen mode
    cannot honour is refused, never silently observed otherwise (:func:`resolve_sensing`).
    ``target`` (a :class:`~contirob_gym.envs.reading.TargetReading`) is observed exactly as
    given, so a mode that would draw sensor noise on it (``sensor_noise > 0``) is refused.
    """
    from contirob_gym.datasets import SPLITS
    from contirob_gym.tasks import get_task

    if isinstance(task, str):
        task = get_task(task)
    elif not isinstance(task, Task):
        raise ValueError(f"task must be a task name or a Task, got {type(task).__name__}")
    if split not in SPLITS:
        raise ValueError(f"split must be one of {list(SPLITS)}, got {split!r}")
    if not isinstance(start, str) or start not in STARTS:
        raise ValueError(f"start must be one of {list(STARTS)}, got {start!r}")
    if isinstance(n_segments, bool) or not isinstance(n_segments, int) or n_segments < 1:
        raise ValueError(f"n_segments must be an integer >= 1, got {n_segments!r}")
    max_step = _finite_float(max_step, "max_step", 0.0)
    if max_step <= 0.0:
        raise ValueError(f"max_step must be > 0, got {max_step!r}")
    noise = _finite_float(sensor_noise, "sensor_noise", 0.0, MAX_SENSOR_NOISE)
    factor = _finite_float(success_factor, "success_factor", 1.0)
    atol = _finite_float(success_atol, "success_atol", 0.0)
    seen, noise, factor, atol = resolve_sensing(task, sensing, noise, factor, atol)
    if target is not None:
        if not isinstance(target, TargetReading):
            raise ValueError(
                f"target must be None or a contirob_gym.envs.TargetReading, got "
                f"{type(target).__name__}"
            )
        if seen.model == "per-step":
            raise ValueError(
                f"target is a reading, observed as given, but sensor_noise={noise!r} with "
                "sensing='legacy' would add fresh noise to it: pass sensing='task' (a noisy "
                "task's reading is the target's one fixed reading)"
            )
    return EnvConfig(
        task=task,
        split=split,
        max_step=max_step,
        start=start,
        sensor_noise=noise,
        success_factor=factor,
        success_atol=atol,
        n_segments=n_segments,
        sensing_mode=sensing,
        sensing=seen,
        target=target,
    )


def resolve_sensing(
    task: Task, mode: str, sensor_noise: float, success_factor: float, success_atol: float
) -> tuple[Sensing, float, float, float]:
    """What an env in sensing ``mode`` observes of ``task``, and its success rule.

    Returns ``(sensing, sensor_noise, success_factor, success_atol)`` of the env.

    - ``"legacy"``: every division point observed, ``sensor_noise`` a fresh draw per step
      (``"per-step"``), success from ``success_factor`` and ``success_atol``. A task whose
      sensing this cannot honour is refused: partial sensing (its unsensed points would be
      shown), or a noisy task unless ``sensor_noise`` is the task's std.
    - ``"task"``: the task's sensing contract (its sensed points, unsensed ones observed as 0;
      its fixed reading per target) and its protocol's success rule
      (:meth:`~contirob_gym.tasks.Task.success_rule`). ``sensor_noise``, ``success_factor`` and
      ``success_atol`` must then be left at their defaults (or equal the task's).

    Raises
    ------
    ValueError
        An unknown mode, or a task the mode cannot honour (the message names both).
    """
    from contirob_gym.scoring import V1_SUCCESS_ATOL, V1_SUCCESS_FACTOR

    if not isinstance(mode, str) or mode not in SENSING_MODES:
        raise ValueError(f"sensing must be one of {list(SENSING_MODES)}, got {mode!r}")
    ts = task.sensing
    if mode == "legacy":
        if ts.partial:
            raise ValueError(
                f"task {task.name!r} senses only division points {list(ts.sensed)}, but "
                "sensing='legacy' observes all eight: pass sensing='task' (unsensed points "
                "observed as 0, the reward's MSE1 over the sensed points)"
            )
        if ts.noise != 0.0 and sensor_noise != ts.noise:
            raise ValueError(
                f"task {task.name!r} senses with N(0, ({ts.noise:g} L)^2) noise, but "
                f"sensor_noise={sensor_noise!r} with sensing='legacy' would observe another "
                f"reading: pass sensing='task' (the task's fixed reading per target, as its "
                f"benchmark trials see) or sensor_noise={ts.noise!r} (a fresh draw per step)"
            )
        seen = Sensing() if sensor_noise == 0.0 else Sensing(noise=sensor_noise, model="per-step")
        return seen, sensor_noise, success_factor, success_atol
    if sensor_noise not in (0.0, ts.noise):
        raise ValueError(
            f"with sensing='task' the noise is task {task.name!r}'s ({ts.describe()}), "
            f"got sensor_noise={sensor_noise!r}: leave sensor_noise at 0 or use sensing='legacy'"
        )
    factor, atol = task.success_rule()
    given = (success_factor, success_atol)
    if given not in ((V1_SUCCESS_FACTOR, V1_SUCCESS_ATOL), (factor, atol)):
        raise ValueError(
            f"with sensing='task' the success rule is task {task.name!r}'s protocol-"
            f"{task.protocol} rule (fitness <= {factor:g} optimum + {atol:g}), got "
            f"success_factor={success_factor!r}, "
            f"success_atol={success_atol!r}: leave them at their defaults or use "
            "sensing='legacy'"
        )
    return ts, ts.noise, factor, atol


def seed_list(seed: int | list[int | None] | None, n: int) -> list[int | None]:
    """Per-env seeds of a vector env's ``reset(seed=...)``, as ``SyncVectorEnv`` derives them:
    ``None`` for all, ``seed + i`` from an int, or a list of ``n`` seeds."""
    if seed is None:
        return [None] * n
    if isinstance(seed, int | np.integer) and not isinstance(seed, bool):
        return [int(seed) + i for i in range(n)]
    seeds = list(cast("list[int | None]", seed))  # (a bool seed raises TypeError here)
    if len(seeds) != n:
        raise ValueError(f"seed must be None, an int or {n} seeds, got {len(seeds)}")
    return seeds


def chunk_buffers(
    n: int, K: int, n_threads: int
) -> tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Structure-of-arrays work buffers of the fused step kernel for ``n`` rows.

    Returns ``(n_chunks, cxs, cys, out_p, out_r)``: the rows split into ``n_chunks`` contiguous
    chunks of ``per`` rows (at least 16 rows a chunk, at most one per thread), coefficient
    buffers ``(n_chunks, K, per)`` and pose outputs ``(n_chunks, 9, 3 | 9, per)``.
    """
    # numba.config sets its options at import time; its type hints do not list them
    n_threads_max = numba.config.NUMBA_NUM_THREADS  # type: ignore[attr-defined]
    n_chunks = max(1, min(n_threads, n_threads_max, n // 16))
    per = -(-n // n_chunks)
    return (
        n_chunks,
        np.zeros((n_chunks, K, per)),
        np.zeros((n_chunks, K, per)),
        np.zeros((n_chunks, N_DIVISIONS + 1, 3, per)),
        np.zeros((n_chunks, N_DIVISIONS + 1, 9, per)),
    )


def lazy_rng(rngs: list[np.random.Generator | None], i: int) -> np.random.Generator:
    """``rngs[i]``, made unseeded (gymnasium's ``np_random()``) on first use when it is None."""
    rng = rngs[i]
    if rng is None:
        from gymnasium.utils import seeding

        rng = rngs[i] = seeding.np_random()[0]
    return rng
