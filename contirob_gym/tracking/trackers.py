"""Tracking baselines: per-frame identifiers with state carried between frames.

Every tracker implements :class:`Tracker`: ``reset(length, K)`` before a trajectory, then
``update(points, tcp, mask)`` once per frame, returning the frame's coefficients ``(2, K)`` and
setting :attr:`Tracker.evaluations` to the model evaluations that frame cost.

=====================  ==========================================================================
name                   what it does per frame
=====================  ==========================================================================
``gauss-newton-warm``  Levenberg-Marquardt with the analytic Jacobian from the previous frame's
                       coefficients, at most ``budget`` evaluations (compiled kernel of
                       :func:`contirob_gym.identify`; first frame from the straight rod)
``identify``           :func:`contirob_gym.identify` from scratch (straight rod plus its fallback
                       starts), ``budget`` evaluations: what a tracker without memory does
``nearest-frame``      the reference optimum of the closest train frame (brute-force distance on
                       the 27-vector of sensed points and TCP), optionally refined by warm LM
                       with ``budget`` evaluations; 0 evaluations when ``budget = 0``
``regressor``          the supervised regressor's prediction (a torch MLP trained on the robot's
                       static ``train`` shapes by ``contirob train regressor``, see
                       :mod:`contirob_gym.learned`), optionally refined by
                       warm LM with ``budget`` evaluations; 0 evaluations when ``budget = 0``
``straight``           the straight rod ``c = 0``: the floor every tracker must beat
``ekf``                iterated extended Kalman filter over the coefficients and their rates
                       (:class:`contirob_gym.tracking.filters.IteratedEKF`)
``fixed-lag``          fixed-lag smoother over the last frames
                       (:class:`contirob_gym.tracking.filters.FixedLagSmoother`)
=====================  ==========================================================================
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from contirob_gym.identification import identify
from contirob_gym.kinematics import DEFAULT_SEGMENTS, JACOBIAN_COST, N_DIVISIONS

if TYPE_CHECKING:
    from contirob_gym.tracking.run import Sensing

__all__ = [
    "TRACKERS",
    "IdentifyTracker",
    "NearestFrameTracker",
    "RegressorTracker",
    "StraightTracker",
    "Tracker",
    "WarmGaussNewton",
    "make_tracker",
]


class Tracker(ABC):
    """A per-frame identifier that may keep state between the frames of one trajectory.

    Attributes
    ----------
    name : str
        Registry name.
    evaluations : int
        Model evaluations spent on the last frame (a Jacobian counts ``JACOBIAN_COST``).
    """

    name: ClassVar[str] = ""

    def __init__(self) -> None:
        self.evaluations = 0
        self.length = 1.0
        self.K = 3

    def reset(self, length: float, K: int) -> None:
        """Start a new trajectory of a robot of length ``length`` at ``K`` modes per axis."""
        self.length = float(length)
        self.K = int(K)
        self.evaluations = 0

    def configure(self, robot: str, sensing: Sensing) -> None:  # noqa: B027 (optional hook)
        """Be told the robot and the sensing variant before a trajectory set is tracked
        (``contirob track`` calls it; the temporal filters take their noise model and tuned
        values from it). The default ignores them."""

    @abstractmethod
    def update(self, points: np.ndarray, tcp: np.ndarray, mask: np.ndarray | None) -> np.ndarray:
        """Coefficients ``(2, K)`` of the frame sensed as ``points`` (8, 3) and ``tcp`` (3,).

        ``mask`` (8,) bool marks the sensed division points (``None``: all); unsensed points
        may hold anything.
        """

    @property
    def label(self) -> str:
        """Name with its settings, e.g. ``gauss-newton-warm(budget=7)``."""
        budget = getattr(self, "budget", None)
        return self.name if budget is None else f"{self.name}(budget={budget})"


class _LM:
    """Lean per-frame access to the compiled Levenberg-Marquardt kernel of ``identify``."""

    def __init__(self, length: float, K: int, n_segments: int = DEFAULT_SEGMENTS) -> None:
        from contirob_gym.identification import _run

        self._run = _run
        self.length = float(length)
        self.per = -(-n_segments // N_DIVISIONS)
        self.total = self.per * N_DIVISIONS
        self.x = np.zeros((1, 2 * K))
        self.q = np.zeros((1, N_DIVISIONS, 3))
        self.t = np.zeros((1, 3))
        self.w = np.zeros((1, N_DIVISIONS))

    def solve(
        self, points: np.ndarray, tcp: np.ndarray, mask: np.ndarray | None, budget: int
    ) -> int:
        """LM from ``self.x`` (updated in place) on one frame; returns evaluations spent."""
        if mask is None:
            self.q[0] = points
            self.w[0] = 1.0 / (self.length * np.sqrt(N_DIVISIONS))
        else:
            self.q[0] = np.where(mask[:, None], points, 0.0)
            self.w[0] = np.where(mask, 1.0 / (self.length * np.sqrt(mask.sum())), 0.0)
        self.t[0] = tcp
        _, evals, _, _ = self._run(
            self.x, self.q, self.t, self.w, self.length, self.total, self.per, budget, 0.0, 0.0
        )
        return int(evals[0])


def _refine(
    tracker: NearestFrameTracker | RegressorTracker,
    start: np.ndarray,
    points: np.ndarray,
    tcp: np.ndarray,
    mask: np.ndarray | None,
) -> np.ndarray:
    """Put ``start`` into ``tracker._lm``, refine it by LM with ``tracker.budget`` evaluations
    (none when 0), set ``tracker.evaluations`` and return the coefficients ``(2, K)``."""
    lm = tracker._lm
    assert lm is not None  # made by reset()
    lm.x[0] = np.reshape(start, -1)
    tracker.evaluations = 0
    if tracker.budget:
        tracker.evaluations = lm.solve(points, tcp, mask, tracker.budget)
    return lm.x[0].reshape(2, tracker.K).copy()


def _check_budget(budget: int, minimum: int) -> int:
    if isinstance(budget, bool) or not isinstance(budget, int | np.integer) or budget < minimum:
        raise ValueError(f"budget must be an integer >= {minimum}, got {budget!r}")
    return int(budget)


class WarmGaussNewton(Tracker):
    """LM with the analytic Jacobian, warm-started from the previous frame (see module).

    Parameters
    ----------
    budget : int
        Evaluations per frame, ``>= JACOBIAN_COST + 1`` (one LM iteration: the Jacobian with
        the residual, ``JACOBIAN_COST``, and one trial step).
    """

    name = "gauss-newton-warm"

    def __init__(self, budget: int = 2 * (JACOBIAN_COST + 1)) -> None:
        super().__init__()
        self.budget = _check_budget(budget, JACOBIAN_COST + 1)
        self._lm: _LM | None = None

    def reset(self, length: float, K: int) -> None:
        super().reset(length, K)
        self._lm = _LM(length, K)

    def update(self, points: np.ndarray, tcp: np.ndarray, mask: np.ndarray | None) -> np.ndarray:
        assert self._lm is not None  # made by reset()
        self.evaluations = self._lm.solve(points, tcp, mask, self.budget)
        return self._lm.x[0].reshape(2, self.K).copy()


class IdentifyTracker(Tracker):
    """:func:`contirob_gym.identify` from scratch on every frame (no memory).

    Parameters
    ----------
    budget : int
        Evaluations per frame (the fallback starts share it).
    """

    name = "identify"

    def __init__(self, budget: int = 1000) -> None:
        super().__init__()
        self.budget = _check_budget(budget, JACOBIAN_COST + 1)

    def update(self, points: np.ndarray, tcp: np.ndarray, mask: np.ndarray | None) -> np.ndarray:
        res = identify(points, tcp, K=self.K, length=self.length, budget=self.budget, mask=mask)
        self.evaluations = int(res.evaluations)
        return res.coeffs


class NearestFrameTracker(Tracker):
    """Optimum of the closest train frame, optionally refined by warm LM (see module).

    Parameters
    ----------
    train_points : ndarray, shape (N, 8, 3)
        Division points of the train frames (and static shapes) of the same robot.
    train_tcp : ndarray, shape (N, 3)
    train_coeffs : ndarray, shape (N, 2, K)
        Their reference optima at the tracker's ``K``.
    budget : int
        LM evaluations per frame after the look-up (0: the look-up only).
    """

    name = "nearest-frame"

    def __init__(
        self,
        train_points: np.typing.ArrayLike,
        train_tcp: np.typing.ArrayLike,
        train_coeffs: np.typing.ArrayLike,
        budget: int = 0,
    ) -> None:
        super().__init__()
        self.budget = 0 if budget == 0 else _check_budget(budget, JACOBIAN_COST + 1)
        self.points = np.asarray(train_points, float)
        self.tcp = np.asarray(train_tcp, float)
        self.coeffs = np.asarray(train_coeffs, float)
        n = self.points.shape[0]
        if self.points.shape != (n, N_DIVISIONS, 3) or self.tcp.shape != (n, 3) or n == 0:
            raise ValueError("train_points must be (N, 8, 3) and train_tcp (N, 3), N >= 1")
        if self.coeffs.shape[:2] != (n, 2):
            raise ValueError(f"train_coeffs must be (N, 2, K), got {self.coeffs.shape}")
        self._lm: _LM | None = None
        self._features: tuple[np.ndarray, np.ndarray] | None = None

    def reset(self, length: float, K: int) -> None:
        if K != self.coeffs.shape[-1]:
            raise ValueError(f"the table holds K={self.coeffs.shape[-1]} optima, asked K={K}")
        super().reset(length, K)
        self._lm = _LM(length, K)
        scale = 1.0 / (self.length * np.sqrt(N_DIVISIONS))
        self._features = (self.points * scale, self.tcp)

    def update(self, points: np.ndarray, tcp: np.ndarray, mask: np.ndarray | None) -> np.ndarray:
        assert self._features is not None  # made by reset()
        pts, tcps = self._features
        scale = 1.0 / (self.length * np.sqrt(N_DIVISIONS))
        d = pts - points * scale
        if mask is not None:
            d = d[:, mask]
        dist = np.einsum("nij,nij->n", d, d) + np.einsum("ni,ni->n", tcps - tcp, tcps - tcp)
        return _refine(self, self.coeffs[int(np.argmin(dist))], points, tcp, mask)


class RegressorTracker(Tracker):
    """The regressor's one-shot prediction, optionally refined by warm LM (see module).

    Parameters
    ----------
    model : str or Path
        A model file written by ``contirob train regressor`` (verified by its SHA-256 on load).
    budget : int
        LM evaluations per frame after the prediction (0: the prediction only).
    """

    name = "regressor"

    def __init__(self, model: str, budget: int = 0) -> None:
        from contirob_gym.learned.records import file_sha256
        from contirob_gym.learned.regressor import load_model

        super().__init__()
        self.budget = 0 if budget == 0 else _check_budget(budget, JACOBIAN_COST + 1)
        self.model_path = str(model)
        self.model = load_model(self.model_path, file_sha256(self.model_path))
        self._lm: _LM | None = None

    def reset(self, length: float, K: int) -> None:
        if K != self.model.K or not np.isclose(length, self.model.length, rtol=1e-9):
            raise ValueError(
                f"regressor {self.model_path} predicts K={self.model.K} for L={self.model.length}"
                f", asked K={K} for L={length}"
            )
        super().reset(length, K)
        self._lm = _LM(length, K)

    def update(self, points: np.ndarray, tcp: np.ndarray, mask: np.ndarray | None) -> np.ndarray:
        from contirob_gym.learned.features import shape_features

        seen = points if mask is None else np.where(mask[:, None], points, 0.0)
        start = self.model.predict(shape_features(seen, tcp, self.length))
        return _refine(self, start, points, tcp, mask)


class StraightTracker(Tracker):
    """The straight rod on every frame (0 evaluations)."""

    name = "straight"

    def update(self, points: np.ndarray, tcp: np.ndarray, mask: np.ndarray | None) -> np.ndarray:
        self.evaluations = 0
        return np.zeros((2, self.K))


#: Registered trackers by name.
TRACKERS: dict[str, type[Tracker]] = {
    cls.name: cls
    for cls in (
        WarmGaussNewton,
        IdentifyTracker,
        NearestFrameTracker,
        RegressorTracker,
        StraightTracker,
    )
}


# the temporal filters subclass Tracker, so they register after it exists
from contirob_gym.tracking.filters import FixedLagSmoother, IteratedEKF  # noqa: E402

TRACKERS["ekf"] = IteratedEKF  # == IteratedEKF.name (tested; a literal for the import cycle)
TRACKERS["fixed-lag"] = FixedLagSmoother


def make_tracker(name: str, **settings: Any) -> Tracker:
    """A tracker by registry name with its settings (``ValueError`` names an unknown one)."""
    if name not in TRACKERS:
        raise ValueError(f"unknown tracker {name!r}; registered: {sorted(TRACKERS)}")
    return TRACKERS[name](**settings)
