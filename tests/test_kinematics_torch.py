"""Torch twin of the backbone model: agreement with numba, gradients, errors, batching, training."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from contirob_gym import kinematics as kin
from contirob_gym import metrics
from contirob_gym.benchmark.problem import SearchSpace, ShapeFitProblem
from contirob_gym.kinematics import torch as kt

TWO_PI = 2.0 * math.pi
F64 = torch.float64
# absolute tolerances against numba: positions in units of L, rotations
TOL64 = 1e-12
TOL32 = 2e-5


@pytest.fixture(params=["tree", "sequential"])
def method(request, monkeypatch):
    """Force one composition path of the torch integrator (the default picks by batch size)."""
    limit = 10**12 if request.param == "tree" else 0
    monkeypatch.setattr(kt, "_TREE_MAX_FULL", limit)
    monkeypatch.setattr(kt, "_TREE_MAX_STRIDED", limit)
    return request.param


def random_coeffs(rng: np.random.Generator, shape: tuple[int, ...], K: int) -> np.ndarray:
    """Uniform in ``[-2 pi, 2 pi]``, plus the corners ``+-2 pi`` (largest rotations per segment)."""
    c = rng.uniform(-TWO_PI, TWO_PI, (*shape, 2, K))
    c.reshape(-1, 2, K)[:2] = TWO_PI * np.array([1.0, -1.0])[:, None, None]
    return c


def errors(c: np.ndarray, length: float, dtype: torch.dtype, n_segments: int = 48):
    """Max abs position (in L) and rotation errors of torch against numba forward kinematics."""
    ref = kin.forward_kinematics(c, length, n_segments)
    p, r = kt.forward_kinematics(torch.tensor(c, dtype=dtype), length, n_segments)
    p_err = np.abs(p.double().numpy() - ref.positions).max() / length
    r_err = np.abs(r.double().numpy() - ref.rotations).max()
    return p_err, r_err


def division_errors(c: np.ndarray, length: float, dtype: torch.dtype, n: int = 8, n_seg: int = 48):
    ref_p, ref_t = kin.division_poses(c, length, n, n_seg)
    p, t = kt.division_poses(torch.tensor(c, dtype=dtype), length, n, n_seg)
    p_err = np.abs(p.double().numpy() - ref_p).max() / length
    return p_err, np.abs(t.double().numpy() - ref_t).max()


def target(rng: np.random.Generator, K: int = 3, length: float = 1.0, shape=()):
    """Ideal points and TCP of a random reference shape (a reachable target)."""
    points, tcp = kin.division_poses(rng.uniform(-3.0, 3.0, (*shape, 2, K)), length)
    return points, tcp


# ---------------------------------------------------------------- agreement with numba


@pytest.mark.parametrize("K", [1, 3, 5])
@pytest.mark.parametrize("length", [0.2, 1.7])
def test_forward_float64_matches_numba(K, length, method):
    c = random_coeffs(np.random.default_rng(K), (32,), K)
    p_err, r_err = errors(c, length, F64)
    assert p_err <= TOL64 and r_err <= TOL64, (p_err, r_err)


@pytest.mark.parametrize("K", [1, 3, 5])
@pytest.mark.parametrize("length", [0.2, 1.7])
def test_division_poses_float64_matches_numba(K, length, method):
    c = random_coeffs(np.random.default_rng(10 + K), (32,), K)
    p_err, t_err = division_errors(c, length, F64)
    assert p_err <= TOL64 and t_err <= TOL64, (p_err, t_err)


@pytest.mark.parametrize(("n", "n_segments"), [(8, 20), (5, 48), (1, 7), (3, 1)])
def test_division_poses_rounds_segments_up_like_numba(n, n_segments, method):
    c = random_coeffs(np.random.default_rng(n), (6,), 3)
    p_err, t_err = division_errors(c, 1.3, F64, n, n_segments)
    assert p_err <= TOL64 and t_err <= TOL64


@settings(max_examples=25, deadline=None)
@given(
    K=st.sampled_from([1, 3, 5]),
    length=st.sampled_from([0.2, 1.7]),
    n_segments=st.sampled_from([1, 5, 48]),
    data=st.data(),
)
def test_forward_float64_matches_numba_property(K, length, n_segments, data):
    c = data.draw(
        arrays(np.float64, (3, 2, K), elements=st.floats(-TWO_PI, TWO_PI, allow_subnormal=False))
    )
    p_err, r_err = errors(c, length, F64, n_segments)
    assert p_err <= TOL64 and r_err <= TOL64
    p_err, t_err = division_errors(c, length, F64)
    assert p_err <= TOL64 and t_err <= TOL64


@pytest.mark.parametrize("K", [1, 3, 5])
@pytest.mark.parametrize("length", [0.2, 1.7])
def test_float32_matches_numba(K, length, method):
    c = random_coeffs(np.random.default_rng(20 + K), (32,), K)
    p_err, r_err = errors(c, length, torch.float32)
    assert p_err <= TOL32 and r_err <= TOL32, (p_err, r_err)
    p, r = kt.forward_kinematics(torch.tensor(c, dtype=torch.float32), length)
    assert p.dtype == r.dtype == torch.float32


def test_closed_form_branch_is_exercised():
    # theta^2 >= 0.36 on some segments: the closed forms of sin(t)/t etc. are used
    c = torch.full((2, 5), TWO_PI, dtype=F64)
    wx, wy, wz, *_ = kt._omega(c[None], 1.0, 48)
    assert (wx * wx + wy * wy + wz * wz).max() >= kt._SERIES_MAX
    assert max(errors(c.numpy(), 1.0, F64)) <= TOL64


def test_straight_and_circle_closed_forms():
    p, r = kt.forward_kinematics(torch.zeros(2, 3, dtype=F64), 2.0)
    s = torch.linspace(0.0, 2.0, 49, dtype=F64)
    torch.testing.assert_close(p, torch.stack([0 * s, 0 * s, s], -1), atol=1e-15, rtol=0)
    torch.testing.assert_close(r, torch.eye(3, dtype=F64).expand(49, 3, 3), atol=1e-15, rtol=0)
    k = 2.5
    p, _ = kt.forward_kinematics(torch.tensor([[k, 0.0], [0.0, 0.0]], dtype=F64))
    s = s / 2.0
    circle = torch.stack([0 * s, -(1 - torch.cos(k * s)) / k, torch.sin(k * s) / k], -1)
    torch.testing.assert_close(p, circle, atol=1e-9, rtol=0)


# ---------------------------------------------------------------- residuals and fitness


def test_fitness_matches_metrics():
    rng = np.random.default_rng(3)
    points, tcp = target(rng, length=0.7)
    c = random_coeffs(rng, (16,), 3)
    m1, m2 = metrics.evaluate_coefficients(c, points, tcp, 0.7)
    f = kt.fitness(torch.tensor(c), torch.tensor(points), torch.tensor(tcp), 0.7)
    np.testing.assert_allclose(f.numpy(), m1 + m2, rtol=1e-12, atol=0)


def test_residuals_match_problem_evaluate_batch():
    rng = np.random.default_rng(4)
    points, tcp = target(rng, length=1.4)
    space = SearchSpace(np.full(6, -TWO_PI), np.full(6, TWO_PI))
    problem = ShapeFitProblem(points, tcp, 1.4, space)
    x = space.uniform(rng, 12)
    ev = problem.evaluate_batch(x)
    r = kt.residuals(torch.tensor(x), points, tcp, 1.4, K=3)  # numpy targets are accepted
    assert r.shape == (12, 27)
    np.testing.assert_allclose(r.numpy(), ev.residuals, rtol=0, atol=1e-12)
    np.testing.assert_allclose((r * r).sum(-1).numpy(), ev.fitness, rtol=1e-12)


def test_residuals_broadcast_over_targets():
    rng = np.random.default_rng(5)
    points, tcp = target(rng, shape=(4,))  # four targets
    c = torch.tensor(random_coeffs(rng, (3, 1), 3))  # (3, 1, 2, 3) against (4, ...)
    r = kt.residuals(c, torch.tensor(points), torch.tensor(tcp))
    assert r.shape == (3, 4, 27)
    for i in range(3):
        for j in range(4):
            one = kt.residuals(c[i, 0], torch.tensor(points[j]), torch.tensor(tcp[j]))
            torch.testing.assert_close(r[i, j], one, atol=1e-14, rtol=0)
    # one target for a batch of coefficients
    assert kt.fitness(c[:, 0], torch.tensor(points[0]), torch.tensor(tcp[0])).shape == (3,)


# ---------------------------------------------------------------- gradients


def numba_fitness(c: np.ndarray, points, tcp, length) -> np.ndarray:
    m1, m2 = metrics.evaluate_coefficients(c, points, tcp, length)
    return m1 + m2


@pytest.mark.parametrize(("K", "length"), [(1, 0.2), (3, 1.0), (5, 1.7)])
def test_fitness_gradient_matches_central_differences_of_numba(K, length, method):
    rng = np.random.default_rng(30 + K)
    points, tcp = target(rng, K=3, length=length)
    c0 = rng.uniform(-TWO_PI, TWO_PI, (2, K))
    c = torch.tensor(c0, requires_grad=True)
    kt.fitness(c, torch.tensor(points), torch.tensor(tcp), length).backward()
    eps = 1e-5
    steps = eps * np.eye(2 * K).reshape(2 * K, 2, K)
    f_plus = numba_fitness(c0 + steps, points, tcp, length)
    f_minus = numba_fitness(c0 - steps, points, tcp, length)
    fd = ((f_plus - f_minus) / (2 * eps)).reshape(2, K)
    rel = np.abs(c.grad.numpy() - fd).max() / np.abs(fd).max()
    assert rel <= 1e-6, rel


@pytest.mark.parametrize("scale", [0.0, 1.0, TWO_PI])  # straight, series branch, closed forms
def test_gradcheck_residuals(scale, method):
    rng = np.random.default_rng(7)
    points, tcp = target(rng, K=2, length=0.8)
    c0 = scale * np.sign(rng.uniform(-1, 1, (2, 2, 2))) if scale else np.zeros((2, 2, 2))
    c = torch.tensor(c0, requires_grad=True)
    q, t = torch.tensor(points), torch.tensor(tcp)
    assert torch.autograd.gradcheck(lambda x: kt.residuals(x, q, t, 0.8, 16), (c,))


def test_gradcheck_forward_kinematics(method):
    c = torch.tensor(np.random.default_rng(8).uniform(-3, 3, (2, 2, 3)), requires_grad=True)
    assert torch.autograd.gradcheck(lambda x: kt.forward_kinematics(x, 1.2, 6), (c,))


def test_gradient_is_finite_at_zero_curvature():
    c = torch.zeros(2, 3, dtype=F64, requires_grad=True)
    p, r = kt.forward_kinematics(c)
    (p.sum() + r.sum()).backward()
    assert torch.isfinite(c.grad).all()


def test_jacrev_gives_the_gauss_newton_gradient():
    rng = np.random.default_rng(9)
    points, tcp = (torch.tensor(a) for a in target(rng))
    c = torch.tensor(rng.uniform(-2, 2, (2, 3)), requires_grad=True)
    jac = torch.func.jacrev(lambda x: kt.residuals(x, points, tcp))(c)  # (27, 2, 3)
    r = kt.residuals(c, points, tcp)
    kt.fitness(c, points, tcp).backward()
    torch.testing.assert_close(2 * torch.einsum("r,rak->ak", r.detach(), jac), c.grad)


# ---------------------------------------------------------------- batch shapes and layouts


@pytest.mark.parametrize("batch", [(), (4,), (2, 3)])
def test_batch_shapes(batch):
    rng = np.random.default_rng(11)
    c = torch.tensor(random_coeffs(rng, (6,), 3)[: math.prod(batch)].reshape(*batch, 2, 3))
    flat = c.reshape(-1, 2, 3)
    p, r = kt.forward_kinematics(c, 1.1)
    assert p.shape == (*batch, 49, 3) and r.shape == (*batch, 49, 3, 3)
    pts, tcp = kt.division_poses(c, 1.1)
    assert pts.shape == (*batch, 8, 3) and tcp.shape == (*batch, 3)
    p_ref, r_ref = kt.forward_kinematics(flat, 1.1)
    torch.testing.assert_close(p.reshape(-1, 49, 3), p_ref, atol=1e-14, rtol=0)
    torch.testing.assert_close(r.reshape(-1, 49, 3, 3), r_ref, atol=1e-14, rtol=0)
    # the flat layout (..., 2K) gives the same numbers
    p_flat, _ = kt.forward_kinematics(c.reshape(*batch, 6), 1.1)
    torch.testing.assert_close(p_flat, p, atol=0, rtol=0)
    points, ideal_tcp = target(rng)
    f = kt.fitness(c, points, ideal_tcp)
    assert f.shape == batch
    r27 = kt.residuals(c, points, ideal_tcp)
    assert r27.shape == (*batch, 27)


def test_flat_layout_needs_k_when_ambiguous():
    c = torch.tensor(np.random.default_rng(12).uniform(-1, 1, (2, 4)))
    # without K a (2, 4) tensor is one shape with K = 4; with K = 2 it is two shapes
    assert kt.division_poses(c)[0].shape == (8, 3)
    pts, _ = kt.division_poses(c, K=2)
    assert pts.shape == (2, 8, 3)
    ref, _ = kin.division_poses(c.numpy(), K=2)
    np.testing.assert_allclose(pts.numpy(), ref, atol=TOL64, rtol=0)


def test_empty_batch():
    p, r = kt.forward_kinematics(torch.zeros(0, 2, 3, dtype=F64))
    assert p.shape == (0, 49, 3) and r.shape == (0, 49, 3, 3)


def test_meta_device_never_reads_values():
    # meta tensors carry no data: any .item(), .cpu() or numpy round trip would fail
    c = torch.zeros(5, 2, 3, dtype=F64, device="meta")
    pts, tcp = kt.division_poses(c)
    assert pts.device.type == "meta" and pts.shape == (5, 8, 3) and tcp.shape == (5, 3)
    f = kt.fitness(c, torch.zeros(8, 3, device="meta"), torch.zeros(3, device="meta"))
    assert f.shape == (5,) and f.dtype == F64


def test_cache_built_in_inference_mode_is_usable_with_autograd():
    c = torch.ones(2, 4, dtype=F64)  # (n_segments=13, K=4) used nowhere else
    with torch.inference_mode():
        kt.forward_kinematics(c, 1.0, 13)
    c.requires_grad_(True)
    kt.forward_kinematics(c, 1.0, 13)[0].sum().backward()
    assert torch.isfinite(c.grad).all()


# ---------------------------------------------------------------- errors


@pytest.mark.parametrize(
    ("coeffs", "match"),
    [
        (torch.zeros((), dtype=F64), "coeffs"),
        (torch.zeros(5, dtype=F64), "coeffs"),
        (torch.zeros(3, 3, dtype=F64), "coeffs"),
        (torch.zeros(2, 0, dtype=F64), "coeffs"),
        (torch.zeros(2, 3, dtype=torch.int64), "coeffs.*float"),
        (torch.zeros(2, 3, dtype=torch.bool), "coeffs.*float"),
        (torch.zeros(2, 3, dtype=torch.float16), "coeffs.*float"),
        (torch.zeros(2, 3, dtype=torch.complex128), "coeffs.*float"),
    ],
)
def test_bad_coefficients(coeffs, match):
    with pytest.raises(ValueError, match=match):
        kt.forward_kinematics(coeffs)
    with pytest.raises(ValueError, match=match):
        kt.division_poses(coeffs)


def test_bad_arguments():
    c = torch.zeros(2, 3, dtype=F64)
    q, t = torch.zeros(8, 3, dtype=F64), torch.zeros(3, dtype=F64)
    with pytest.raises(TypeError, match="coeffs"):
        kt.forward_kinematics(np.zeros((2, 3)))
    with pytest.raises(ValueError, match=r"coeffs.*\(\.\.\., 2, 2\)"):
        kt.forward_kinematics(c, K=2)
    for length in (0.0, -1.0, math.nan, math.inf, "x"):
        with pytest.raises(ValueError, match="length"):
            kt.forward_kinematics(c, length)
        with pytest.raises(ValueError, match="length"):
            kt.fitness(c, q, t, length)
    for n_segments in (0, -3, 2.5, True):
        with pytest.raises(ValueError, match="n_segments"):
            kt.forward_kinematics(c, 1.0, n_segments)
        with pytest.raises(ValueError, match="n_segments"):
            kt.division_poses(c, 1.0, 8, n_segments)
    with pytest.raises(ValueError, match="n must"):
        kt.division_poses(c, 1.0, 0)
    with pytest.raises(ValueError, match="ideal_points"):
        kt.residuals(c, torch.zeros(7, 3), t)
    with pytest.raises(ValueError, match="ideal_tcp"):
        kt.fitness(c, q, torch.zeros(2))
    with pytest.raises(ValueError, match="broadcast"):
        kt.residuals(torch.zeros(4, 2, 3, dtype=F64), torch.zeros(3, 8, 3), t)
    with pytest.raises(ValueError, match="reduction"):
        kt.ShapeLoss(q, t, reduction="max")
    with pytest.raises(ValueError, match="ideal_points"):
        kt.ShapeLoss(torch.zeros(8, 2), t)
    with pytest.raises(ValueError, match="dtype"):
        kt.shapes_per_second(4, torch.int32)


# ---------------------------------------------------------------- ShapeLoss and the benchmark


def test_shape_loss_trains_with_adam():
    rng = np.random.default_rng(13)
    points, tcp = target(rng, length=0.9)
    loss_fn = kt.ShapeLoss(points, tcp, 0.9)
    assert loss_fn.ideal_points.dtype == F64 and "ideal_points" in loss_fn.state_dict()
    c = torch.zeros(2, 3, dtype=F64, requires_grad=True)
    opt = torch.optim.Adam([c], lr=0.05)
    losses = []
    for _ in range(15):
        opt.zero_grad()
        loss = loss_fn(c)
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert losses[-1] < 0.5 * losses[0]
    # float32 training: the buffers follow .float() and the loss follows the coefficients
    loss32 = loss_fn.float()
    assert loss32.ideal_points.dtype == torch.float32
    c32 = c.detach().float().requires_grad_(True)
    value = loss32(c32)
    value.backward()
    assert value.dtype == torch.float32 and abs(value.item() - losses[-1]) < 0.1 * losses[0]


def test_shape_loss_reductions_and_batched_targets():
    rng = np.random.default_rng(14)
    points, tcp = target(rng, shape=(3,))
    c = torch.tensor(rng.uniform(-1, 1, (3, 2, 3)))
    per_shape = kt.ShapeLoss(points, tcp, reduction="none")(c)
    assert per_shape.shape == (3,)
    torch.testing.assert_close(kt.ShapeLoss(points, tcp)(c), per_shape.mean())
    torch.testing.assert_close(kt.ShapeLoss(points, tcp, reduction="sum")(c), per_shape.sum())
    torch.testing.assert_close(per_shape, kt.fitness(c, points, tcp))


def test_shapes_per_second_restores_threads():
    before = torch.get_num_threads()
    rate = kt.shapes_per_second(batch=8, repeats=1)
    assert rate > 0 and math.isfinite(rate)
    assert kt.shapes_per_second(batch=8, dtype=torch.float32, repeats=1, threads=None) > 0
    assert torch.get_num_threads() == before
