"""Temporal filters: real-time trackers over the coefficients and their rates.

Both trackers use the measurement model of :func:`contirob_gym.kinematics.evaluate` (the 27
residuals of the sensed division points and the TCP vector, and their analytic Jacobian,
``jacobian=True``), whitened by the sensing variant's noise model, and a motion prior at the
frame rate ``dt = 1 / 50 s``:

=====================  ==========================================================================
name                   what it does per frame
=====================  ==========================================================================
``ekf``                iterated extended Kalman filter over ``x = (c, c_dot)`` (``4K`` states)
                       with a constant-velocity process model; ``iterations`` Gauss-Newton
                       relinearisations of the update per frame
``fixed-lag``          fixed-lag smoother: the last ``window`` frames' coefficients solved jointly
                       (Gauss-Newton over the window with a second-difference smoothness prior,
                       warm-started from the previous window); reports the newest frame
=====================  ==========================================================================

Measurement model (both trackers). The residuals ``r(c)`` of :func:`evaluate` are the point
differences ``(p(s_i) - q_i) / (L sqrt 8)`` (24 rows) and the TCP difference ``t(L) - t_q``
(3 rows), so that ``sum r^2 = MSE1 + MSE2``. A sensed reading ``q_i = p_true(s_i) + e_i`` with
``e_i ~ N(0, (sigma L)^2 I)`` (``sigma`` the variant's noise, :class:`~contirob_gym.tracking.run.
Sensing.noise`) and a model-error floor ``f`` (the Chebyshev model cannot reach the physics shape
exactly: a few 1e-4 L on one segment at ``K = 3``, about 2e-3 L on two at ``K = 5``) give the
row standard deviations

.. math::

    \\sigma_{\\text{point}} = \\sqrt{\\sigma^2 + f^2} / \\sqrt 8, \\qquad
    \\sigma_{\\text{tcp}} = f,

and the trackers use the whitened residuals ``r_w = r / sigma_row`` (unsensed points' rows are
zero: the Jacobian rows masked out, as ``evaluate(..., mask=)`` does up to the row weights, which
the whitening replaces).

Process model. Each coefficient ``c_j`` of mode ``i = j mod K`` is a white-noise-acceleration
(constant-velocity) process with spectral density ``q_i = q rho^(2 i)`` [1 / s^3]:

.. math::

    x_{k+1} = F x_k + w_k, \\quad F = \\begin{pmatrix} I & dt\\,I \\\\ 0 & I \\end{pmatrix},
    \\quad Q = \\begin{pmatrix} dt^3/3 & dt^2/2 \\\\ dt^2/2 & dt \\end{pmatrix} \\otimes
    \\operatorname{diag}(q_j).

The smoother's prior is the same process written over positions only: the second difference
``c_k - 2 c_{k-1} + c_{k-2} ~ N(0, diag(q_j) dt^3)`` for every three consecutive frames.

Learned prior (``prior="v1"``, ``strength > 0``). The Gaussian ``N(mu, Sigma)`` of the robot's
``train`` reference optima (:func:`contirob_gym.priors.learn_prior`, Ledoit-Wolf shrinkage)
enters every frame as the pseudo-observation ``c_k ~ N(mu, Sigma / strength)``: the EKF adds
``Lambda = strength Sigma^-1`` to the coefficient block of its predicted information and
``Lambda mu`` to its information vector before the update, the smoother adds
``(c_k - mu)^T Lambda (c_k - mu) / 2`` per window frame. It regularises the directions the
readings leave weak (sparse sensing on two segments: 3 points and the tip tangent for 10
coefficients) and shrinks the noise-driven higher modes (noisy sensing). ``strength`` is tuned
with the process noise on train (:func:`tune`).

Why an iterated EKF and not an unscented filter: the analytic Jacobian is at hand and, as the
compiled kernel runs a single shape across all SIMD lanes, a Jacobian of one shape costs what
a residual evaluation does, while an unscented update needs ``2 n + 1 = 25`` (K = 3) to 41
(K = 5) sigma points (13 to 21 when only the coefficient half is sampled) and still only one
linearisation per update; the measurement is mildly nonlinear over the posterior spread (mm),
but strongly so across a fast step of the set-point, where Gauss-Newton relinearisation
(the iterated update is the Gauss-Newton solution of the MAP problem of the frame) does better
than a fixed sigma-point spread.

Why no filtering library (not gtsam or filterpy): the window problem is a small dense
least-squares problem (``window x 2K <= 160`` unknowns) whose data blocks come from one batched
kernel call of the whole window (up to 16 frames cost one call); a factor-graph library would
add per-factor Python overhead beyond the 0.2 ms budget, and filterpy has no iterated or
windowed update that takes a precomputed Jacobian batch. The per-frame linear algebra (the
EKF's predict and update, the window's Gauss-Newton step) is compiled
(:mod:`contirob_gym.tracking._filter_kernels`): at ``4K <= 20`` states numpy's per-call
dispatch cost more than the arithmetic (EKF 242-255 us of CPU per update with numpy, 121-149 us
compiled, of which the measurement kernel's Jacobian is about 120 us, on a loaded AVX2 EPYC).
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from contirob_gym.datasets import FRAME_DT
from contirob_gym.identification import identify
from contirob_gym.kinematics import DEFAULT_SEGMENTS, JACOBIAN_COST, N_DIVISIONS
from contirob_gym.tracking._filter_kernels import ekf_predict, ekf_update, window_step
from contirob_gym.tracking.trackers import Tracker

if TYPE_CHECKING:
    from contirob_gym.tracking.run import Sensing

__all__ = [
    "MAX_WINDOW",
    "TUNED_SPACE",
    "FixedLagSmoother",
    "IteratedEKF",
    "MeasurementModel",
    "solve_window",
    "tune",
    "window_prior",
]

#: Most frames a window may hold: one batched kernel call (16 SIMD lanes).
MAX_WINDOW = 16
#: Prior standard deviation of the coefficient rates before the first frame [1/s].
RATE_STD0 = 3.0
#: Prior standard deviation of the first frame's coefficients around its ``identify`` fit.
COEFF_STD0 = 0.05
#: Evaluation budget of the first frame's ``identify`` (once per trajectory).
FIRST_BUDGET = 1000
#: Relative Levenberg damping of the window's Gauss-Newton steps (keeps a first sparse frame,
#: which has fewer independent rows than unknowns near the straight rod, solvable).
DAMPING = 1e-6
#: Rows of the residual vector: 8 division points x 3 and the TCP vector.
N_ROWS = 3 * N_DIVISIONS + 3


def _positive(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise ValueError(f"{name} must be a positive number, got {value!r}")
    if not np.isfinite(value) or value <= 0:
        raise ValueError(f"{name} must be a positive number, got {value!r}")
    return float(value)


def _count(value: Any, name: str, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or not lo <= value <= hi:
        raise ValueError(f"{name} must be an integer in [{lo}, {hi}], got {value!r}")
    return int(value)


class MeasurementModel:
    """Whitened residuals and Jacobians of a batch of frames (see the module docstring).

    The values are those of ``evaluate(c, q, t, length, jacobian=True)`` (its compiled pass,
    :func:`contirob_gym.kinematics.residual_jacobian_unchecked`, called directly to save its
    input checks' time; equality is tested), row-scaled by the inverse noise standard
    deviations.

    Parameters
    ----------
    length : float
        Backbone length ``L``.
    K : int
        Modes per axis.
    noise : float
        Point noise standard deviation per coordinate, fraction of ``L`` (``sigma``).
    floor : float
        Model-error floor ``f`` (fraction of ``L`` for the points; the TCP rows' deviation).
    """

    def __init__(self, length: float, K: int, noise: float, floor: float) -> None:
        from contirob_gym.kinematics import residual_jacobian_unchecked

        self._kernel = residual_jacobian_unchecked
        self.length, self.K = float(length), int(K)
        self.per = -(-DEFAULT_SEGMENTS // N_DIVISIONS)
        self.total = self.per * N_DIVISIONS
        point_std = np.sqrt(noise**2 + floor**2) / np.sqrt(N_DIVISIONS)
        self.row_weight = np.concatenate(
            [np.full(3 * N_DIVISIONS, 1.0 / point_std), np.full(3, 1.0 / floor)]
        )

    def weights(self, mask: np.ndarray | None) -> np.ndarray:
        """Row weights ``1 / sigma_row`` (27,), zero on the rows of unsensed points."""
        if mask is None:
            return self.row_weight
        return self.row_weight * np.concatenate([np.repeat(mask, 3), np.ones(3, dtype=bool)])

    def __call__(
        self, coeffs: np.ndarray, points: np.ndarray, tcp: np.ndarray, weights: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Whitened residuals ``(B, 27)`` and Jacobian ``(B, 27, 2K)`` of ``coeffs`` (B, 2K)
        against readings ``points`` (B, 8, 3) (finite; zeros where unsensed) and ``tcp`` (B, 3);
        ``weights`` (B, 27) from :meth:`weights`."""
        c = np.ascontiguousarray(coeffs.reshape(-1, 2, self.K))
        res, jac = self._kernel(c, points, tcp, self.length, self.total, self.per)
        return res * weights, jac * weights[..., None]


@functools.lru_cache(maxsize=32)
def _learned_prior(dataset: str, robot: str, K: int) -> tuple[np.ndarray, np.ndarray]:
    """Mean (2K,) and precision ``Sigma^-1`` (2K, 2K) of the robot's train-optima prior."""
    from contirob_gym.priors import learn_prior

    prior = learn_prior(dataset, robot, K, "train")
    mean, precision = np.array(prior.mean), np.linalg.inv(prior.covariance)
    mean.flags.writeable = precision.flags.writeable = False
    return mean, 0.5 * (precision + precision.T)


def _reading(points: np.ndarray, mask: np.ndarray | None) -> np.ndarray:
    """The reading with unsensed points (NaN or anything) replaced by 0."""
    if mask is None:
        return np.asarray(points, dtype=np.float64)
    return np.where(mask[:, None], points, 0.0)


def _mode_density(q: float, rho: float, K: int) -> np.ndarray:
    """Spectral densities ``q rho^(2 i)`` of the ``2K`` flattened coefficients (mode ``i``)."""
    return q * rho ** (2.0 * np.tile(np.arange(K), 2))


class _Tuned(Tracker):
    """Shared settings: the noise model and the tuned values per robot and sensing."""

    def __init__(
        self,
        q: float,
        rho: float,
        floor: float,
        noise: float | None,
        tuned: Mapping[str, Mapping[str, Mapping[str, float]]] | None,
        strength: float = 0.0,
        prior: str | None = None,
    ) -> None:
        super().__init__()
        self.q = _positive(q, "q")
        self.rho = _positive(rho, "rho")
        self.floor = _positive(floor, "floor")
        if noise is not None and (
            isinstance(noise, bool)
            or not isinstance(noise, int | float | np.floating | np.integer)
            or not np.isfinite(noise)
            or noise < 0
        ):
            raise ValueError(f"noise must be a number >= 0 or None, got {noise!r}")
        self.noise_setting = None if noise is None else float(noise)
        self.noise = 0.0 if noise is None else float(noise)
        self.tuned: dict[str, dict[str, dict[str, float]]] = {}
        for robot, variants in (tuned or {}).items():
            self.tuned[robot] = {}
            for sensing, values in variants.items():
                bad = set(values) - set(TUNED_KEYS)
                if bad:
                    raise ValueError(f"tuned[{robot}][{sensing}] has unknown keys {sorted(bad)}")
                self.tuned[robot][sensing] = {
                    k: _positive(v, f"tuned[{robot}][{sensing}][{k}]") for k, v in values.items()
                }
        if prior is not None and not isinstance(prior, str):
            raise ValueError(f"prior must be a dataset name (e.g. 'v1') or None, got {prior!r}")
        if isinstance(strength, bool) or not isinstance(
            strength, int | float | np.floating | np.integer
        ) or not (np.isfinite(strength) and strength >= 0):  # fmt: skip
            raise ValueError(f"strength must be a number >= 0, got {strength!r}")
        self.prior_dataset = prior
        self.strength = float(strength)
        self.robot: str | None = None
        self._defaults = (self.q, self.rho, self.floor, self.strength)

    def configure(self, robot: str, sensing: Sensing) -> None:
        """Take the noise of ``sensing`` (unless ``noise`` was set) and the tuned values of
        ``(robot, sensing.name)`` (else the constructor's)."""
        self.q, self.rho, self.floor, self.strength = self._defaults
        values = self.tuned.get(robot, {}).get(sensing.name, {})
        self.q = values.get("q", self.q)
        self.rho = values.get("rho", self.rho)
        self.floor = values.get("floor", self.floor)
        self.strength = values.get("strength", self.strength)
        self.noise = float(sensing.noise) if self.noise_setting is None else self.noise_setting
        self.robot = robot

    def _prior_terms(self) -> tuple[np.ndarray, np.ndarray] | None:
        """``(Lambda, Lambda mu)`` of the learned prior at this strength (``None``: no prior).

        ``Lambda = strength * Sigma^-1`` with ``N(mu, Sigma)`` the prior of the robot's
        ``train`` optima at ``K`` (:func:`contirob_gym.priors.learn_prior`, Ledoit-Wolf).
        """
        if self.prior_dataset is None or self.strength == 0.0:
            return None
        if self.robot is None:
            raise ValueError(
                f"{self.name}: a prior needs the robot: call configure(robot, sensing) first"
            )
        mean, precision = _learned_prior(self.prior_dataset, self.robot, self.K)
        lam = self.strength * precision
        return lam, lam @ mean

    def _first(self, points: np.ndarray, tcp: np.ndarray, mask: np.ndarray | None) -> np.ndarray:
        """The first frame's fit by :func:`identify` (flat ``2K``), its evaluations counted."""
        res = identify(points, tcp, K=self.K, length=self.length, budget=FIRST_BUDGET, mask=mask)
        self.evaluations = int(res.evaluations)
        return np.reshape(res.coeffs, -1).astype(np.float64)


class IteratedEKF(_Tuned):
    """Iterated extended Kalman filter over ``x = (c, c_dot)`` (see the module docstring).

    Per frame: predict ``x_bar = F x``, ``P_bar = F P F^T + Q``; then ``iterations``
    Gauss-Newton steps of the MAP problem of the frame, in information form (``H = [J_w, 0]``
    the whitened measurement Jacobian at the current iterate ``x_i``):

    .. math::

        (P_{bar}^{-1} + H^T H)\\, x_{i+1} = P_{bar}^{-1} x_{bar} + H^T (H x_i - r_w(x_i)),
        \\qquad P = (P_{bar}^{-1} + H^T H)^{-1}.

    The first frame starts from :func:`identify` (``FIRST_BUDGET`` evaluations, once per
    trajectory) with rates 0, then takes the same update.

    Parameters
    ----------
    q : float
        Spectral density of the zeroth modes' acceleration [1/s^3].
    rho : float
        Per-mode factor of the density's standard deviation (``q_i = q rho^(2i)``).
    floor : float
        Model-error floor (see the module docstring).
    noise : float or None
        Point noise (fraction of ``L``); ``None``: the sensing variant's (set by
        :meth:`configure`; 0 until then).
    iterations : int
        Gauss-Newton relinearisations per frame, 1 (the EKF) to 5.
    tuned : mapping, optional
        ``{robot: {sensing: {"q": .., "rho": .., "floor": .., "strength": ..}}}``: values
        for :meth:`configure` to take.
    strength : float
        Strength of the learned prior (module docstring); 0 (the default, unless ``tuned``
        sets it) leaves the prior out even when ``prior`` names a dataset.
    prior : str or None
        Dataset whose ``train`` optima of the robot (told by :meth:`configure`) give the
        prior ``N(mu, Sigma)`` (:func:`contirob_gym.priors.learn_prior`); ``None``: no prior.
    """

    name = "ekf"

    def __init__(
        self,
        q: float = 100.0,
        rho: float = 0.5,
        floor: float = 1e-3,
        noise: float | None = None,
        iterations: int = 1,
        tuned: Mapping[str, Mapping[str, Mapping[str, float]]] | None = None,
        strength: float = 0.0,
        prior: str | None = None,
    ) -> None:
        super().__init__(q, rho, floor, noise, tuned, strength, prior)
        self.iterations = _count(iterations, "iterations", 1, 5)
        self._model: MeasurementModel | None = None
        self.x = np.zeros(0)
        self.P = np.zeros((0, 0))

    @property
    def label(self) -> str:
        prior = "" if self.prior_dataset is None else ", prior"
        return f"{self.name}(iterations={self.iterations}{prior})"

    def reset(self, length: float, K: int) -> None:
        super().reset(length, K)
        n = 2 * self.K
        self._model = MeasurementModel(self.length, self.K, self.noise, self.floor)
        qd = _mode_density(self.q, self.rho, self.K)
        dt = FRAME_DT
        self.F = np.block([[np.eye(n), dt * np.eye(n)], [np.zeros((n, n)), np.eye(n)]])
        self.Q = np.block(
            [[np.diag(qd * dt**3 / 3), np.diag(qd * dt**2 / 2)],
             [np.diag(qd * dt**2 / 2), np.diag(qd * dt)]]
        )  # fmt: skip
        self.x = np.zeros(2 * n)
        self.P = np.zeros((2 * n, 2 * n))
        self._started = False
        self._prior = self._prior_terms()
        self._prior_arrays = (np.zeros((n, n)), np.zeros(n)) if self._prior is None else self._prior
        self._identity, self._zeros = np.eye(2 * n), np.zeros((2 * n, 2 * n))

    def update(self, points: np.ndarray, tcp: np.ndarray, mask: np.ndarray | None) -> np.ndarray:
        model = self._model
        assert model is not None  # made by reset()
        n = 2 * self.K
        q = _reading(points, mask)[None]
        t = np.asarray(tcp, dtype=np.float64)[None]
        w = model.weights(mask)[None]
        self.evaluations = 0
        if not self._started:  # predict from the first frame's fit, zero rates, P0
            self._started = True
            self.x = np.concatenate([self._first(points, tcp, mask), np.zeros(n)])
            self.P = np.diag(np.r_[np.full(n, COEFF_STD0**2), np.full(n, RATE_STD0**2)])
            F, Q = self._identity, self._zeros
        else:
            F, Q = self.F, self.Q
        # the learned prior enters as the pseudo-observation c ~ N(mu, Sigma / strength)
        x, info, info_x = ekf_predict(self.x, self.P, F, Q, *self._prior_arrays)
        for _ in range(self.iterations):
            r, jac = model(x[:n], q, t, w)
            x, self.P = ekf_update(info, info_x, x, jac[0], r[0])
            self.evaluations += JACOBIAN_COST
        self.x = x
        return x[:n].reshape(2, self.K).copy()


def window_prior(
    n_past: int, n_window: int, density: np.ndarray, dt: float = FRAME_DT
) -> tuple[np.ndarray, np.ndarray]:
    """The smoothness prior of a window as ``0.5 ||D_w x + D_p p||^2`` (whitened).

    Every three consecutive frames of the chain ``(p, x)`` (``n_past <= 2`` fixed past
    estimates, then ``n_window`` free frames) whose last frame is free give the term
    ``(c_k - 2 c_{k-1} + c_{k-2}) / sqrt(q_j dt^3)`` per coefficient ``j``.

    Parameters
    ----------
    n_past, n_window : int
    density : ndarray, shape (2K,)
        Spectral densities ``q_j``.

    Returns
    -------
    D_w : ndarray, shape (M * 2K, n_window * 2K)
    D_p : ndarray, shape (M * 2K, n_past * 2K)
        Frame-major layouts (frame, coefficient); ``M`` the number of terms.
    """
    chain = n_past + n_window
    rows = []
    for k in range(max(2, n_past), chain):
        row = np.zeros(chain)
        row[k - 2 : k + 1] = (1.0, -2.0, 1.0)
        rows.append(row)
    ops = np.array(rows).reshape(-1, chain)
    scale = np.diag(1.0 / np.sqrt(density * dt**3))
    full = np.kron(ops, scale)
    n = density.size
    return full[:, n_past * n :], full[:, : n_past * n]


def solve_window(
    model: MeasurementModel,
    x: np.ndarray,
    points: np.ndarray,
    tcp: np.ndarray,
    weights: np.ndarray,
    past: np.ndarray,
    density: np.ndarray,
    iterations: int,
    prior: tuple[np.ndarray, np.ndarray] | None = None,
    shift: np.ndarray | None = None,
) -> np.ndarray:
    """Gauss-Newton on a window: ``min 0.5 sum_k ||r_w(c_k)||^2 + 0.5 ||D_w c + D_p p||^2``
    (plus, with a learned prior, ``0.5 sum_k (c_k - mu)^T Lambda (c_k - mu)``).

    Parameters
    ----------
    model : MeasurementModel
    x : ndarray, shape (n, 2K)
        Starting coefficients of the window's frames (oldest first).
    points : ndarray, shape (n, 8, 3)
        Readings (zeros where unsensed).
    tcp : ndarray, shape (n, 3)
    weights : ndarray, shape (n, 27)
        Row weights (:meth:`MeasurementModel.weights`).
    past : ndarray, shape (n_past, 2K)
        Fixed estimates of up to two frames before the window (oldest first).
    density : ndarray, shape (2K,)
        Process spectral densities (:func:`window_prior`).
    iterations : int
        Gauss-Newton steps, each one batched kernel call of the window.
    prior : tuple of ndarray, optional
        ``(D_w^T D_w, D_w^T D_p)`` of :func:`window_prior` for these sizes (a cache; computed
        when omitted), ``D_w^T D_w`` plus ``I (x) Lambda`` with a learned prior.
    shift : ndarray, shape (n * 2K,), optional
        ``(I (x) Lambda) mu`` of the learned prior (its gradient's constant term).

    Returns
    -------
    ndarray, shape (n, 2K)
        The coefficients after ``iterations`` steps.
    """
    n, m = x.shape
    if prior is None:
        d_w, d_p = window_prior(past.shape[0], n, density)
        prior = (d_w.T @ d_w, d_w.T @ d_p)
    prior_h, cross = prior
    prior_g = cross @ past.reshape(-1) if past.size else np.zeros(n * m)
    if shift is not None:
        prior_g = prior_g - shift
    x = np.ascontiguousarray(x, dtype=np.float64)
    for _ in range(iterations):
        r, jac = model(x, points, tcp, weights)
        # DAMPING scales the Hessian's diagonal: a step damping, the optimum is unchanged
        x = window_step(x, jac, r, prior_h, prior_g, DAMPING)
    return x


class FixedLagSmoother(_Tuned):
    """Fixed-lag smoother over the last ``window`` frames (see the module docstring).

    Per frame: the new frame joins the window (the oldest leaves it, its estimate kept as a
    fixed past frame of the prior), starting from the constant-velocity extrapolation
    ``2 c_{k-1} - c_{k-2}``; the window takes ``iterations`` Gauss-Newton steps of
    :func:`solve_window` from the previous window's estimates, and the newest frame's is
    returned. The first frame starts from :func:`identify` (once per trajectory).

    Parameters
    ----------
    window : int
        Frames solved jointly, 2 to :data:`MAX_WINDOW`.
    iterations : int
        Gauss-Newton steps per frame, 1 to 5.
    q, rho, floor, noise, tuned, strength, prior
        As :class:`IteratedEKF`.

    Notes
    -----
    Evaluations are counted as ``JACOBIAN_COST`` per frame of the window per step (the
    window's Jacobians are one kernel call, whose wall time is that of one frame's).
    """

    name = "fixed-lag"

    def __init__(
        self,
        window: int = 8,
        iterations: int = 1,
        q: float = 100.0,
        rho: float = 0.5,
        floor: float = 1e-3,
        noise: float | None = None,
        tuned: Mapping[str, Mapping[str, Mapping[str, float]]] | None = None,
        strength: float = 0.0,
        prior: str | None = None,
    ) -> None:
        super().__init__(q, rho, floor, noise, tuned, strength, prior)
        self.window = _count(window, "window", 2, MAX_WINDOW)
        self.iterations = _count(iterations, "iterations", 1, 5)
        self._model: MeasurementModel | None = None

    @property
    def label(self) -> str:
        prior = "" if self.prior_dataset is None else ", prior"
        return f"{self.name}(window={self.window}, iterations={self.iterations}{prior})"

    def reset(self, length: float, K: int) -> None:
        super().reset(length, K)
        self._model = MeasurementModel(self.length, self.K, self.noise, self.floor)
        self.density = _mode_density(self.q, self.rho, self.K)
        self._priors: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}
        m = 2 * self.K
        self.x = np.zeros((0, m))
        self.past = np.zeros((0, m))
        self.points = np.zeros((0, N_DIVISIONS, 3))
        self.tcp = np.zeros((0, 3))
        self.w = np.zeros((0, N_ROWS))
        self._prior = self._prior_terms()

    def update(self, points: np.ndarray, tcp: np.ndarray, mask: np.ndarray | None) -> np.ndarray:
        model = self._model
        assert model is not None  # made by reset()
        self.evaluations = 0
        if self.x.shape[0] == 0:
            start = self._first(points, tcp, mask)
        elif self.x.shape[0] == 1 and self.past.shape[0] == 0:
            start = self.x[-1]
        else:
            chain = np.concatenate([self.past, self.x])
            start = 2.0 * chain[-1] - chain[-2]
        self.x = np.concatenate([self.x, start[None]])
        self.points = np.concatenate([self.points, _reading(points, mask)[None]])
        self.tcp = np.concatenate([self.tcp, np.asarray(tcp, dtype=np.float64)[None]])
        self.w = np.concatenate([self.w, model.weights(mask)[None]])
        if self.x.shape[0] > self.window:
            self.past = np.concatenate([self.past, self.x[:1]])[-2:]
            self.x, self.points = self.x[1:], self.points[1:]
            self.tcp, self.w = self.tcp[1:], self.w[1:]
        key = (self.past.shape[0], self.x.shape[0])
        if key not in self._priors:
            d_w, d_p = window_prior(*key, self.density)
            h, cross = d_w.T @ d_w, d_w.T @ d_p
            if self._prior is not None:  # the learned prior on every frame of the window
                h = h + np.kron(np.eye(key[1]), self._prior[0])
            self._priors[key] = (h, cross)
        self.x = solve_window(
            model, self.x, self.points, self.tcp, self.w, self.past, self.density,
            self.iterations, self._priors[key],
            None if self._prior is None else np.tile(self._prior[1], key[1]),
        )  # fmt: skip
        self.evaluations += self.iterations * JACOBIAN_COST * self.x.shape[0]
        return self.x[-1].reshape(2, self.K).copy()


#: The tuning search space: (low, high) of a log-uniform draw per setting (``strength`` only
#: for a tracker with a learned prior).
TUNED_SPACE = {
    "q": (1e-1, 1e4), "rho": (0.2, 2.0), "floor": (1e-5, 1e-2), "strength": (1e-4, 1e1),
}  # fmt: skip
#: Keys a ``tuned`` mapping may set.
TUNED_KEYS = tuple(TUNED_SPACE)
#: Tuning objectives: the mean RMS backbone error [mm], or the share of frames not solved
#: (ties broken by the RMS error, 1e-6 per mm).
OBJECTIVES = ("rms", "unsolved")


def tune(
    name: str,
    robot: str,
    K: int,
    sensing: str,
    *,
    trials: int = 25,
    seed: int = 0,
    n_trajectories: int = 6,
    dataset: str = "v1",
    objective: str = "rms",
    **settings: Any,
) -> dict[str, float]:
    """Process noise, floor (and prior strength) of a filter tuned on ``robot``'s ``train``
    trajectories.

    A seeded Optuna TPE search (``trials`` trials, sampler seeded from
    ``SeedSequence([seed, crc32(name/robot/sensing)])``) over :data:`TUNED_SPACE` (``strength``
    only when ``settings`` give a ``prior``) minimising ``objective`` (:data:`OBJECTIVES`) of
    the tracker (``name`` with ``settings``) under ``sensing`` on the first ``n_trajectories``
    train trajectories (never ``val`` or ``test``; :func:`score_tuned` reports val).

    Returns
    -------
    dict
        ``{"q": .., "rho": .., "floor": .., ["strength": ..,] "rms_mm": .., "solved": ..}``:
        the best trial's values and its train scores.
    """
    import zlib

    import optuna

    from contirob_gym import datasets
    from contirob_gym.tracking.metrics import score_frames
    from contirob_gym.tracking.run import SENSING, track
    from contirob_gym.tracking.trackers import make_tracker

    if sensing not in SENSING:
        raise ValueError(f"unknown sensing {sensing!r}; valid: {list(SENSING)}")
    if objective not in OBJECTIVES:
        raise ValueError(f"unknown objective {objective!r}; valid: {list(OBJECTIVES)}")
    full = datasets.load_trajectories(dataset, "train", robot)
    subset = _first_trajectories(full, n_trajectories)
    key = zlib.crc32(f"{name}/{robot}/{sensing}".encode())
    sampler_seed = int(np.random.SeedSequence([seed, key]).generate_state(1)[0])
    space = {k: v for k, v in TUNED_SPACE.items() if k != "strength" or settings.get("prior")}

    def run(trial: optuna.Trial) -> float:
        values = {k: trial.suggest_float(k, *span, log=True) for k, span in space.items()}
        tracker = make_tracker(name, noise=None, **values, **settings)
        tracker.configure(robot, SENSING[sensing])
        s = score_frames(track(tracker, subset, K, sensing), subset.length)
        trial.set_user_attr("rms_mm", s.mean_rms_mm)
        trial.set_user_attr("solved", s.solved)
        if not np.isfinite(s.mean_rms_mm):
            return 1e9
        return s.mean_rms_mm if objective == "rms" else 1.0 - s.solved + 1e-6 * s.mean_rms_mm

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(sampler=optuna.samplers.TPESampler(seed=sampler_seed))
    study.optimize(run, n_trials=trials)
    best = study.best_trial
    return {**best.params, "rms_mm": best.user_attrs["rms_mm"], "solved": best.user_attrs["solved"]}


def score_tuned(
    name: str,
    robot: str,
    K: int,
    sensing: str,
    values: Mapping[str, float],
    *,
    split: str = "val",
    dataset: str = "v1",
    **settings: Any,
) -> Any:
    """:class:`~contirob_gym.tracking.metrics.TrackingScores` of a filter with tuned
    ``values`` on every trajectory of ``split`` (``val`` to report a tuning; ``test`` only to
    report, never to choose)."""
    from contirob_gym import datasets
    from contirob_gym.tracking.metrics import score_frames
    from contirob_gym.tracking.run import SENSING, track
    from contirob_gym.tracking.trackers import make_tracker

    values = {k: v for k, v in values.items() if k in TUNED_KEYS}
    trajectories = datasets.load_trajectories(dataset, split, robot)
    tracker = make_tracker(name, noise=None, **values, **settings)
    tracker.configure(robot, SENSING[sensing])
    return score_frames(track(tracker, trajectories, K, sensing), trajectories.length)


_OPTIMUM_FIELDS = ("fitness", "mse1", "mse2", "coeffs", "hits", "starts")


def _first_trajectories(trajectories: Any, n: int) -> Any:
    """The first ``n`` trajectories of a :class:`~contirob_gym.datasets.TrajectorySet`
    (the train sets interleave their kinds, so a prefix holds every kind)."""
    import dataclasses

    n = min(int(n), len(trajectories))
    inputs = {k: v[:n] for k, v in trajectories.inputs.items()}
    optima = {
        k: dataclasses.replace(o, **{f: getattr(o, f)[:n] for f in _OPTIMUM_FIELDS})
        for k, o in trajectories.optima.items()
    }
    return dataclasses.replace(
        trajectories, ids=trajectories.ids[:n], division_points=trajectories.division_points[:n],
        tcp=trajectories.tcp[:n], inputs=inputs, optima=optima,
    )  # fmt: skip


def _setting(value: str) -> int | str:
    try:
        return int(value)
    except ValueError:
        return value


def main(argv: list[str] | None = None) -> int:
    """``python -m contirob_gym.tracking.filters``: tune the filters of a tracking config.

    For every robot (``--robot``: only these) and sensing of the config (``--config``, default
    ``v1-filters``) and each ``--tracker`` (``ekf`` or ``fixed-lag``, with the settings given as
    ``key=value``, e.g. ``ekf:iterations=1,prior=v1``), runs :func:`tune` on train, scores the
    best values on val (:func:`score_tuned`) and writes the ``tuned`` mappings with both scores
    and the wall time as JSON (``--out``).
    """
    import argparse
    import json
    import time
    from pathlib import Path

    from contirob_gym._config_io import resolve_config
    from contirob_gym.tracking.board import load_config

    parser = argparse.ArgumentParser(prog="python -m contirob_gym.tracking.filters")
    parser.add_argument("--config", default="v1-filters")
    parser.add_argument("--tracker", action="append", required=True,
                        help="NAME[:key=value,...], e.g. fixed-lag:window=8,prior=v1")  # fmt: skip
    parser.add_argument("--robot", action="append", help="tune only these robots")
    parser.add_argument("--trials", type=int, default=25)
    parser.add_argument("--trajectories", type=int, default=6)
    parser.add_argument("--objective", choices=OBJECTIVES, default="rms")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    config = load_config(resolve_config(args.config, "tracking"))
    out: dict[str, Any] = {}
    for spec in args.tracker:
        name, _, rest = spec.partition(":")
        settings = {k: _setting(v) for k, v in (kv.split("=") for kv in rest.split(",") if kv)}
        tuned: dict[str, dict[str, dict[str, float]]] = {}
        for robot, K in config.robots.items():
            if args.robot and robot not in args.robot:
                continue
            for sensing in config.sensing:
                start = time.perf_counter()
                best = tune(name, robot, K, sensing, trials=args.trials, seed=args.seed,
                            n_trajectories=args.trajectories, dataset=config.dataset,
                            objective=args.objective, **settings)  # fmt: skip
                val = score_tuned(name, robot, K, sensing, best, split="val",
                                  dataset=config.dataset, **settings)  # fmt: skip
                best.update(val_rms_mm=val.mean_rms_mm, val_solved=val.solved,
                            wall_s=time.perf_counter() - start)  # fmt: skip
                print(name, settings, robot, sensing, best, flush=True)
                tuned.setdefault(robot, {})[sensing] = best
        out[spec] = tuned
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=1, sort_keys=True) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
