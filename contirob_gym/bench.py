"""``contirob bench kinematics``: speed and accuracy of the backbone model.

Prints, on one core of this machine:

- shapes per second for batches of 1024 and microseconds per call for one shape per call;
- the accuracy at the default resolution against a converged reference (the same integrator at
  32x the segments, itself checked against an adaptive Dormand-Prince integration in the tests),
  over random K = 3 coefficient vectors with all ``|c| <= 2 pi`` and the corners of that box;
- the speed ratio against a pure-Python port of the source paper's Grasshopper script
  (:func:`paper_script_port`, 101 points), timed in the same process;
- Jacobian throughput at K = 3 and K = 5 (:func:`jacobian_figures`): Jacobians per second of the
  full 27-residual Jacobian by ``evaluate(..., jacobian=True)`` (one compiled pass that also forms
  the residuals) and by ``division_poses_jacobian`` (every node's derivatives), and the ratios
  Jacobian time / forward time (``evaluate`` without the Jacobian; ``division_poses``) on the same
  batch, best of ``--repeat`` interleaved timings, rounded up beside the frozen ``JACOBIAN_COST``;
  the compiled kernels alone, without any Python or numpy around them (the residual Jacobian
  pass against the forward integration of the same nodes: the like-for-like cost of the
  arithmetic); and forward finite differences (2K + 1 forward evaluations, timed as one stacked
  ``evaluate`` call);
- with ``--protocol3``, the protocol-3 Jacobian
  (:func:`~contirob_gym.kinematics.evaluate_tangent`, the kernel of
  :mod:`contirob_gym.kinematics._tangent`) against the same ``evaluate``, beside the frozen
  protocol-3 cost ``JACOBIAN_COST_BY_K`` (:mod:`contirob_gym.protocols.protocol3.costs`), and its
  largest difference from the published analytic Jacobian;
- the torch twin's batched ``division_poses`` in float64 and float32 on one thread beside the
  numba kernel, and where its time goes (:func:`torch_figures`).

Targets (issue 2): >= 200,000 shapes/s in batches, <= 20 us for one shape, >= 500x the port;
Jacobian <= 3x forward.
"""

from __future__ import annotations

import argparse
import math
import os
import time
import timeit
from collections.abc import Callable

import numpy as np

from contirob_gym._cli_text import doc_summary
from contirob_gym.kinematics import (
    DEFAULT_SEGMENTS,
    JACOBIAN_COST,
    bare_kernels,
    division_poses,
    division_poses_jacobian,
    evaluate,
    evaluate_tangent,
    forward_kinematics,
)
from contirob_gym.protocols.protocol3.costs import JACOBIAN_COST_BY_K

#: Target of the Jacobian: at most this many forward evaluations' time.
JACOBIAN_TARGET = 3.0


def paper_script_port(coeffs: list[float], length: float = 1.0, n_points: int = 101) -> list:
    """Pure-Python transcription of the source paper's Grasshopper script (the legacy model).

    A line-by-line port with lists and :mod:`math` only, as a Grasshopper Python component runs
    it: for each of ``n_points`` arc lengths it evaluates the Chebyshev curvature, multiplies the
    running rotation by ``Rx(u_x ds) Ry(u_y ds)``, and rotates the point ``(0, 0, s)``. It is the
    reference that :func:`contirob_gym.kinematics.legacy_grasshopper_points` reproduces.

    Parameters
    ----------
    coeffs : list of float, length 2K
        Flat coefficients ``(c_x0..c_x{K-1}, c_y0..c_y{K-1})``.
    length : float
        Backbone length.
    n_points : int
        Number of points including the base.

    Returns
    -------
    list of [x, y, z]
        ``n_points`` backbone points.
    """
    k = len(coeffs) // 2
    cx, cy = coeffs[:k], coeffs[k:]
    ds = length / (n_points - 1)
    rot = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    points = [[0.0, 0.0, 0.0]]
    for j in range(1, n_points):
        s = j * ds
        x = 2.0 * s / length - 1.0
        t = [1.0, x]
        for i in range(2, k):
            t.append(2.0 * x * t[i - 1] - t[i - 2])
        ux = sum(cx[i] * t[i] for i in range(k)) / length
        uy = sum(cy[i] * t[i] for i in range(k)) / length
        a, b = ux * ds, uy * ds
        rx = [[1.0, 0.0, 0.0], [0.0, math.cos(a), -math.sin(a)], [0.0, math.sin(a), math.cos(a)]]
        ry = [[math.cos(b), 0.0, math.sin(b)], [0.0, 1.0, 0.0], [-math.sin(b), 0.0, math.cos(b)]]
        step = [[sum(rx[r][m] * ry[m][c] for m in range(3)) for c in range(3)] for r in range(3)]
        rot = [[sum(rot[r][m] * step[m][c] for m in range(3)) for c in range(3)] for r in range(3)]
        points.append([rot[0][2] * s, rot[1][2] * s, rot[2][2] * s])
    return points


