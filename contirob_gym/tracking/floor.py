r"""The estimation floor of a sensing variant: Cramer-Rao bounds of the RMS backbone error.

Every frame of a trajectory has a *truth*: the noise-free physics shape, whose best model fit at
``K`` is the frame's reference optimum ``c*`` (docs/design.md §3). An estimate ``c_hat`` of a
reading has the true shape deviation (docs/design.md §2, ``J_p`` the 24 point rows of the
residual Jacobian at ``c*``, which carry the ``1 / (L sqrt 8)`` of the residual)

.. math::

    \mathrm{MSE1}(\hat c) \approx \mathrm{MSE1}(c^*) + 2 r_p^{*T} J_p (\hat c - c^*)
        + (\hat c - c^*)^T J_p^T J_p (\hat c - c^*),

so for an estimator unbiased for ``c*`` its expectation is ``MSE1(c*) + tr(J_p C J_p^T)`` with
``C`` its error covariance, and the Cramer-Rao bound ``C >= F^-1`` gives the *floor*

.. math::

    \mathrm{MSE1}_{\text{floor}} = \mathrm{MSE1}(c^*) + \operatorname{tr}(J_p F^{-1} J_p^T),
    \qquad \mathrm{MSE2}_{\text{floor}} = \mathrm{MSE2}(c^*) + \operatorname{tr}(J_t
    F^{-1} J_t^T),

and the floor's RMS backbone error ``L sqrt(MSE1_floor)``. Two bounds are computed per frame
(:data:`BOUNDS`):

``crb``
    The Fisher information of the stated noise alone. The readings are ``q_i = p(s_i) + e_i``,
    ``e_i ~ N(0, (sigma L)^2 I)`` on the sensed points (``sigma`` the variant's noise), so the
    residual rows ``(p(s_i) - q_i) / (L sqrt 8)`` have the standard deviation ``sigma / sqrt 8``
    and ``F = (8 / sigma^2) J_s^T J_s`` (``J_s`` the sensed point rows). The TCP vector is exact
    in every variant, and so are the points when ``sigma = 0``: exact rows are constraints
    ``h(c) = h(c*)``, and the bound is the constrained CRB (Stoica and Ng, IEEE Trans. Signal
    Process. 46(7), 1998): ``C = U (U^T F U)^-1 U^T`` with ``U`` an orthonormal basis of the
    null space of the exact rows' Jacobian (rank by SVD, relative tolerance :data:`RANK_TOL`).
    With every coefficient fixed by exact rows (``U`` empty: clean sensing) the floor is the
    reference optimum itself; a direction neither fixed nor informed (``U^T F U`` singular) has
    an unbounded variance, and the floor is ``inf``.
``bcrb``
    The Bayesian (Van Trees) bound ``C >= (F + Sigma_0^-1)^-1`` with the learned prior
    ``N(mu, Sigma_0)`` of the robot's ``train`` optima (:func:`contirob_gym.priors.learn_prior`),
    the TCP rows exact constraints as for ``crb``, and, in ``F``, the model's own error as
    noise: the physics shape is not in the model, and an estimator cannot tell the part of a
    reading the model cannot reach from noise, so a sensed point row's variance is the stated
    noise's plus the frame's optimum's mean squared point residual, ``sigma^2 / 8 + MSE1(c*) /
    24``. No point row is exact, so with the prior the bound is finite on every variant,
    under-determined sparse sensing included (the prior fixes what the readings do not). The
    Fisher information is taken at the truth rather than averaged over the prior (Van Trees'
    expectation), as for ``crb``. The bound holds for any estimator, biased (regularised)
    ones included, while ``crb`` bounds unbiased ones: a regularised tracker can beat ``crb``
    on noisy sensing, not ``bcrb`` (as far as the prior describes the shapes).

A floor's ``mean fitness`` is a bound on a tracker's mean fitness (both are means of the
expected per-frame ``MSE1 + MSE2``). Its RMS columns are ``L sqrt(MSE1_floor)`` per frame: the
root of an expected square, which by Jensen's inequality is at least the expected RMS of an
estimator at the bound, so a tracker's mean RMS may sit slightly below a floor's while its mean
fitness does not.

``pcrb``
    The posterior CRB of a causal estimator of the whole trajectory (Tichavsky, Muravchik and
    Nehorai, IEEE Trans. Signal Process. 46(5), 1998) under the temporal filters' own model
    (:mod:`contirob_gym.tracking.filters`): the state ``x = (c, c_dot)`` moves by the tuned
    constant-velocity process ``x_{k+1} = F x_k + w_k``, ``w_k ~ N(0, Q)``, the learned prior
    is the pseudo-observation ``c_k ~ N(mu, Sigma_0 / strength)`` of every frame, and the rows
    have the variances of ``bcrb`` (the stated noise plus the frame's model error on a sensed
    point row; on a TCP row the model error ``MSE2(c*) / 3``, at least :data:`TCP_STD_MIN`
    squared, a numerical stand-in for an exact row). With ``H_k`` the whitened Jacobian at the
    truth, the information recursion is

    .. math::

        J_0 = P_0^{-1} + H_0^T H_0 + \Lambda, \qquad
        J_k = (Q + F J_{k-1}^{-1} F^T)^{-1} + H_k^T H_k + \Lambda,

    ``Lambda = strength Sigma_0^-1`` on the coefficient block, ``P_0 = diag(Sigma_0, RATE_STD0^2
    I)``, and ``C_k`` the coefficient block of ``J_k^-1``. It is the floor of any causal
    estimator *if the shapes moved as the filters assume*; the closed-loop trajectories
    follow their controller, not that model, so it measures how far a filter is from the best
    use of its own model rather than a hard limit.

``crb`` and ``bcrb`` are per-frame bounds: of an estimator that sees one frame. A temporal
filter also uses the trajectory's smoothness (a process model is a prior over the trajectory),
so it can go below a per-frame floor; ``bcrb`` includes the only prior every estimator here may
learn (the train optima), not a motion model; ``pcrb`` includes the filters' motion model.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING

import numpy as np

from contirob_gym.kinematics import N_DIVISIONS, evaluate

if TYPE_CHECKING:
    from contirob_gym.datasets import TrajectorySet
    from contirob_gym.tracking.run import Sensing

__all__ = [
    "BOUNDS",
    "RANK_TOL",
    "constrained_crb",
    "floor_records",
    "frame_floor",
    "posterior_crb",
]

#: The bounds computed (module docstring).
BOUNDS = ("crb", "bcrb", "pcrb")
#: Relative singular-value tolerance of the exact rows' rank.
RANK_TOL = 1e-9
#: Smallest TCP-row standard deviation of ``pcrb`` (an exact row's numerical stand-in).
TCP_STD_MIN = 1e-6


def constrained_crb(
    fisher: np.ndarray, exact: np.ndarray | None = None, rank_tol: float = RANK_TOL
) -> np.ndarray:
    """The (constrained) Cramer-Rao bound of a parameter vector.

    Parameters
    ----------
    fisher : ndarray, shape (n, n)
        Fisher information ``F`` of the noisy rows (and any prior information).
    exact : ndarray, shape (m, n), optional
        Jacobian of the exact (noise-free) rows: constraints ``h(c) = h(c*)``.
    rank_tol : float
        Singular values of ``exact`` below ``rank_tol`` times its largest count as zero.

    Returns
    -------
    ndarray, shape (n, n)
        ``U (U^T F U)^-1 U^T`` (``U`` the null space of ``exact``; ``F^-1`` without
        constraints); ``inf`` everywhere if ``U^T F U`` is singular (an unidentified direction).
    """
    n = fisher.shape[0]
    if exact is None or exact.size == 0:
        basis = np.eye(n)
    else:
        _, sv, vt = np.linalg.svd(exact)
        rank = int(np.sum(sv > rank_tol * sv[0])) if sv.size and sv[0] > 0 else 0
        basis = vt[rank:].T
    if basis.shape[1] == 0:
        return np.zeros((n, n))
    reduced = basis.T @ fisher @ basis
    w = np.linalg.eigvalsh(reduced)
    if w[0] <= 1e-12 * max(w[-1], 1e-300):
        return np.full((n, n), np.inf)
    return basis @ np.linalg.solve(reduced, basis.T)


def frame_floor(
    jacobian: np.ndarray,
    residual: np.ndarray,
    sensing: Sensing,
    bound: str,
    prior_precision: np.ndarray | None = None,
) -> tuple[float, float]:
    """``(MSE1_floor, MSE2_floor)`` of one frame (module docstring).

    Parameters
    ----------
    jacobian : ndarray, shape (27, 2K)
        Residual Jacobian at the truth ``c*`` (all eight points, docs/design.md §5).
    residual : ndarray, shape (27,)
        Residuals of ``c*`` against the noise-free frame.
    sensing : Sensing
        The variant (its sensed points and noise ``sigma``).
    bound : str
        ``"crb"`` or ``"bcrb"``.
    prior_precision : ndarray, shape (2K, 2K)
        ``Sigma_0^-1`` of the learned prior (``bcrb`` only).
    """
    if bound not in ("crb", "bcrb"):
        raise ValueError(f"frame_floor computes 'crb' or 'bcrb', not {bound!r}")
    mask = sensing.mask_array()
    sensed = np.ones(N_DIVISIONS, dtype=bool) if mask is None else mask
    point_rows = np.repeat(sensed, 3)
    j_points, j_tcp = jacobian[: 3 * N_DIVISIONS], jacobian[3 * N_DIVISIONS :]
    mse1_opt = float(np.sum(residual[: 3 * N_DIVISIONS] ** 2))
    mse2_opt = float(np.sum(residual[3 * N_DIVISIONS :] ** 2))
    sigma2 = float(sensing.noise) ** 2 / N_DIVISIONS  # a point row's variance
    js = j_points[point_rows]
    if bound == "crb":
        if sigma2 > 0:
            cov = constrained_crb(js.T @ js / sigma2, j_tcp)
        else:
            cov = constrained_crb(np.zeros((js.shape[1],) * 2), np.vstack([js, j_tcp]))
    else:
        if prior_precision is None:
            raise ValueError("bound 'bcrb' needs the prior's precision")
        var_p = sigma2 + mse1_opt / (3 * N_DIVISIONS)
        cov = constrained_crb(js.T @ js / var_p + prior_precision, j_tcp)
    if not np.all(np.isfinite(cov)):
        return np.inf, np.inf
    return (
        mse1_opt + float(np.sum((j_points @ cov) * j_points)),
        mse2_opt + float(np.sum((j_tcp @ cov) * j_tcp)),
    )


def posterior_crb(
    jacobian: np.ndarray,
    weights: np.ndarray,
    F: np.ndarray,
    Q: np.ndarray,
    P0: np.ndarray,
    prior_info: np.ndarray,
) -> np.ndarray:
    """The recursive posterior CRB of the coefficients along one trajectory (``pcrb``).

    Parameters
    ----------
    jacobian : ndarray, shape (T, 27, n)
        Residual Jacobians at the truth, unwhitened.
    weights : ndarray, shape (T, 27)
        Row weights ``1 / std`` of each frame (zero on unsensed rows).
    F, Q, P0 : ndarray, shape (2n, 2n)
        Transition, process covariance and initial covariance of ``x = (c, c_dot)``.
    prior_info : ndarray, shape (n, n)
        ``Lambda`` of the per-frame prior pseudo-observation (zeros: none).

    Returns
    -------
    ndarray, shape (T, n, n)
        ``C_k``: the coefficient block of ``J_k^-1``.
    """
    t, _, n = jacobian.shape
    out = np.zeros((t, n, n))
    info = np.linalg.inv(P0)
    for k in range(t):
        if k > 0:
            pred = Q + F @ np.linalg.inv(info) @ F.T
            info = np.linalg.inv(0.5 * (pred + pred.T))
        h = jacobian[k] * weights[k][:, None]
        info = info.copy()
        info[:n, :n] += h.T @ h + prior_info
        out[k] = np.linalg.inv(info)[:n, :n]
    return out


def floor_records(
    trajectories: TrajectorySet,
    K: int,
    sensing: Sensing,
    bound: str,
    dataset: str = "v1",
    values: Mapping[str, float] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame floors ``(MSE1, MSE2)`` of every frame of ``trajectories``, each (n, T).

    The truth is each frame's reference optimum at ``K``; ``bcrb`` and ``pcrb`` use the prior
    of the robot's ``train`` optima of ``dataset``; ``pcrb`` the filters' model with
    ``values`` (``q``, ``rho``, ``floor``, ``strength``: the tuned values of the robot and
    variant).
    """
    if bound not in BOUNDS:
        raise ValueError(f"unknown bound {bound!r}; valid: {list(BOUNDS)}")
    if bound == "pcrb" and not values:
        raise ValueError("bound 'pcrb' needs the filters' tuned values (q, rho, floor)")
    coeffs = np.asarray(trajectories.optimum(K).coeffs)  # (n, T, 2, K)
    ev = evaluate(
        coeffs, trajectories.division_points, trajectories.tcp, trajectories.length, K=K,
        jacobian=True,
    )  # fmt: skip
    precision = None
    if bound in ("bcrb", "pcrb"):
        from contirob_gym.priors import learn_prior

        prior = learn_prior(dataset, trajectories.robot, K, "train")
        precision = np.linalg.inv(prior.covariance)
        precision = 0.5 * (precision + precision.T)
    res = np.asarray(ev.residuals).reshape(-1, 3 * N_DIVISIONS + 3)
    jac = np.asarray(ev.jacobian).reshape(res.shape[0], res.shape[1], -1)
    shape = coeffs.shape[:2]
    if bound == "pcrb":
        assert values is not None and precision is not None
        std = np.sqrt(np.concatenate([
            np.repeat(float(sensing.noise) ** 2 / N_DIVISIONS
                      + np.sum(res[:, : 3 * N_DIVISIONS] ** 2, axis=1, keepdims=True)
                      / (3 * N_DIVISIONS), 3 * N_DIVISIONS, axis=1),
            np.repeat(np.maximum(np.sum(res[:, 3 * N_DIVISIONS :] ** 2, axis=1, keepdims=True)
                                 / 3, TCP_STD_MIN**2), 3, axis=1),
        ], axis=1))  # fmt: skip
        cov = _pcrb(
            jac.reshape(*shape, *jac.shape[1:]), (1.0 / std).reshape(*shape, -1), sensing, K,
            values, precision,
        )  # fmt: skip
        cov = cov.reshape(-1, 2 * K, 2 * K)
        j_points, j_tcp = jac[:, : 3 * N_DIVISIONS], jac[:, 3 * N_DIVISIONS :]
        mse1 = np.sum(res[:, : 3 * N_DIVISIONS] ** 2, axis=1) + np.einsum(
            "frc,fcd,frd->f", j_points, cov, j_points
        )
        mse2 = np.sum(res[:, 3 * N_DIVISIONS :] ** 2, axis=1) + np.einsum(
            "frc,fcd,frd->f", j_tcp, cov, j_tcp
        )
        return mse1.reshape(shape), mse2.reshape(shape)
    out = np.array(
        [frame_floor(jac[i], res[i], sensing, bound, precision) for i in range(len(res))]
    )
    return out[:, 0].reshape(shape), out[:, 1].reshape(shape)


