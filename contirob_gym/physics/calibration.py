"""Calibration: fit effective physical parameters to measured shapes with known tensions.

A real robot never matches its drawing: the elastomer is softer than the datasheet, the tendons
lose force to friction, the base is mounted slightly tilted. :func:`calibrate` fits a few
effective scalars of a :class:`~contirob_gym.physics.Robot` to measured marker (or point)
positions of static configurations whose tendon tensions are known, by
``scipy.optimize.least_squares`` (trust-region reflective, bounds, a finite-difference
Jacobian) over the quasi-static solves of :func:`~contirob_gym.physics.solve_statics`; each
configuration's solve is warm-started from its previous evaluation. The parameters, of which the
user chooses any subset (:data:`PARAMETERS`):

============== ==========================================================================
``stiffness``  factor on Young's and shear modulus, ``E`` and ``G`` (profiles scaled pointwise)
``offset``     factor on every tendon's routing offset ``r_i(s)`` (converging, general paths)
``density``    factor on the rod's density (its self-weight; ``Robot.point_masses`` unchanged)
``efficiency`` factor on the commanded tensions (friction-free: one factor for all tendons)
``tilt_x``     base tilt about the base frame's x axis [rad]
``tilt_y``     base tilt about the base frame's y axis [rad]
============== ==========================================================================

(``"base_tilt"`` stands for both tilts). A quasi-static shape depends on the loads only
relative to the stiffness: scaling ``E``, ``G``, the density and the tensions by one factor
changes no shape, so fit at most two of ``stiffness``, ``density`` and ``efficiency`` (all three
warn). The calibrated base rotation is
``base_rotation @ Rx(tilt_x) @ Ry(tilt_y)``. The result (:class:`Calibration`) holds the fitted
values, the calibrated robot, the per-configuration marker errors, and predicts and scores other
configurations (:meth:`Calibration.report`, a :class:`CalibrationReport`).
"""

from __future__ import annotations

import dataclasses
import math
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.optimize import least_squares

from contirob_gym.physics.geometry import Profile, _evaluate, sample_backbone
from contirob_gym.physics.model import Robot, Tendon
from contirob_gym.physics.statics import StaticsConvergenceError, StaticsResult, solve_statics

if TYPE_CHECKING:
    from contirob_gym.measurements import Measurements

__all__ = [
    "PARAMETERS",
    "Calibration",
    "CalibrationReport",
    "apply_factors",
    "calibrate",
    "marker_report",
]

#: The parameters :func:`calibrate` can fit, in the order of ``Calibration.values``.
PARAMETERS: tuple[str, ...] = ("stiffness", "offset", "density", "efficiency", "tilt_x", "tilt_y")
#: Parameters that change the robot itself (given to a robot factory).
ROBOT_FACTORS: tuple[str, ...] = ("stiffness", "offset", "density")
ALIASES: dict[str, tuple[str, ...]] = {"base_tilt": ("tilt_x", "tilt_y")}
DEFAULT_INITIAL: dict[str, float] = {
    "stiffness": 1.0,
    "offset": 1.0,
    "density": 1.0,
    "efficiency": 1.0,
    "tilt_x": 0.0,
    "tilt_y": 0.0,
}
#: Default bounds: factors within a factor 100 of 1 (always positive), tilts within 0.5 rad.
DEFAULT_BOUNDS: dict[str, tuple[float, float]] = {
    "stiffness": (1e-2, 1e2),
    "offset": (1e-2, 1e2),
    "density": (1e-2, 1e2),
    "efficiency": (1e-2, 1e2),
    "tilt_x": (-0.5, 0.5),
    "tilt_y": (-0.5, 0.5),
}

RobotFactory = Callable[[dict[str, float]], Robot]


def _scaled(q: float | Profile, f: float) -> float | Profile:
    """A rod or tendon quantity times ``f`` (a profile is scaled pointwise)."""
    if f == 1.0:
        return q
    if isinstance(q, Profile):
        if q.is_piecewise_linear:
            return Profile(knots=q.knots, values=tuple(f * v for v in q.values))
        func, der = q.func, q.derivative
        assert func is not None

        def scaled_func(s: np.ndarray) -> np.ndarray:
            return f * _evaluate(func, np.asarray(s, dtype=float))

        scaled_der = None
        if der is not None:

            def scaled_der(s: np.ndarray) -> np.ndarray:
                return f * _evaluate(der, np.asarray(s, dtype=float))

        return Profile(func=scaled_func, derivative=scaled_der)
    return float(q) * f


