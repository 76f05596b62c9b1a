"""Tracking board version 2: the filters' closed-form cases, the estimation floors (CRB) and the
board's check, and the CPU-time measurement of ``contirob bench track``."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from contirob_gym import datasets
from contirob_gym.datasets import FRAME_DT
from contirob_gym.kinematics import evaluate
from contirob_gym.tracking import SENSING, Sensing, make_tracker, score_frames, track
from contirob_gym.tracking._filter_kernels import ekf_predict, ekf_update
from contirob_gym.tracking.filters import IteratedEKF, _mode_density
from contirob_gym.tracking.floor import (
    constrained_crb,
    floor_records,
    frame_floor,
    posterior_crb,
)

RNG = np.random.SeedSequence([24, 2026])


def _rng(i: int) -> np.random.Generator:
    return np.random.default_rng(RNG.spawn(i + 1)[i])


def _static_set(c: np.ndarray, frames: int, length: float = 0.2) -> datasets.TrajectorySet:
    """A trajectory set whose every frame is the model's own shape of ``c`` (2, K), with that
    shape as every frame's reference optimum (fitness 0)."""
    base = datasets.synthetic_trajectories(1, frames, c.shape[-1], rng=_rng(0), length=length)
    points, tcp = _model_frame(c, length)
    n, t = 1, frames
    optimum = dataclasses.replace(
        base.optima[c.shape[-1]],
        fitness=np.zeros((n, t)), mse1=np.zeros((n, t)), mse2=np.zeros((n, t)),
        coeffs=np.broadcast_to(c, (n, t, *c.shape)).copy(),
    )  # fmt: skip
    return dataclasses.replace(
        base,
        division_points=np.broadcast_to(points, (n, t, 8, 3)).copy(),
        tcp=np.broadcast_to(tcp, (n, t, 3)).copy(),
        optima={c.shape[-1]: optimum},
    )  # fmt: skip


def _model_frame(c: np.ndarray, length: float) -> tuple[np.ndarray, np.ndarray]:
    """Division points (8, 3) and TCP (3,) of the model at ``c``: the residuals against the
    origin are the points scaled by ``1 / (L sqrt 8)`` (docs/design.md §5)."""
    ev = evaluate(c, np.zeros((8, 3)), np.zeros(3), length, K=c.shape[-1])
    points = np.asarray(ev.residuals)[:24].reshape(8, 3) * length * np.sqrt(8)
    return points, np.asarray(ev.residuals)[24:]


def test_ekf_on_a_constant_shape_converges_to_the_static_optimum() -> None:
    """Clean readings of a shape the model reaches exactly: the static optimum is the shape's
    own coefficients, and the filter's estimate converges to them."""
    c = np.array([[0.6, -0.2, 0.05], [-0.3, 0.1, 0.02]])
    traj = _static_set(c, 60)
    ekf = IteratedEKF(q=1.0, rho=0.5, floor=1e-4, noise=0.0)
    rec = track(ekf, traj, 3, "clean")
    assert rec.coeffs is not None
    np.testing.assert_allclose(rec.coeffs[-1], c, atol=1e-7)
    assert rec.mse1[-1] < 1e-14
    # and under noise the estimate of a constant shape averages the frames (its error falls
    # like sigma / sqrt(frames)): far better than each frame's own least-squares fit
    noisy = Sensing("noisy", noise=0.01)
    ekf = IteratedEKF(q=1e-3, rho=0.5, floor=1e-4)
    ekf.configure("one_segment", noisy)
    rec = track(ekf, traj, 3, noisy)
    per_frame = track(make_tracker("gauss-newton-warm", budget=35), traj, 3, noisy)
    late = np.sqrt(np.mean(rec.mse1[-20:]))
    assert late < 0.4 * np.sqrt(np.mean(per_frame.mse1))