def _pcrb(
    jac: np.ndarray,
    weights: np.ndarray,
    sensing: Sensing,
    K: int,
    values: Mapping[str, float],
    precision: np.ndarray,
) -> np.ndarray:
    """``C_k`` (n_traj, T, 2K, 2K) of :func:`posterior_crb` under the filters' process model,
    ``weights`` (n_traj, T, 27) before the unsensed rows are zeroed."""
    from contirob_gym.datasets import FRAME_DT
    from contirob_gym.tracking.filters import RATE_STD0, _mode_density

    n = 2 * K
    mask = sensing.mask_array()
    sensed = np.ones(N_DIVISIONS, dtype=bool) if mask is None else mask
    weights = weights * np.concatenate([np.repeat(sensed, 3), np.ones(3, dtype=bool)])
    qd = _mode_density(float(values["q"]), float(values["rho"]), K)
    dt = FRAME_DT
    eye = np.eye(n)
    F = np.block([[eye, dt * eye], [np.zeros((n, n)), eye]])
    Q = np.block(
        [[np.diag(qd * dt**3 / 3), np.diag(qd * dt**2 / 2)],
         [np.diag(qd * dt**2 / 2), np.diag(qd * dt)]]
    )  # fmt: skip
    P0 = np.zeros((2 * n, 2 * n))
    P0[:n, :n] = np.linalg.inv(precision)
    P0[n:, n:] = RATE_STD0**2 * eye
    lam = float(values.get("strength", 0.0)) * precision
    return np.stack([posterior_crb(j, w, F, Q, P0, lam) for j, w in zip(jac, weights, strict=True)])