def _scaled_path(fn: Callable[..., Any] | None, f: float) -> Callable[..., Any] | None:
    if fn is None:
        return None

    def scaled(s: Any) -> np.ndarray:
        return f * np.asarray(fn(s), dtype=float)

    return scaled


def _scaled_tendon(t: Tendon, f: float) -> Tendon:
    if f == 1.0:
        return t
    if t.path is not None:
        return dataclasses.replace(
            t,
            offset=_scaled(t.offset, f),
            path=_scaled_path(t.path, f),
            path_derivative=_scaled_path(t.path_derivative, f),
        )
    return dataclasses.replace(t, offset=_scaled(t.offset, f))


def apply_factors(
    robot: Robot, *, stiffness: float = 1.0, offset: float = 1.0, density: float = 1.0
) -> Robot:
    """The robot with its moduli, tendon offsets and rod density scaled.

    Parameters
    ----------
    robot : Robot
    stiffness : float
        Factor on ``E`` and ``G`` (> 0).
    offset : float
        Factor on every tendon's routing offset (> 0; a general path is scaled too).
    density : float
        Factor on the rod's density (> 0; point masses are unchanged).

    Returns
    -------
    Robot
        A new robot (the same object when every factor is 1).
    """
    for name, f in (("stiffness", stiffness), ("offset", offset), ("density", density)):
        if not (isinstance(f, int | float | np.floating) and math.isfinite(f) and f > 0.0):
            raise ValueError(f"the {name} factor must be a finite number > 0, got {f!r}")
    if stiffness == offset == density == 1.0:
        return robot
    rod = robot.rod
    new_rod = dataclasses.replace(
        rod,
        youngs_modulus=_scaled(rod.youngs_modulus, float(stiffness)),
        shear_modulus=_scaled(rod.shear_modulus, float(stiffness)),
        density=_scaled(rod.density, float(density)),
    )
    tendons = tuple(_scaled_tendon(t, float(offset)) for t in robot.tendons)
    return dataclasses.replace(robot, rod=new_rod, tendons=tendons)


def _rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


@dataclass(frozen=True)
class CalibrationReport:
    """Marker errors of predicted against measured positions.

    Attributes
    ----------
    errors : ndarray, shape (n, M)
        Euclidean error of each marker in each configuration [m] (NaN where not measured).
    mean_marker : float
        Mean over all measured markers and configurations [m].
    tip : float
        Mean error of the tip marker (the one at the largest arc length) [m].
    per_marker : ndarray, shape (M,)
        Mean error of each marker over the configurations [m].
    predicted : ndarray, shape (n, M, 3)
        The predicted positions [m].
    """

    errors: np.ndarray
    mean_marker: float
    tip: float
    per_marker: np.ndarray
    predicted: np.ndarray

    def summary(self, unit: str = "mm") -> str:
        """One line: the mean, tip and per-marker errors (in mm by default, or m)."""
        k = 1e3 if unit == "mm" else 1.0
        per = " / ".join(f"{k * e:.2f}" for e in self.per_marker)
        return (
            f"mean marker {k * self.mean_marker:.2f} {unit}, tip {k * self.tip:.2f} {unit} "
            f"(per marker {per}) on {self.errors.shape[0]} configurations"
        )