def _textbook_kf(x, P, F, Q, H, R, z):
    """Predict and update of the covariance-form Kalman filter (Kalman 1960)."""
    x, P = F @ x, F @ P @ F.T + Q
    S = H @ P @ H.T + R
    gain = P @ H.T @ np.linalg.inv(S)
    x = x + gain @ (z - H @ x)
    P = (np.eye(len(x)) - gain @ H) @ P
    return x, P


def test_ekf_linear_gaussian_case_is_the_textbook_kalman_filter() -> None:
    """A linear measurement ``z = H c + e`` (whitened, ``R = I``): the filter's compiled
    predict/update (information form) equals the covariance-form Kalman filter, step by step."""
    rng = _rng(1)
    K = 3
    n = 2 * K
    ekf = IteratedEKF(q=5.0, rho=0.7, floor=1e-3, noise=0.01)
    ekf.reset(0.2, K)
    F, Q = ekf.F, ekf.Q
    H = rng.normal(size=(27, n))
    x = rng.normal(size=2 * n)
    P = np.eye(2 * n) * 0.1
    xk, Pk = x.copy(), P.copy()
    zero_info, zero_shift = np.zeros((n, n)), np.zeros(n)
    for _ in range(20):
        z = rng.normal(size=27)
        xk, Pk = _textbook_kf(xk, Pk, F, Q, np.hstack([H, np.zeros((27, n))]), np.eye(27), z)
        x_bar, info, info_x = ekf_predict(x, P, F, Q, zero_info, zero_shift)
        x, P = ekf_update(info, info_x, x_bar, H, H @ x_bar[:n] - z)  # r = H c - z
        np.testing.assert_allclose(x, xk, rtol=1e-8, atol=1e-10)
        np.testing.assert_allclose(P, Pk, rtol=1e-7, atol=1e-12)
    # a second iteration of a linear update changes nothing (Gauss-Newton is exact)
    x2, _ = ekf_update(info, info_x, x, H, H @ x[:n] - z)
    np.testing.assert_allclose(x2, x, rtol=1e-9, atol=1e-12)


def test_prior_pseudo_observation_is_a_kalman_update_with_the_prior() -> None:
    """The learned prior enters as ``c ~ N(mu, Sigma / strength)``: the same as a textbook
    update with the extra observation rows ``c = mu``."""
    rng = _rng(2)
    n = 4
    A = rng.normal(size=(n, n))
    sigma = A @ A.T + n * np.eye(n)
    mu = rng.normal(size=n)
    lam = 0.3 * np.linalg.inv(sigma)
    F = np.block([[np.eye(n), FRAME_DT * np.eye(n)], [np.zeros((n, n)), np.eye(n)]])
    Q = np.eye(2 * n) * 1e-3
    x, P = rng.normal(size=2 * n), np.eye(2 * n) * 0.05
    H = rng.normal(size=(27, n))
    z = rng.normal(size=27)
    x_bar, info, info_x = ekf_predict(x, P, F, Q, lam, lam @ mu)
    got, _ = ekf_update(info, info_x, x_bar, H, H @ x_bar[:n] - z)
    Hs = np.hstack([np.vstack([H, np.eye(n)]), np.zeros((27 + n, n))])
    R = np.block([[np.eye(27), np.zeros((27, n))], [np.zeros((n, 27)), sigma / 0.3]])
    want, _ = _textbook_kf(x, P, F, Q, Hs, R, np.r_[z, mu])
    np.testing.assert_allclose(got, want, rtol=1e-8, atol=1e-10)


def test_crb_of_a_known_fisher_information() -> None:
    """``F^-1`` unconstrained; with an exact row on coordinate 0 (a constraint), that
    coordinate's variance is 0 and the others keep theirs (Stoica and Ng's formula)."""
    fisher = np.diag([4.0, 2.0, 0.5])
    np.testing.assert_allclose(constrained_crb(fisher), np.diag([0.25, 0.5, 2.0]))
    np.testing.assert_allclose(
        constrained_crb(fisher, np.array([[3.0, 0.0, 0.0]])), np.diag([0.0, 0.5, 2.0]), atol=1e-15
    )
    assert np.all(np.isinf(constrained_crb(np.diag([1.0, 0.0]))))  # an unidentified direction
    assert np.all(constrained_crb(fisher, np.eye(3)) == 0)  # every coordinate fixed


