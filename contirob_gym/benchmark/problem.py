"""The shape-fitting problem: bounds, the two objectives MSE1 and MSE2, batched evaluation.

For one ideal shape (eight division points and a TCP vector, docs/design.md §2) the problem maps
a batch of flat coefficient vectors ``X`` of shape ``(n, 2K)`` to the objectives

- ``MSE1 = (1/8) sum_i |p(s_i) - p_ideal(s_i)|^2 / L^2`` (shape deviation),
- ``MSE2 = |t(L) - t_ideal(L)|^2`` (TCP approach-vector deviation),

stacked as ``F`` of shape ``(n, 2)``. The problem knows no optimiser (problems and solvers stay
apart): it is a pymoo :class:`~pymoo.core.problem.Problem`, so
``pymoo.optimize.minimize(problem, NSGA2())`` works on it directly, while the benchmark runner
hands methods only a :class:`SearchSpace` and feeds them evaluations through its counter
(:mod:`contirob_gym.benchmark.observer`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from pymoo.core.problem import Problem

from contirob_gym.kinematics import (
    DEFAULT_SEGMENTS,
    N_DIVISIONS,
    N_RESIDUALS,
    Evaluation,
    evaluate,
)

if TYPE_CHECKING:
    from contirob_gym.tasks import Sensing, Task

__all__ = ["N_RESIDUALS", "Evaluation", "SearchSpace", "ShapeFitProblem"]


@dataclass(frozen=True)
class SearchSpace:
    """What a method may know about a problem: its dimension and box bounds, nothing more.

    Attributes
    ----------
    lower, upper : ndarray, shape (2K,)
        Coefficient bounds, flat layout ``(c_x0, .., c_x{K-1}, c_y0, .., c_y{K-1})``.
    """

    lower: np.ndarray
    upper: np.ndarray

    def __post_init__(self) -> None:
        lo = np.asarray(self.lower, dtype=np.float64)
        hi = np.asarray(self.upper, dtype=np.float64)
        if lo.ndim != 1 or lo.shape != hi.shape or lo.size == 0 or lo.size % 2:
            raise ValueError(
                f"lower and upper must both have shape (2K,), got {lo.shape} and {hi.shape}"
            )
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(lo < hi)):
            raise ValueError("bounds must be finite with lower < upper in every coordinate")
        lo.flags.writeable = False
        hi.flags.writeable = False
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)

    @property
    def dim(self) -> int:
        """Number of coefficients ``2K``."""
        return int(self.lower.shape[0])

    @property
    def K(self) -> int:
        """Chebyshev modes per axis."""
        return self.dim // 2

    def check(self, X: np.typing.ArrayLike, name: str = "X") -> np.ndarray:
        """Validate a batch of candidates; returns it as float64 ``(n, 2K)``.

        Raises
        ------
        ValueError
            Wrong shape, non-finite entries, or any entry outside the bounds (never clipped).
        """
        arr = np.asarray(X, dtype=np.float64)
        if arr.ndim != 2 or arr.shape[1] != self.dim:
            raise ValueError(f"{name} must have shape (n, {self.dim}), got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} must be finite, got NaN or infinity")
        outside = (arr < self.lower) | (arr > self.upper)
        if outside.any():
            row, col = (int(v[0]) for v in np.nonzero(outside))
            raise ValueError(
                f"{name}[{row}, {col}] = {arr[row, col]!r} lies outside the bounds "
                f"[{self.lower[col]}, {self.upper[col]}]"
            )
        return arr

    def uniform(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` points drawn uniformly in the box, shape ``(n, 2K)``."""
        return rng.uniform(self.lower, self.upper, size=(int(n), self.dim))