def marker_report(
    predicted: np.typing.ArrayLike, measured: np.typing.ArrayLike, s: np.typing.ArrayLike
) -> CalibrationReport:
    """Score predicted marker positions against measured ones.

    Parameters
    ----------
    predicted, measured : array_like, shape (n, M, 3)
        Positions [m]; a NaN row of ``measured`` is a marker not seen in that configuration.
    s : array_like, shape (M,)
        The markers' arc lengths [m]; the tip marker is the one at the largest ``s``.

    Returns
    -------
    CalibrationReport
    """
    pred = np.asarray(predicted, dtype=float)
    meas = np.asarray(measured, dtype=float)
    s_arr = np.asarray(s, dtype=float)
    if pred.ndim != 3 or pred.shape[-1] != 3 or pred.shape != meas.shape:
        raise ValueError(
            f"predicted and measured must both have shape (n, M, 3), got {pred.shape} and "
            f"{meas.shape}"
        )
    if s_arr.shape != (pred.shape[1],):
        raise ValueError(f"s must have shape ({pred.shape[1]},), got {s_arr.shape}")
    err = np.linalg.norm(pred - meas, axis=-1)
    seen = np.isfinite(err)
    if not seen.any():
        raise ValueError("no measured marker to score")
    tip = int(np.argmax(s_arr))
    with np.errstate(invalid="ignore"):
        per = np.array(
            [err[seen[:, j], j].mean() if seen[:, j].any() else np.nan for j in range(err.shape[1])]
        )
    return CalibrationReport(
        errors=err,
        mean_marker=float(err[seen].mean()),
        tip=float(per[tip]),
        per_marker=per,
        predicted=pred,
    )


@dataclass(frozen=True, eq=False)
class Calibration:
    """Result of :func:`calibrate`.

    Attributes
    ----------
    names : tuple of str
        The fitted parameters (in :data:`PARAMETERS` order).
    values : dict of str to float
        Every parameter of :data:`PARAMETERS` at its calibrated value (unfitted ones at their
        initial value): factors, and tilts in rad.
    initial : dict of str to float
        The starting values.
    robot : Robot
        The calibrated robot (stiffness, offset and density applied).
    base_rotation : ndarray, shape (3, 3)
        The calibrated base rotation (the given one tilted).
    base_position : ndarray, shape (3,)
        The base position [m] (as given).
    residuals : ndarray, shape (n, M)
        Marker errors [m] of the calibration configurations at the calibrated values.
    initial_residuals : ndarray, shape (n, M)
        The same at the starting values.
    cost : float
        ``0.5 * sum(residual^2)`` at the solution [m^2] (weighted).
    nfev : int
        Objective evaluations of ``least_squares`` (without the Jacobian's).
    n_solves : int
        Static solves in total (Jacobian included).
    success : bool
        ``least_squares``' convergence flag (False when stopped by ``max_nfev``).
    message : str
        Its message.
    wall_time : float
        Seconds spent in :func:`calibrate`.
    """

    names: tuple[str, ...]
    values: dict[str, float]
    initial: dict[str, float]
    robot: Robot
    base_rotation: np.ndarray
    base_position: np.ndarray
    residuals: np.ndarray
    initial_residuals: np.ndarray
    cost: float
    nfev: int
    n_solves: int
    success: bool
    message: str
    wall_time: float
    s: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))
    offsets: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 3)))
    gravity: np.ndarray | None = field(repr=False, default=None)
    n_nodes: int = 64

    @property
    def efficiency(self) -> float:
        """The calibrated tension factor."""
        return self.values["efficiency"]

    def predict(self, tensions: np.typing.ArrayLike) -> np.ndarray:
        """Predicted marker positions for configurations of known (commanded) tensions.

        Parameters
        ----------
        tensions : array_like, shape (n, n_tendons)
            [N]; multiplied by the calibrated efficiency.

        Returns
        -------
        ndarray, shape (n, M, 3)
            Marker positions [m] in the measurement frame.
        """
        tau = _check_tensions(tensions, None, self.robot.n_tendons)
        out = np.empty((len(tau), len(self.s), 3))
        for i, t in enumerate(tau):
            res = _solve(self.robot, self.efficiency * t, self)
            out[i] = _markers(res, self.s, self.offsets)
        return out

    def report(
        self,
        measurements: np.typing.ArrayLike | Measurements,
        tensions: np.typing.ArrayLike,
    ) -> CalibrationReport:
        """Predict other configurations and score them against their measured markers.

        The prediction uses the calibration's gravity and (tilted) base pose: the measurements
        must be in the same frame as the calibration's (a ``Measurements``' own base pose is
        not used).

        Parameters
        ----------
        measurements : array_like, shape (n, M, 3), or Measurements
            Measured positions [m] of the same markers (a ``Measurements`` must have the same
            arc lengths and offsets as the calibration).
        tensions : array_like, shape (n, n_tendons)
            Their tensions [N].

        Returns
        -------
        CalibrationReport
        """
        pts, s, off, _, _ = _measured(measurements, None, None, self.robot.rod.length)
        if s is not None and not np.allclose(s, self.s):
            raise ValueError(f"the markers' arc lengths {s} differ from the calibration's {self.s}")
        if off is not None and not np.allclose(off, self.offsets):
            raise ValueError("the markers' offsets differ from the calibration's")
        _check_tensions(tensions, len(pts), self.robot.n_tendons)
        return marker_report(self.predict(tensions), pts, self.s)