def test_frame_floor_is_attained_by_least_squares_on_a_linear_model() -> None:
    """A linear residual model ``r(c) = r* + J (c - c*)``: the constrained least-squares
    estimator (TCP rows exact) is efficient, so its Monte-Carlo mean MSE1 matches the floor."""
    rng = _rng(3)
    n, sigma = 6, 0.01
    jac = rng.normal(0.0, 0.3, (27, n))
    res = np.r_[rng.normal(0.0, 1e-4, 24), np.zeros(3)]
    noisy = Sensing("noisy", noise=sigma)
    mse1_floor, mse2_floor = frame_floor(jac, res, noisy, "crb")
    jp, jt = jac[:24], jac[24:]
    _, _, vt = np.linalg.svd(jt)
    U = vt[3:].T  # the null space of the exact TCP rows
    draws = 4000
    e = rng.normal(0.0, sigma / np.sqrt(8), (draws, 24))  # a point row's noise
    # min |jp d - e|^2 over d = U a: the estimate's error d (the truth at d = 0)
    a = np.linalg.lstsq(jp @ U, e.T, rcond=None)[0]
    d = (U @ a).T
    mse1 = np.sum((res[:24] + d @ jp.T) ** 2, axis=1)
    assert np.mean(mse1) == pytest.approx(mse1_floor, rel=0.05)
    assert mse2_floor == pytest.approx(0.0, abs=1e-20)
    # without model error a Bayesian bound with a prior lies below the CRB; the model error
    # (as noise) raises it; the clean floor is the optimum itself
    exact = np.zeros(27)
    prior = np.eye(n) * 1e2
    assert (
        frame_floor(jac, exact, noisy, "bcrb", prior)[0] < frame_floor(jac, exact, noisy, "crb")[0]
    )
    assert (
        frame_floor(jac, res, noisy, "bcrb", prior)[0]
        > frame_floor(jac, exact, noisy, "bcrb", prior)[0]
    )
    clean = frame_floor(jac, res, SENSING["clean"], "crb")
    assert clean[0] == pytest.approx(np.sum(res[:24] ** 2), rel=1e-12)


def test_posterior_crb_of_a_linear_gaussian_system_is_the_kalman_covariance() -> None:
    """For a linear-Gaussian state-space model the posterior CRB is the Kalman filter's
    covariance (Tichavsky et al. 1998), whatever the measurements."""
    rng = _rng(4)
    K, T = 2, 30
    n = 2 * K
    qd = _mode_density(3.0, 0.6, K)
    eye = np.eye(n)
    F = np.block([[eye, FRAME_DT * eye], [np.zeros((n, n)), eye]])
    Q = np.block([[np.diag(qd * FRAME_DT**3 / 3), np.diag(qd * FRAME_DT**2 / 2)],
                  [np.diag(qd * FRAME_DT**2 / 2), np.diag(qd * FRAME_DT)]])  # fmt: skip
    P0 = np.eye(2 * n) * 0.2
    jac = rng.normal(size=(T, 27, n))
    w = np.abs(rng.normal(size=(T, 27))) + 0.5
    got = posterior_crb(jac, w, F, Q, P0, np.zeros((n, n)))
    P = P0
    for k in range(T):
        H = np.hstack([jac[k] * w[k][:, None], np.zeros((27, n))])
        if k > 0:
            P = F @ P @ F.T + Q
        P = P - P @ H.T @ np.linalg.solve(H @ P @ H.T + np.eye(27), H @ P)
        np.testing.assert_allclose(got[k], P[:n, :n], rtol=1e-6, atol=1e-14)