def accuracy_samples(n_random: int, rng: np.random.Generator) -> np.ndarray:
    """K = 3 coefficient vectors with all ``|c| <= 2 pi``: the 64 box corners plus random ones.

    Returns
    -------
    ndarray, shape (64 + n_random, 2, 3)
    """
    corners = np.array(np.meshgrid(*[[-1.0, 1.0]] * 6, indexing="ij")).reshape(6, -1).T
    box = np.concatenate([corners, rng.uniform(-1.0, 1.0, (n_random, 6))]) * 2.0 * np.pi
    return box.reshape(-1, 2, 3)


def accuracy(coeffs: np.ndarray, n_segments: int = DEFAULT_SEGMENTS) -> tuple[float, float]:
    """Max position error (units of L) and rotation error at ``n_segments`` vs. 32x finer."""
    coarse = forward_kinematics(coeffs, 1.0, n_segments)
    fine = forward_kinematics(coeffs, 1.0, 32 * n_segments)
    p_err = np.abs(coarse.positions - fine.positions[..., ::32, :]).max()
    r_err = np.abs(coarse.rotations - fine.rotations[..., ::32, :, :]).max()
    return float(p_err), float(r_err)


#: Clocks of ``--timer``: wall time, or the CPU time of the calling thread (robust on a shared
#: machine, where wall time also counts the time other processes hold the core).
TIMERS = {"wall": time.perf_counter, "cpu": time.thread_time}


def _interleaved_best(
    fns: dict, number: int, repeat: int, timer: Callable[[], float] = time.perf_counter
) -> dict[str, float]:
    """Best seconds per call of each function, the functions timed in turn within each repeat."""
    best = dict.fromkeys(fns, math.inf)
    for _ in range(repeat):
        for name, fn in fns.items():
            best[name] = min(best[name], timeit.timeit(fn, number=number, timer=timer) / number)
    return best


def finite_difference_jacobian(
    coeffs: np.ndarray, ideal_points: np.ndarray, ideal_tcp: np.ndarray, step: float = 1e-7
) -> np.ndarray:
    """Forward-difference ``dr/dc`` of a batch: one stacked ``evaluate`` of ``2K + 1`` batches.

    Parameters
    ----------
    coeffs : ndarray, shape (B, 2, K)
    ideal_points : ndarray, shape (B, 8, 3)
    ideal_tcp : ndarray, shape (B, 3)
    step : float
        Absolute coefficient step.

    Returns
    -------
    ndarray, shape (B, 27, 2K)
    """
    batch, _, k = coeffs.shape
    flat = coeffs.reshape(batch, 2 * k)
    stacked = np.concatenate([flat[None], flat[None] + step * np.eye(2 * k)[:, None, :]])
    r = evaluate(stacked, ideal_points, ideal_tcp, K=k).residuals  # (2K + 1, B, 27)
    return ((r[1:] - r[0]) / step).transpose(1, 2, 0)