def _markers(res: StaticsResult, s: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    pos, rot = sample_backbone(res, s)
    return pos + np.einsum("mij,mj->mi", rot, offsets)


def _solve(robot: Robot, tau: np.ndarray, cal: Calibration) -> StaticsResult:
    return solve_statics(
        robot,
        tensions=tau,
        gravity=cal.gravity,
        base_rotation=cal.base_rotation,
        base_position=cal.base_position,
        n_nodes=cal.n_nodes,
    )


def _check_tensions(tensions: np.typing.ArrayLike, n: int | None, nt: int) -> np.ndarray:
    tau = np.asarray(tensions, dtype=float)
    if tau.ndim != 2 or tau.shape[1] != nt or (n is not None and tau.shape[0] != n):
        want = f"({'n' if n is None else n}, {nt})"
        raise ValueError(
            f"tensions must have shape {want} (configurations, tendons), got {tau.shape}"
        )
    if not np.all(np.isfinite(tau)) or np.any(tau < 0.0):
        raise ValueError("tensions must be finite and >= 0 (N; tendons only pull)")
    return tau


def _measured(
    measurements: np.typing.ArrayLike | Measurements,
    s: np.typing.ArrayLike | None,
    offsets: np.typing.ArrayLike | None,
    length: float,
) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None, Any, Any]:
    """Points (n, M, 3), arc lengths, offsets and base pose from an array or a Measurements."""
    from contirob_gym.measurements import Measurements

    rb = pb = None
    if isinstance(measurements, Measurements):
        if s is not None or offsets is not None:
            raise ValueError("with a Measurements, s and offsets come from it: pass neither")
        if measurements.points is None:
            raise ValueError("the Measurements have no points to calibrate on")
        pts = np.asarray(measurements.points, dtype=float)
        s_arr = None if measurements.s is None else np.asarray(measurements.s, dtype=float)
        off = None if measurements.offsets is None else np.asarray(measurements.offsets, float)
        if off is not None and off.ndim != 2:
            raise ValueError("calibrate needs offsets of shape (M, 3), shared by the batch")
        if not math.isclose(float(measurements.length), length, rel_tol=1e-9):
            raise ValueError(
                f"the Measurements' length {measurements.length} m differs from the robot's "
                f"{length} m"
            )
        rb, pb = measurements.base_rotation, measurements.base_position
    else:
        pts = np.asarray(measurements, dtype=float)
        s_arr = None if s is None else np.asarray(s, dtype=float)
        off = None if offsets is None else np.asarray(offsets, dtype=float)
    if pts.ndim != 3 or pts.shape[-1] != 3:
        raise ValueError(f"measurements must have shape (n, M, 3), got {pts.shape}")
    if not np.any(np.isfinite(pts).all(-1)):
        raise ValueError("measurements have no finite point")
    return pts, s_arr, off, rb, pb