def test_floors_on_the_dataset_are_ordered() -> None:
    """On real frames: the clean floor is the reference optimum (every coefficient fixed by
    exact readings), the noisy CRB lies above it, the Bayesian bound below the CRB."""
    traj = datasets.load_trajectories("v1", "test", "one_segment")
    from contirob_gym.tracking.filters import _first_trajectories

    one = _first_trajectories(traj, 1)
    opt = one.optimum(3)
    clean, _ = floor_records(one, 3, SENSING["clean"], "crb")
    np.testing.assert_allclose(clean, opt.mse1, rtol=1e-9)
    crb, _ = floor_records(one, 3, SENSING["noisy"], "crb")
    bcrb, _ = floor_records(one, 3, SENSING["noisy"], "bcrb")
    assert np.all(crb > opt.mse1) and np.all(bcrb < crb)
    with pytest.raises(ValueError, match=r"needs the filters' tuned values"):
        floor_records(one, 3, SENSING["noisy"], "pcrb")
    with pytest.raises(ValueError, match="unknown bound"):
        floor_records(one, 3, SENSING["noisy"], "nope")


@pytest.mark.slow
def test_board_v2_check_on_a_tiny_slice(tmp_path) -> None:
    """A version-2 config on one robot and one variant: run, --check passes, an edited page
    fails it; floors are listed above the ranked trackers, with CPU columns."""
    from contirob_gym.tracking.board import main

    config = tmp_path / "v2-tiny.yaml"
    tuned = "{one_segment: {sparse: {q: 1.0, rho: 1.0, floor: 1.0e-4, strength: 0.01}}}"
    config.write_text(
        "version: 2\ndataset: v1\nsplit: val\nrobots: {one_segment: 3}\nsensing: [sparse]\n"
        "trackers:\n  - {name: straight}\n"
        f"  - {{name: ekf, iterations: 1, prior: v1, tuned: {tuned}}}\n"
        "  - {name: floor, bound: crb}\n  - {name: floor, bound: bcrb}\n"
        f"  - {{name: floor, bound: pcrb, tuned: {tuned}}}\n"
        "raw: raw.csv.gz\npage: page.md\n"
    )
    args = [str(config), "--root", str(tmp_path), "--no-progress"]
    assert main(args) == 0
    page = (tmp_path / "page.md").read_text()
    assert "# Tracking leaderboard, version 2" in page and "CPU us" in page
    lines = [ln for ln in page.splitlines() if ln.startswith("| ")]
    assert [ln.split("|")[1].strip() for ln in lines[1:]] == ["-", "-", "-", "1", "2"]
    assert "`floor(pcrb)`" in page and "`ekf(iterations=1, prior)`" in page
    assert main([*args, "--check"]) == 0
    (tmp_path / "page.md").write_text(page.replace("| 1 |", "| 7 |"))
    assert main([*args, "--check"]) == 1
    bad = tmp_path / "bad.yaml"
    bad.write_text(config.read_text().replace("bound: crb", "bound: nope"))
    assert main([str(bad)]) == 2
    v1 = tmp_path / "v1-floor.yaml"
    v1.write_text(config.read_text().replace("version: 2\n", ""))
    assert main([str(v1)]) == 2  # floors are a version-2 entry


@pytest.mark.slow
def test_bench_track_prints_cpu_time_per_update(capsys) -> None:
    """``contirob bench track`` reports CPU time per update (printed, not asserted on)."""
    from contirob_gym.tracking.bench import main

    assert main(["--robot", "one_segment", "--trajectories", "1", "--filters"]) == 0
    out = capsys.readouterr().out
    assert "CPU time per update (time.process_time)" in out
    assert "ekf(iterations=1, prior) noisy" in out and "fixed-lag(" in out
    from contirob_gym.tracking.bench import HEADER

    start = HEADER.index(" CPU us")
    lines = out.splitlines()[2:]
    assert len(lines) == 2 + 3 * 2  # warm LM at two budgets; three filters under two variants
    for line in lines:
        assert float(line[start:].split()[0]) > 0
    rec = track(make_tracker("straight"), _static_set(np.zeros((2, 3)), 5), 3)
    assert rec.cpu is not None and np.all(rec.cpu >= 0)
    assert np.isfinite(score_frames(rec, 0.2).cpu_mean_us)