def jacobian_figures(
    batch: int,
    K: int,
    repeat: int,
    rng: np.random.Generator,
    timer: Callable[[], float] = time.perf_counter,
) -> dict:
    """Times of the Jacobian against the forward evaluation on one batch, in one process.

    Random coefficients with all ``|c| <= 2 pi`` against the division points and TCP vectors of
    other random coefficients. Five functions are timed in turn within each of ``repeat`` rounds
    (so slow drifts of the machine hit all alike) and the best round of each is kept: ``evaluate``
    without and with ``jacobian=True``, ``division_poses``, ``division_poses_jacobian`` and the
    forward-difference Jacobian (:func:`finite_difference_jacobian`).

    Returns
    -------
    dict
        Seconds per call (``fwd``, ``jac``, ``kfwd``, ``kjac``, the bare kernels ``rawfwd`` and
        ``rawjac``, ``fd``, the protocol-3 ``tan``), the ratios ``tan_ratio`` (``tan / fwd``),
        ``ratio`` (``jac / fwd``), ``kratio`` (``kjac / kfwd``),
        ``rawratio`` (``rawjac / rawfwd``) and ``fd_ratio`` (``fd / fwd``), ``fd_error``, the
        largest ``|J_fd - J|``, and ``tan_error``, the largest ``|J_tan - J| / max |J|``.
    """
    c = rng.uniform(-2 * np.pi, 2 * np.pi, (batch, 2, K))
    q, t = division_poses(rng.uniform(-2 * np.pi, 2 * np.pi, (batch, 2, K)))
    raw = bare_kernels(c, q, t)
    fns = {
        "fwd": lambda: evaluate(c, q, t),
        "jac": lambda: evaluate(c, q, t, jacobian=True),
        "kfwd": lambda: division_poses(c),
        "kjac": lambda: division_poses_jacobian(c),
        "rawfwd": raw["forward"],
        "rawjac": raw["jacobian"],
        "fd": lambda: finite_difference_jacobian(c, q, t),
        "tan": lambda: evaluate_tangent(c, q, t),
    }
    for fn in fns.values():  # compile / load the cached kernels
        fn()
    out = _interleaved_best(fns, number=5, repeat=repeat, timer=timer)
    exact = evaluate(c, q, t, jacobian=True).jacobian
    out["fd_error"] = float(np.abs(finite_difference_jacobian(c, q, t) - exact).max())
    tangent = evaluate_tangent(c, q, t).jacobian
    assert tangent is not None and exact is not None
    out["tan_error"] = float(np.abs(tangent - exact).max() / np.abs(exact).max())
    out["tan_ratio"] = out["tan"] / out["fwd"]
    out["ratio"] = out["jac"] / out["fwd"]
    out["kratio"] = out["kjac"] / out["kfwd"]
    out["rawratio"] = out["rawjac"] / out["rawfwd"]
    out["fd_ratio"] = out["fd"] / out["fwd"]
    return out


def torch_figures(batch: int, repeat: int) -> dict | None:
    """Shapes/s of the torch twin's ``division_poses`` (one thread) and its time split.

    Returns ``None`` when torch is not installed. ``exp_share`` is the share of a float64 call
    spent forming the segment exponentials (the rest composes them along the backbone).
    """
    try:
        import torch

        from contirob_gym.kinematics import torch as tk
    except ImportError:  # pragma: no cover - torch is a dependency
        return None
    out = {
        "float64": tk.shapes_per_second(batch, torch.float64, repeat),
        "float32": tk.shapes_per_second(batch, torch.float32, repeat),
    }
    c = (torch.rand((batch, 2, 3), generator=torch.Generator().manual_seed(0)) * 2 - 1) * (
        2 * math.pi
    )
    c = c.to(torch.float64)
    n = -(-DEFAULT_SEGMENTS // 8) * 8
    previous = torch.get_num_threads()
    try:
        torch.set_num_threads(1)
        with torch.no_grad():
            fns = {
                "all": lambda: tk.division_poses(c),
                "exp": lambda: tk._segment_exponentials(c, 1.0, n),
            }
            for fn in fns.values():
                fn()
            best = _interleaved_best(fns, number=3, repeat=repeat)
    finally:
        torch.set_num_threads(previous)
    out["exp_share"] = min(1.0, best["exp"] / best["all"])
    return out


def _pin_one_core() -> str:
    try:
        cpu = min(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cpu})
        return f"pinned to CPU {cpu}"
    except (AttributeError, OSError):  # pragma: no cover - platform without affinity
        return "not pinned (no sched_setaffinity)"