class ShapeFitProblem(Problem):
    """Fit the Chebyshev model to one ideal shape: ``X (n, 2K) -> F = [MSE1, MSE2] (n, 2)``.

    Parameters
    ----------
    ideal_points : array_like, shape (8, 3)
        Ideal backbone points at ``s_i = i L / 8``.
    ideal_tcp : array_like, shape (3,)
        Ideal unit tip tangent.
    length : float
        Backbone length ``L``.
    space : SearchSpace
        Coefficient box (``2K`` coordinates).
    n_segments : int
        Integration resolution of the model (:func:`contirob_gym.kinematics.division_poses`).
    mask : array_like of bool, shape (8,), optional
        Sensed division points (partial sensing): ``MSE1`` is then the mean over the sensed
        points only (:func:`contirob_gym.kinematics.evaluate`); unsensed ideal points are
        ignored. Default: all eight.
    """

    def __init__(
        self,
        ideal_points: np.typing.ArrayLike,
        ideal_tcp: np.typing.ArrayLike,
        length: float,
        space: SearchSpace,
        n_segments: int = DEFAULT_SEGMENTS,
        mask: np.typing.ArrayLike | None = None,
    ) -> None:
        self.mask = None if mask is None else np.array(mask, dtype=bool)
        if self.mask is not None and (self.mask.shape != (N_DIVISIONS,) or not self.mask.any()):
            raise ValueError(f"mask must have shape ({N_DIVISIONS},) and select a point")
        points = np.asarray(ideal_points, dtype=np.float64)
        if self.mask is not None:
            points = np.where(self.mask[:, None], points, 0.0)
        tcp = np.asarray(ideal_tcp, dtype=np.float64)
        if points.shape != (N_DIVISIONS, 3):
            raise ValueError(f"ideal_points must have shape ({N_DIVISIONS}, 3), got {points.shape}")
        if tcp.shape != (3,):
            raise ValueError(f"ideal_tcp must have shape (3,), got {tcp.shape}")
        super().__init__(n_var=space.dim, n_obj=2, xl=space.lower, xu=space.upper, vtype=float)
        self.space = space
        self.ideal_points = points
        self.ideal_tcp = tcp
        self.length = float(length)
        self.n_segments = int(n_segments)
        #: The task's sensing contract when built by :meth:`from_task` (else ``None``).
        self.sensing: Sensing | None = None
        #: Which kernel computes a Jacobian: ``"fused"`` (protocols 1 and 2,
        #: :func:`~contirob_gym.kinematics.evaluate`) or ``"tangent"`` (protocol 3,
        #: :func:`~contirob_gym.kinematics.evaluate_tangent`, for all eight points sensed; the
        #: values are the same, the Jacobian's last bits differ).
        self.jacobian_kernel = "fused"

    @classmethod
    def from_task(
        cls, task: Task, split: str, index: int, *, truth: bool = False
    ) -> ShapeFitProblem:
        """The problem of shape ``index`` of ``task.targets(split)`` with the task's bounds.

        What the task's methods see, built from its sensing contract (:attr:`Task.sensing
        <contirob_gym.tasks.Task.sensing>`): the task's reading of the target
        (:meth:`~contirob_gym.tasks.Task.reading`: its noise, unsensed points 0) and the mask of
        its sensed points, as the benchmark runner builds a trial's problem. ``truth=True``: the
        noise-free problem on all eight points that trials are scored against. On an exactly
        sensed task both are the same. :attr:`sensing` records the contract (``None`` for the
        truth of a task that is not exactly sensed).
        """
        shapes = task.targets(split)
        if not 0 <= index < len(shapes):
            raise ValueError(f"index must be in [0, {len(shapes)}), got {index}")
        space = SearchSpace(*task.bounds())
        sensing = task.sensing
        if truth or sensing.exact:
            out = cls(shapes.division_points[index], shapes.tcp[index], shapes.length, space)
            out.sensing = sensing if sensing.exact else None
            return out
        mask = sensing.mask if sensing.partial else None
        out = cls(task.reading(split, index), shapes.tcp[index], shapes.length, space, mask=mask)
        out.sensing = sensing
        return out

    def evaluate_batch(self, X: np.typing.ArrayLike, *, jacobian: bool = False) -> Evaluation:
        """Objectives and residuals of a batch ``X`` of shape ``(n, 2K)`` (checked, not clipped).

        Through the one evaluator, :func:`contirob_gym.kinematics.evaluate`: each row's sums run
        in a fixed order, so a value does not depend on the batch. With ``jacobian=True`` the
        evaluation also carries ``dr/dc``, shape ``(n, 27, 2K)`` (the analytic Jacobian).
        """
        arr = self.space.check(X)
        if jacobian and self.jacobian_kernel == "tangent" and self.mask is None:
            from contirob_gym.kinematics import evaluate_tangent

            return evaluate_tangent(
                arr, self.ideal_points, self.ideal_tcp, self.length, self.n_segments,
                K=self.space.K,
            )  # fmt: skip
        return evaluate(
            arr,
            self.ideal_points,
            self.ideal_tcp,
            self.length,
            self.n_segments,
            K=self.space.K,
            jacobian=jacobian,
            mask=self.mask,
        )

    def _evaluate(  # pymoo's hook
        self, x: np.ndarray, out: dict[str, Any], *args: Any, **kwargs: Any
    ) -> None:
        out["F"] = self.evaluate_batch(np.atleast_2d(x)).F