def calibrate(
    robot: Robot | RobotFactory,
    measurements: np.typing.ArrayLike | Measurements,
    tensions: np.typing.ArrayLike,
    *,
    params: Sequence[str] = ("stiffness", "efficiency"),
    s: np.typing.ArrayLike | None = None,
    offsets: np.typing.ArrayLike | None = None,
    gravity: np.typing.ArrayLike | None = (0.0, 0.0, -9.81),
    base_rotation: np.typing.ArrayLike | None = None,
    base_position: np.typing.ArrayLike | None = None,
    initial: Mapping[str, float] | None = None,
    bounds: Mapping[str, tuple[float, float]] | None = None,
    weights: np.typing.ArrayLike | None = None,
    n_nodes: int = 64,
    max_nfev: int | None = None,
    diff_step: float = 1e-4,
    ftol: float = 1e-8,
    xtol: float = 1e-8,
    tol: float = 1e-10,
) -> Calibration:
    """Fit effective physical parameters to measured shapes with known tendon tensions.

    Minimises the (weighted) squared distances between measured and predicted marker positions,
    ``p(s_j) + R(s_j) d_j`` of the solved backbone (:func:`sample_backbone`), over all
    configurations and markers, with ``scipy.optimize.least_squares`` (TRF within ``bounds``,
    2-point finite-difference Jacobian of relative step ``diff_step``). Every evaluation solves
    every configuration, warm-started from its previous solve (a cold solve if that fails).

    Parameters
    ----------
    robot : Robot or callable
        The nominal robot, to which the factors are applied by :func:`apply_factors`; or a
        factory ``robot(factors) -> Robot`` given the dict of ``"stiffness"``, ``"offset"`` and
        ``"density"`` factors (1 when not fitted) that builds the robot with them itself.
    measurements : array_like, shape (n, M, 3), or Measurements
        Measured marker (or centre-line point) positions [m] in the world frame of ``gravity``
        and the base pose; NaN rows are markers not seen. A
        :class:`~contirob_gym.measurements.Measurements` with batch shape ``(n,)`` supplies
        points, ``s``, offsets and the base pose (its other fields are not used).
    tensions : array_like, shape (n, n_tendons)
        Known (commanded) tensions [N] of each configuration.
    params : sequence of str
        The parameters to fit, any of :data:`PARAMETERS` (``"base_tilt"``: both tilts).
    s : array_like, shape (M,)
        The markers' arc lengths [m] in ``[0, L]`` (with an array of measurements).
    offsets : array_like, shape (M, 3), optional
        Body-frame marker offsets ``d_j`` [m]. Default 0 (points on the centre line).
    gravity : array_like, shape (3,) or None
        [m/s^2], world frame. Default ``(0, 0, -9.81)``; None: no gravity.
    base_rotation, base_position : array_like, optional
        The (nominal) base pose in the world frame; default identity and origin.
    initial : mapping, optional
        Starting values by name (default 1 for factors, 0 for tilts); unfitted parameters are
        held at them.
    bounds : mapping of str to (float, float), optional
        Bounds by name, overriding :data:`DEFAULT_BOUNDS`; factors' lower bounds must be > 0.
    weights : array_like, shape (M,) or (n, M), optional
        Weights of the markers' squared errors (>= 0). Default 1.
    n_nodes : int
        Integration steps of every solve.
    max_nfev : int, optional
        ``least_squares``' evaluation budget (default: ``100 * len(params)``).
    diff_step : float
        Relative finite-difference step (well above the solves' tolerance).
    ftol, xtol : float
        ``least_squares`` tolerances.
    tol : float
        Tolerance of every static solve.

    Returns
    -------
    Calibration

    Raises
    ------
    ValueError
        Unknown or repeated parameter names, bad bounds or initial values, mismatched shapes,
        negative tensions, arc lengths outside ``[0, L]``, positions or offsets far larger than
        the robot (a unit mix-up: everything is SI, metres).
    StaticsConvergenceError
        If a configuration cannot be solved, warm or cold.
    """
    t0 = time.perf_counter()
    names = _parameter_names(params)
    init = dict(DEFAULT_INITIAL)
    for k, v in (initial or {}).items():
        if k not in PARAMETERS:
            raise ValueError(f"unknown parameter {k!r} in initial; known: {', '.join(PARAMETERS)}")
        if not (isinstance(v, int | float | np.floating) and math.isfinite(v)):
            raise ValueError(f"initial[{k!r}] must be a finite number, got {v!r}")
        init[k] = float(v)
    bnd = dict(DEFAULT_BOUNDS)
    for k, b in (bounds or {}).items():
        if k not in PARAMETERS:
            raise ValueError(f"unknown parameter {k!r} in bounds; known: {', '.join(PARAMETERS)}")
        b_lo, b_hi = (float(x) for x in b)
        if not b_lo < b_hi:
            raise ValueError(f"bounds[{k!r}] must be (low, high) with low < high, got {b!r}")
        if k not in ("tilt_x", "tilt_y") and b_lo <= 0.0:
            raise ValueError(f"bounds[{k!r}]: a factor's lower bound must be > 0, got {b_lo!r}")
        bnd[k] = (b_lo, b_hi)
    for k in PARAMETERS:
        if k not in ("tilt_x", "tilt_y") and init[k] <= 0.0:
            raise ValueError(f"initial[{k!r}] must be > 0 (a factor), got {init[k]!r}")
        if k in names and not bnd[k][0] <= init[k] <= bnd[k][1]:
            raise ValueError(f"initial[{k!r}] = {init[k]!r} is outside its bounds {bnd[k]}")

    if {"stiffness", "density", "efficiency"} <= set(names):
        warnings.warn(
            "stiffness, density and efficiency together are not identifiable: scaling E, G, "
            "rho and the tensions by one factor leaves every static shape unchanged (only "
            "two of their ratios are fitted; the values depend on the start)",
            UserWarning,
            stacklevel=2,
        )
    build = _builder(robot)
    nominal = build({k: init[k] for k in ROBOT_FACTORS})
    length = float(nominal.rod.length)
    pts, s_arr, off, m_rb, m_pb = _measured(measurements, s, offsets, length)
    n, m = pts.shape[:2]
    if s_arr is None:
        raise ValueError("s (the markers' arc lengths, m) is required with an array of positions")
    if s_arr.shape != (m,):
        raise ValueError(f"s must have shape ({m},) for {m} markers, got {s_arr.shape}")
    if np.any(~np.isfinite(s_arr)) or np.any(s_arr < 0.0) or np.any(s_arr > length * (1 + 1e-9)):
        raise ValueError(
            f"s must lie in [0, L = {length} m], got {s_arr} (all lengths are SI: metres)"
        )
    s_arr = np.clip(s_arr, 0.0, length)
    off_arr = np.zeros((m, 3)) if off is None else off
    if off_arr.shape != (m, 3) or not np.all(np.isfinite(off_arr)):
        raise ValueError(f"offsets must be a finite array of shape ({m}, 3), got {off_arr.shape}")
    if np.any(np.linalg.norm(off_arr, axis=-1) > length):
        raise ValueError("marker offsets longer than the robot: all lengths are SI (m), in mm?")
    tau = _check_tensions(tensions, n, nominal.n_tendons)
    g = None if gravity is None else np.asarray(gravity, dtype=float)
    if g is not None and (g.shape != (3,) or not np.all(np.isfinite(g))):
        raise ValueError(f"gravity must be a finite 3-vector (m/s^2) or None, got {gravity!r}")
    rb0 = np.eye(3) if base_rotation is None else np.asarray(base_rotation, dtype=float)
    if base_rotation is None and m_rb is not None:
        rb0 = np.asarray(m_rb, dtype=float)
    pb0 = np.zeros(3) if base_position is None else np.asarray(base_position, dtype=float)
    if base_position is None and m_pb is not None:
        pb0 = np.asarray(m_pb, dtype=float)
    if rb0.shape != (3, 3) or pb0.shape != (3,):
        raise ValueError(
            f"base_rotation must be (3, 3) and base_position (3,), shared by all configurations, "
            f"got {rb0.shape} and {pb0.shape}"
        )
    seen = np.isfinite(pts).all(-1)
    reach = np.linalg.norm(np.where(seen[..., None], pts, 0.0) - pb0, axis=-1).max()
    if reach > 3.0 * length + np.linalg.norm(off_arr, axis=-1).max():
        raise ValueError(
            f"measured positions reach {reach:.4g} from the base, more than 3 L = {3 * length:.4g}"
            " m: all quantities are SI (metres), are the positions in mm?"
        )
    if weights is not None and np.shape(weights) not in ((m,), (n, m)):
        raise ValueError(f"weights must have shape ({m},) or ({n}, {m}), got {np.shape(weights)}")
    w = np.ones((n, m)) if weights is None else np.broadcast_to(np.asarray(weights, float), (n, m))
    if not np.all(np.isfinite(w)) or np.any(w < 0.0):
        raise ValueError("weights must be finite and >= 0")
    sqw = np.sqrt(np.where(seen, w, 0.0))
    target = np.where(seen[..., None], pts, 0.0)

    cache: list[StaticsResult | None] = [None] * n
    counter = {"solves": 0}

    def unpack(x: np.ndarray) -> dict[str, float]:
        vals = dict(init)
        vals.update({k: float(v) for k, v in zip(names, x, strict=True)})
        return vals

    def predict(vals: dict[str, float], warm: bool) -> np.ndarray:
        rbt = rb0 @ _rot_x(vals["tilt_x"]) @ _rot_y(vals["tilt_y"])
        rob = build({k: vals[k] for k in ROBOT_FACTORS})
        out = np.empty((n, m, 3))
        for i in range(n):
            kw: dict[str, Any] = dict(
                tensions=vals["efficiency"] * tau[i],
                gravity=g,
                base_rotation=rbt,
                base_position=pb0,
                n_nodes=n_nodes,
                tol=tol,
            )
            guess = cache[i] if warm else None
            counter["solves"] += 1
            try:
                res = solve_statics(rob, initial_guess=guess, **kw)
            except StaticsConvergenceError:
                if guess is None:
                    raise
                res = solve_statics(rob, **kw)
            cache[i] = res
            out[i] = _markers(res, s_arr, off_arr)
        return out

    def fun(x: np.ndarray) -> np.ndarray:
        pred = predict(unpack(x), warm=True)
        return ((pred - target) * sqw[..., None]).reshape(-1)

    x0 = np.array([init[k] for k in names])
    lo = np.array([bnd[k][0] for k in names])
    hi = np.array([bnd[k][1] for k in names])
    err0 = np.where(seen, np.linalg.norm(predict(init, warm=False) - pts, axis=-1), np.nan)
    sol = least_squares(
        fun,
        x0,
        bounds=(lo, hi),
        method="trf",
        diff_step=np.full(len(names), float(diff_step)),
        ftol=ftol,
        xtol=xtol,
        max_nfev=100 * len(names) if max_nfev is None else max_nfev,
    )
    vals = unpack(sol.x)
    err = np.where(seen, np.linalg.norm(predict(vals, warm=True) - pts, axis=-1), np.nan)
    return Calibration(
        names=names,
        values=vals,
        initial=dict(init),
        robot=build({k: vals[k] for k in ROBOT_FACTORS}),
        base_rotation=rb0 @ _rot_x(vals["tilt_x"]) @ _rot_y(vals["tilt_y"]),
        base_position=pb0.copy(),
        residuals=err,
        initial_residuals=err0,
        cost=float(sol.cost),
        nfev=int(sol.nfev),
        n_solves=counter["solves"],
        success=bool(sol.success),
        message=str(sol.message),
        wall_time=time.perf_counter() - t0,
        s=s_arr,
        offsets=off_arr,
        gravity=g,
        n_nodes=n_nodes,
    )


