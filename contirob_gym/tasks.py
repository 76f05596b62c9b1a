"""Shape-identification tasks: the ideal shapes, ``K``, the coefficient box and what is sensed.

One place that the environments (:mod:`contirob_gym.envs`) and the shared runner
(:mod:`contirob_gym.benchmark`) both read, so an env episode and a black-box trial on the same task
see the same targets, the same bounds and the same reference optima.

Tasks are scoped by benchmark protocol (docs/design.md §5):

- protocol 2 (:data:`TASKS`, the default) searches a *physical* box by default, derived from the
  ``train`` split's reference optima by :func:`physical_half_width`; the ``-wide`` variants keep
  the box ``|c| <= 2 pi``, which creates the landscape's local minima;
- protocol 1 (:data:`TASKS_V1`) is the published v0 leaderboard's: every task in the wide box.
  The ``-v0`` environments use these, so their behaviour never changes in place.

The physical box rule: per coordinate ``j``, the half-width is ``1.5 max_i |c*_ij|`` over the
``train`` optima ``c*`` (at least 1e-3 rad), rounded up to two significant digits and capped at
``2 pi``. Every ``val``/``test`` optimum lies inside ``1/1.2`` of it (tested).

The sensing contract: what a task's methods are given of each target is one value,
:attr:`Task.sensing` (a :class:`Sensing`: the sensed division points, the noise std, the noise
model and how it is seeded), and its success rule is :meth:`Task.success_rule` (from
:func:`contirob_gym.scoring.success_rule`). Every consumer (the runner's problems,
:meth:`~contirob_gym.benchmark.problem.ShapeFitProblem.from_task`, the environments, the amortised
tables and models, the trackers) builds from these, puts :attr:`Sensing.key` into every cache key,
and refuses with a ``ValueError`` a sensing it cannot honour.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass
from typing import Any

import numpy as np

from contirob_gym.datasets import SPLITS, ShapeSet, cached, load, synthetic

#: Half-width of the wide coefficient box, radians (protocol 1's box, and the ``-wide`` tasks').
WIDE_BOUND = 2.0 * np.pi
#: Deprecated alias of :data:`WIDE_BOUND`.
DEFAULT_BOUND = WIDE_BOUND
#: Safety factor of the physical box over the largest ``train`` optimum of each coordinate.
BOX_FACTOR = 1.5
#: Margin the tests require: every val/test optimum lies within ``half_width / BOX_MARGIN``.
BOX_MARGIN = 1.2
#: Split sizes of the synthetic task (the same as dataset v0's per robot).
SYNTHETIC_SIZES = {"train": 2000, "val": 200, "test": 200}
#: Box kinds.
BOXES = ("physical", "wide")
#: Benchmark protocol versions.
PROTOCOLS = (1, 2, 3)
#: Noise models of a :class:`Sensing`: noise-free; one fixed draw per target, seeded by the
#: target (what the benchmark's methods see); a fresh draw per observation from the consumer's
#: generator (the ``-v0`` envs' ``sensor_noise``).
NOISE_MODELS = ("none", "per-target", "per-step")
#: Division points of a shape (``s_i = i L / 8``, ``i = 1..8``).
N_POINTS = 8


def _round_up(x: float, digits: int = 2) -> float:
    """``x > 0`` rounded up to ``digits`` significant digits."""
    if x <= 0:
        raise ValueError(f"expected a positive number, got {x}")
    scale = 10.0 ** (math.floor(math.log10(x)) - digits + 1)
    return float(round(math.ceil(round(x / scale, 9)) * scale, 12))


def physical_half_width(train_optima: np.ndarray) -> np.ndarray:
    """The physical box rule: ``min(2 pi, round_up(max(1.5 max_i |c*_ij|, 1e-3)))`` per
    coordinate ``j``, ``round_up`` to two significant digits; the 1e-3 rad floor keeps a
    coordinate whose ``train`` optima are all (nearly) 0 from a zero-width box.

    Parameters
    ----------
    train_optima : ndarray, shape (n, 2K)
        Reference-optimum coefficients of the ``train`` split (flat layout).

    Returns
    -------
    ndarray, shape (2K,)
        Half-widths of the box, radians.
    """
    c = np.asarray(train_optima, dtype=np.float64)
    if c.ndim != 2 or c.shape[0] == 0:
        raise ValueError(f"train_optima must have shape (n, 2K) with n > 0, got {c.shape}")
    peak = np.abs(c).max(axis=0)
    return np.array([min(WIDE_BOUND, _round_up(max(BOX_FACTOR * p, 1e-3))) for p in peak])


@dataclass(frozen=True)
class Sensing:
    """What a consumer is given of each target: the sensing contract of a task.

    Attributes
    ----------
    sensed : tuple of int
        Indices (0-7, sorted, distinct) of the sensed division points; the TCP vector is always
        sensed. Default: all eight.
    noise : float
        Standard deviation of the sensed points' noise per coordinate, units of ``L`` (0: none).
    model : str
        Noise model (:data:`NOISE_MODELS`): ``"none"`` (``noise == 0``), ``"per-target"`` (one
        fixed draw per target, ``N(0, (noise L)^2)`` per coordinate from
        ``default_rng(crc32("<seed>/<split>/<target id>"))``, so every method sees the same
        reading) or ``"per-step"`` (a fresh draw per observation from the consumer's generator).
    seed : str
        Seed prefix of the ``"per-target"`` model (the task's name); ``""`` otherwise.

    Notes
    -----
    Unsensed points read as 0 (:meth:`read`). :attr:`key` is the stable identity of the value
    (equal sensings have equal keys, in every process); :attr:`inputs_key` leaves out the seed
    (two tasks with the same sensing distribution, e.g. ``noisy`` and ``noisy-wide``, share it).
    """

    sensed: tuple[int, ...] = tuple(range(N_POINTS))
    noise: float = 0.0
    model: str = "none"
    seed: str = ""

    def __post_init__(self) -> None:
        try:
            idx = tuple(int(i) for i in self.sensed)
        except (TypeError, ValueError):
            raise ValueError(f"sensed must be indices in 0..7, got {self.sensed!r}") from None
        if not idx or len(set(idx)) != len(idx) or not all(0 <= i < N_POINTS for i in idx):
            raise ValueError(f"sensed must be distinct indices in 0..7, got {self.sensed!r}")
        object.__setattr__(self, "sensed", tuple(sorted(idx)))
        noise = float(self.noise)
        if not 0.0 <= noise <= 0.05:
            raise ValueError(f"sensing noise must be in [0, 0.05] (units of L), got {self.noise!r}")
        object.__setattr__(self, "noise", noise)
        if self.model not in NOISE_MODELS:
            raise ValueError(f"noise model must be one of {NOISE_MODELS}, got {self.model!r}")
        if (noise == 0.0) != (self.model == "none"):
            raise ValueError(
                f"noise model {self.model!r} does not fit noise {noise!r}: 'none' exactly when "
                "the noise is 0"
            )
        if (self.model == "per-target") != bool(self.seed):
            raise ValueError(
                f"a seed prefix is given exactly for the 'per-target' noise model, got "
                f"model {self.model!r} with seed {self.seed!r}"
            )

    @property
    def partial(self) -> bool:
        """Whether some division points are not sensed."""
        return len(self.sensed) < N_POINTS

    @property
    def exact(self) -> bool:
        """Whether a consumer sees the ideal shape itself (every point, no noise)."""
        return not self.partial and self.noise == 0.0

    @property
    def mask(self) -> np.ndarray:
        """Bool mask (8,) of the sensed division points (a fresh array)."""
        return np.isin(np.arange(N_POINTS), self.sensed)

    @property
    def inputs_key(self) -> str:
        """Identity of what is sensed, without the seed: points, noise std and model."""
        points = ",".join(str(i) for i in self.sensed)
        return f"points={points};noise={self.noise!r};model={self.model}"

    @property
    def key(self) -> str:
        """Stable identity of the sensing (:attr:`inputs_key` and the seed prefix)."""
        return f"{self.inputs_key};seed={self.seed}"

    def describe(self) -> str:
        """A short human description (for error messages)."""
        points = "all 8 points" if not self.partial else f"points {list(self.sensed)}"
        if self.noise == 0.0:
            return f"{points}, noise-free"
        return f"{points}, N(0, ({self.noise:g} L)^2) noise drawn {self.model}"

    def read(
        self, points: np.typing.ArrayLike, length: float, split: str, target_id: str
    ) -> np.ndarray:
        """The reading of one target's division points ``(..., 8, 3)``: a new array.

        The ``"per-target"`` noise drawn from ``crc32("<seed>/<split>/<target id>")`` (one draw
        of the whole array: a trajectory's frames ``(T, 8, 3)`` are one target), then the
        unsensed points set to 0. Refuses the ``"per-step"`` model (its draw belongs to the
        consumer's generator: :meth:`read_step`).
        """
        out = np.array(points, dtype=np.float64)
        if out.shape[-2:] != (N_POINTS, 3):
            raise ValueError(f"points must have shape (..., {N_POINTS}, 3), got {out.shape}")
        if self.model == "per-step":
            raise ValueError(
                "a 'per-step' sensing has no fixed reading per target; draw it with read_step "
                "from the consumer's generator"
            )
        if self.model == "per-target":
            rng = np.random.default_rng(zlib.crc32(f"{self.seed}/{split}/{target_id}".encode()))
            out = out + self.noise * length * rng.standard_normal(out.shape)
        if self.partial:
            out[..., ~self.mask, :] = 0.0
        return out

    def read_step(
        self, points: np.typing.ArrayLike, length: float, rng: np.random.Generator
    ) -> np.ndarray:
        """A ``"per-step"`` reading ``(8, 3)``: one fresh draw from ``rng``, unsensed points 0."""
        if self.model != "per-step":
            raise ValueError(f"read_step is the 'per-step' model's; this sensing is {self.model!r}")
        out = np.asarray(points, dtype=np.float64) + self.noise * length * rng.standard_normal(
            (N_POINTS, 3)
        )
        if self.partial:
            out[~self.mask] = 0.0
        return out

    def require(self, other: Sensing, consumer: str, *, seed: bool = True) -> None:
        """Raise ``ValueError`` naming both unless ``other`` is this sensing.

        With ``seed=False`` only :attr:`inputs_key` is compared (the same distribution of
        readings, e.g. a model trained on ``noisy`` used on ``noisy-wide``).
        """
        same = self.key == other.key if seed else self.inputs_key == other.inputs_key
        if not same:
            raise ValueError(
                f"{consumer} is built for sensing ({self.describe()}; {self.key}), but is asked "
                f"for another ({other.describe()}; {other.key}): use one built for the trial's "
                "task"
            )


@dataclass(frozen=True)
class Task:
    """A shape-identification task.

    Attributes
    ----------
    name : str
        Task name (``"paper"``, ``"s-shape"``, ``"noisy"``, ``"synthetic"``, ``"paper-wide"``, ...).
    dataset : str
        Dataset version (``"v0"``) or ``"synthetic"``.
    robot : str
        Robot of the dataset (``"one_segment"`` / ``"two_segment"``; ignored for synthetic).
    K : int
        Chebyshev modes per axis of the fitted model.
    bound : float
        Half-width of the wide box (used when ``box == "wide"``), radians.
    box : str
        ``"wide"`` (``[-bound, bound]^(2K)``) or ``"physical"`` (:func:`physical_half_width` of
        the train optima).
    sensor_noise : float
        Standard deviation of the sensed division points, units of ``L`` (0: noise-free). Methods
        see one fixed reading per target (:meth:`reading`); trials are scored against the truth.
    protocol : int
        Benchmark protocol the task belongs to.
    sensed : tuple of int, optional
        Indices (0-7) of the sensed division points (partial sensing; the TCP vector is always
        sensed). Methods fit the sensed points only (:attr:`mask`); trials are scored on all
        eight. ``None``: all eight.
    """

    name: str
    dataset: str
    robot: str
    K: int
    bound: float = WIDE_BOUND
    box: str = "wide"
    sensor_noise: float = 0.0
    protocol: int = 2
    sensed: tuple[int, ...] | None = None

    def __post_init__(self) -> None:
        if self.box not in BOXES:
            raise ValueError(f"box must be one of {BOXES}, got {self.box!r}")
        if not 0.0 <= self.sensor_noise <= 0.05:
            raise ValueError(f"sensor_noise must be in [0, 0.05], got {self.sensor_noise!r}")
        if self.sensed is not None:
            idx = tuple(int(i) for i in self.sensed)
            if not idx or len(set(idx)) != len(idx) or not all(0 <= i < 8 for i in idx):
                raise ValueError(f"sensed must be distinct indices in 0..7, got {self.sensed!r}")
            object.__setattr__(self, "sensed", tuple(sorted(idx)))

    @property
    def mask(self) -> np.ndarray | None:
        """Bool mask (8,) of the sensed division points, or ``None`` when all are sensed."""
        if self.sensed is None:
            return None
        return np.isin(np.arange(8), self.sensed)

    @property
    def sensing(self) -> Sensing:
        """The task's sensing contract: its sensed points and its noise, one fixed draw per
        target seeded by the task's name (``"per-target"``)."""
        if self.sensor_noise == 0.0:
            noise = Sensing(self.sensed or tuple(range(N_POINTS)))
        else:
            noise = Sensing(self.sensed or tuple(range(N_POINTS)), self.sensor_noise,
                            "per-target", self.name)  # fmt: skip
        return noise

    @property
    def exact_sensing(self) -> bool:
        """Whether methods see the ideal shape itself (no noise, every point)."""
        return self.sensing.exact

    def success_rule(self) -> tuple[float, float]:
        """``(factor, atol)``: success is ``fitness <= factor * optimum + atol``, the rule of the
        task's protocol (:func:`contirob_gym.scoring.success_rule`)."""
        from contirob_gym.scoring import success_rule

        return success_rule(self.protocol)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper coefficient bounds, each of shape ``(2K,)`` (flat layout)."""
        if self.box == "wide":
            hi = np.full(2 * self.K, float(self.bound))
        else:
            hi = _physical_box(self.dataset, self.robot, self.K).copy()
        return -hi, hi

    def targets(self, split: str = "test") -> ShapeSet:
        """The task's ideal shapes of ``split``, with their reference optima at ``K``.

        Synthetic targets are regenerated deterministically from the dataset and split (a task
        and its ``-wide`` variant share them).
        """
        if split not in SPLITS:
            raise ValueError(f"unknown split {split!r}; valid splits: {list(SPLITS)}")
        return _targets(self.dataset, self.robot, self.K, split)

    def reading(self, split: str, index: int) -> np.ndarray:
        """What a method senses of target ``index``: its division points, shape ``(8, 3)``.

        The ideal points plus ``N(0, (sensor_noise L)^2)`` noise, one fixed draw per target
        (seeded by ``crc32("<task>/<split>/<target id>")``), so every method sees the same
        reading; the ideal points themselves when the task is noise-free. Unsensed points
        (:attr:`sensed`) read as 0.
        """
        shapes = self.targets(split)
        if not 0 <= index < len(shapes):
            raise ValueError(f"index must be in [0, {len(shapes)}), got {index}")
        tid = str(shapes.ids[index].item())
        return self.sensing.read(shapes.division_points[index], shapes.length, split, tid)


def _targets(dataset: str, robot: str, K: int, split: str) -> ShapeSet:
    if dataset == "synthetic":
        # the seed string is protocol 1's task name, so the shapes are those of the v0 envs
        seed = zlib.crc32(f"synthetic/{split}".encode())
        rng = np.random.default_rng(np.random.SeedSequence(seed))
        return synthetic(SYNTHETIC_SIZES[split], K, rng=rng)
    shapes = load(dataset, split=split, robot=robot)
    shapes.optimum(K)  # fail early when the optimum at K is missing
    return shapes


def _physical_box(dataset: str, robot: str, K: int) -> np.ndarray:
    """The physical half-widths, memoised in the one dataset cache (read-only)."""
    return cached(("tasks.physical_box", dataset, robot, K), lambda: _build_box(dataset, robot, K))


def _build_box(dataset: str, robot: str, K: int) -> np.ndarray:
    coeffs = np.asarray(_targets(dataset, robot, K, "train").optimum(K).coeffs)
    half = physical_half_width(coeffs.reshape(coeffs.shape[0], -1))
    half.flags.writeable = False
    return half


def _v2(name: str, dataset: str, robot: str, K: int, **kw: Any) -> dict[str, Task]:
    return {
        name: Task(name, dataset, robot, K, box="physical", **kw),
        f"{name}-wide": Task(f"{name}-wide", dataset, robot, K, box="wide", **kw),
    }


#: Division points sensed by the ``sparse`` task: tip pose plus two intermediate points, as
#: electromagnetic trackers give (``s = 3L/8, 6L/8, L``, indices into the eight).
SPARSE_POINTS = (2, 5, 7)
#: Division points sensed by the ``fewer`` task: every other one (``s = L/4, L/2, 3L/4, L``).
FEWER_POINTS = (1, 3, 5, 7)

#: Protocol 2's tasks (the default), by name: each in the physical box. The dataset-v0 tasks have
#: a ``-wide`` variant (the box study); the dataset-v1 tasks (loaded and helical robots, partial
#: sensing) are physical-box only.
TASKS: dict[str, Task] = {
    **_v2("paper", "v0", "one_segment", 3),
    **_v2("s-shape", "v0", "two_segment", 5),
    **_v2("noisy", "v0", "one_segment", 3, sensor_noise=0.01),
    **_v2("synthetic", "synthetic", "model", 3),
    "loaded": Task("loaded", "v1", "one_segment", 3, box="physical"),
    "loaded-s-shape": Task("loaded-s-shape", "v1", "two_segment", 5, box="physical"),
    "helical": Task("helical", "v1", "one_segment_helical", 3, box="physical"),
    "helical-s-shape": Task("helical-s-shape", "v1", "two_segment_helical", 5, box="physical"),
    "sparse": Task("sparse", "v1", "one_segment_helical", 3, box="physical",
                   sensed=SPARSE_POINTS),
    "fewer": Task("fewer", "v1", "one_segment_helical", 3, box="physical", sensed=FEWER_POINTS),
}  # fmt: skip

#: Protocol 1's tasks (the published v0 leaderboard and the ``-v0`` envs): the wide box.
TASKS_V1: dict[str, Task] = {
    "paper": Task("paper", "v0", "one_segment", 3, protocol=1),
    "synthetic": Task("synthetic", "synthetic", "model", 3, protocol=1),
    "s-shape": Task("s-shape", "v0", "two_segment", 5, protocol=1),
}


def tasks(protocol: int = 2) -> dict[str, Task]:
    """The task registry of a benchmark protocol."""
    if protocol not in PROTOCOLS:
        raise ValueError(f"unknown protocol {protocol!r}; valid protocols: {list(PROTOCOLS)}")
    if protocol == 3:
        from contirob_gym.protocols.protocol3.tasks import TASKS as protocol3_tasks

        return protocol3_tasks
    return TASKS if protocol == 2 else TASKS_V1


def get_task(name: str, protocol: int = 2) -> Task:
    """Look up a registered task by name (``ValueError`` listing the valid names)."""
    registry = tasks(protocol)
    try:
        return registry[name]
    except KeyError:
        raise ValueError(
            f"unknown task {name!r}; valid tasks (protocol {protocol}): {sorted(registry)}"
        ) from None