def kinematics_main(argv: list[str] | None = None, prog: str = "contirob bench kinematics") -> int:
    """Run the kinematics benchmark and print its figures."""
    parser = argparse.ArgumentParser(prog=prog, description=doc_summary(__doc__))
    parser.add_argument("--batch", type=int, default=1024, help="batch size (default 1024)")
    parser.add_argument("--repeat", type=int, default=7, help="timing repeats; best is kept")
    parser.add_argument("--seed", type=int, default=0, help="seed of the random coefficients")
    parser.add_argument(
        "--protocol3",
        action="store_true",
        help="also time the protocol-3 Jacobian (evaluate_tangent) against its frozen costs",
    )
    parser.add_argument(
        "--timer",
        choices=sorted(TIMERS),
        default="wall",
        help="clock of the Jacobian ratios: wall (default) or the thread's CPU time (cpu)",
    )
    args = parser.parse_args(argv)
    rng = np.random.default_rng(np.random.SeedSequence(args.seed))
    where = _pin_one_core()
    batch = rng.uniform(-2 * np.pi, 2 * np.pi, (args.batch, 2, 3))
    one = batch[0].copy()
    forward_kinematics(batch)  # compile / load the cached kernel

    n_calls = 10
    t_batch = min(
        timeit.repeat(lambda: forward_kinematics(batch), number=n_calls, repeat=args.repeat)
    )
    batch_rate = args.batch * n_calls / t_batch
    n_single = 2000
    t_one = min(timeit.repeat(lambda: forward_kinematics(one), number=n_single, repeat=args.repeat))
    single_us = t_one / n_single * 1e6

    flat = [float(v) for v in one.reshape(-1)]
    n_port = 20
    t_port = min(timeit.repeat(lambda: paper_script_port(flat), number=n_port, repeat=3)) / n_port
    ratio_batch = t_port * batch_rate
    ratio_single = t_port / (single_us * 1e-6)

    p_err, r_err = accuracy(accuracy_samples(192, rng))

    def verdict(ok: bool) -> str:
        return "ok" if ok else "MISSED"

    print(f"contirob bench kinematics ({where}, K=3, n_segments={DEFAULT_SEGMENTS})")
    print(
        f"  batch of {args.batch:<5d}        {batch_rate:12,.0f} shapes/s   "
        f"(target >= 200,000: {verdict(batch_rate >= 2e5)})"
    )
    print(
        f"  one shape per call     {single_us:12.2f} us/shape   "
        f"(target <= 20: {verdict(single_us <= 20)})"
    )
    print(f"  paper-script port      {t_port * 1e3:12.3f} ms/shape   (pure Python, 101 points)")
    print(
        f"  speed-up vs port       {ratio_batch:12,.0f} x (batched)  "
        f"{ratio_single:,.0f} x (one per call)   (target >= 500: {verdict(ratio_batch >= 500)})"
    )
    print(
        f"  accuracy (256 shapes, |c| <= 2 pi, vs 32x finer): position {p_err:.2e} L, "
        f"rotation {r_err:.2e}   (target <= 1e-7: {verdict(max(p_err, r_err) <= 1e-7)})"
    )

    jac_rng = np.random.default_rng(np.random.SeedSequence([args.seed, 1]))
    print(
        f"  Jacobian of the 27 residuals (batch {args.batch}, best of {args.repeat}, "
        f"interleaved, {args.timer} clock; frozen JACOBIAN_COST = {JACOBIAN_COST}):"
    )
    kernel_rate = None
    for K in (3, 5):
        j = jacobian_figures(args.batch, K, args.repeat, jac_rng, TIMERS[args.timer])
        if K == 3:
            kernel_rate = args.batch / j["kfwd"]
        cost = math.ceil(j["ratio"])
        same = "=" if cost == JACOBIAN_COST else "!="
        print(
            f"    K={K}  evaluate(jacobian=True) {args.batch / j['jac']:12,.0f} Jacobians/s   "
            f"{j['ratio']:5.2f} x evaluate ({args.batch / j['fwd']:,.0f}/s), ceil {cost} "
            f"{same} JACOBIAN_COST {JACOBIAN_COST}   (target Jacobian <= 3x forward: "
            f"{verdict(j['ratio'] <= JACOBIAN_TARGET)})"
        )
        print(
            f"         division_poses_jacobian {args.batch / j['kjac']:12,.0f} Jacobians/s   "
            f"{j['kratio']:5.2f} x division_poses ({args.batch / j['kfwd']:,.0f}/s), ceil "
            f"{math.ceil(j['kratio'])}   (target Jacobian <= 3x forward: "
            f"{verdict(j['kratio'] <= JACOBIAN_TARGET)})"
        )
        print(
            f"         kernels alone           {args.batch / j['rawjac']:12,.0f} Jacobians/s   "
            f"{j['rawratio']:5.2f} x the forward kernel ({args.batch / j['rawfwd']:,.0f}/s): "
            f"the arithmetic, like for like"
        )
        print(
            f"         finite differences      {args.batch / j['fd']:12,.0f} Jacobians/s   "
            f"{j['fd_ratio']:5.2f} x evaluate (2K+1 = {2 * K + 1} forward evaluations; "
            f"analytic {j['fd'] / j['jac']:.2f}x as fast, max |J_fd - J| {j['fd_error']:.1e})"
        )
        frozen = JACOBIAN_COST_BY_K.get(K)
        if args.protocol3:
            print(
                f"         protocol 3 (tangent)    {args.batch / j['tan']:12,.0f} Jacobians/s   "
                f"{j['tan_ratio']:5.2f} x evaluate, ceil {math.ceil(j['tan_ratio'])}, frozen "
                f"JACOBIAN_COST_BY_K[{K}] = {frozen}   (target Jacobian <= 3x forward: "
                f"{verdict(j['tan_ratio'] <= JACOBIAN_TARGET)}; max |J - J_published| / max |J| "
                f"{j['tan_error']:.1e})"
            )

    tf = torch_figures(args.batch, args.repeat)
    if tf is None:  # pragma: no cover - torch is a dependency
        print("  torch backend: not installed")
    else:
        print(
            f"  torch backend (division_poses, K=3, batch {args.batch}, 1 thread): float64 "
            f"{tf['float64']:,.0f} shapes/s, float32 {tf['float32']:,.0f} shapes/s; numba kernel "
            f"{kernel_rate:,.0f} shapes/s ({kernel_rate / tf['float64']:.0f}x / "
            f"{kernel_rate / tf['float32']:.0f}x torch)"
        )
        print(
            f"    where the time goes: {100 * tf['exp_share']:.0f} % segment exponentials "
            f"(~160 elementwise kernels on (48 x batch) operands), "
            f"{100 * (1 - tf['exp_share']):.0f} % sequential composition; memory-bound "
            f"(temporaries exceed L2, so float32 ~2x float64), numba keeps 16 shapes in registers"
        )
    return 0