def _parameter_names(params: Sequence[str]) -> tuple[str, ...]:
    if isinstance(params, str):
        params = (params,)
    chosen: list[str] = []
    for p in params:
        if not isinstance(p, str):
            raise ValueError(f"parameter names must be strings, got {p!r}")
        expanded = ALIASES.get(p, (p,))
        for q in expanded:
            if q not in PARAMETERS:
                raise ValueError(
                    f"unknown parameter {p!r}; choose among {', '.join(PARAMETERS)} "
                    f"(or 'base_tilt' for both tilts)"
                )
            if q in chosen:
                raise ValueError(f"parameter {q!r} given twice")
            chosen.append(q)
    if not chosen:
        raise ValueError(f"params is empty: choose among {', '.join(PARAMETERS)}")
    return tuple(k for k in PARAMETERS if k in chosen)


def _builder(robot: Robot | RobotFactory) -> Callable[[dict[str, float]], Robot]:
    if isinstance(robot, Robot):
        nominal = robot

        def build(f: dict[str, float]) -> Robot:
            return apply_factors(nominal, **f)

        return build
    if callable(robot):
        factory = robot

        def build_factory(f: dict[str, float]) -> Robot:
            out = factory(dict(f))
            if not isinstance(out, Robot):
                raise ValueError(f"the robot factory must return a Robot, got {type(out).__name__}")
            return out

        return build_factory
    raise ValueError(f"robot must be a Robot or a factory of one, got {type(robot).__name__}")
