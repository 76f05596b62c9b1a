"""``contirob bench identify`` and the Jacobian/torch lines of ``contirob bench kinematics``.

End-to-end runs of the CLI on tiny inputs; they check the printed lines, never the timings.
"""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from contirob_gym import cli
from contirob_gym.identify_bench import fitness_ratio


@pytest.fixture(autouse=True)
def _restore_affinity():
    """The benches pin the process to one CPU; give the test process its CPUs back."""
    saved = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
    yield
    if saved is not None:
        os.sched_setaffinity(0, saved)


def test_bench_identify_cli_on_a_tiny_subset(capsys):
    code = cli.main(["bench", "identify", "--limit", "4", "--single", "2", "--repeat", "1"])
    out = capsys.readouterr().out
    assert code == 0
    for robot in ("one_segment (K=3, 4 shapes", "two_segment (K=5, 4 shapes"):
        assert robot in out
    for line in (
        "fitness / stored optimum   median",
        "(target median <= 1.01: ",
        "success (<= 2 x optimum + 1e-9)",
        "(target >= 99 %: ",
        "evaluations per shape      median",
        "converged ",
        "fallback starts used: ",
        "batched (4 per call)",
        "(target <= 0.2 ms: ",
        "one shape per call (2)",
        "(target <= 2 ms: ",
        "50 Hz budget: 20 ms per frame / ",
        "robots per core",
        "all targets: ",
    ):
        assert line in out, line
    assert out.count("50 Hz budget") == 2
    # the first shapes of v0 are identified to their stored optimum
    assert out.count("(target median <= 1.01: PASS)") == 2
    assert out.count("(target >= 99 %: PASS)") == 2


def test_bench_identify_help_and_bad_options():
    proc = subprocess.run(
        [sys.executable, "-m", "contirob_gym.cli", "bench", "identify", "--help"],
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    assert "--limit" in proc.stdout and "--single" in proc.stdout
    with pytest.raises(SystemExit):
        cli.main(["bench", "identify", "--limit", "0"])
    with pytest.raises(SystemExit):
        cli.main(["bench", "identify", "--repeat", "0"])


def test_fitness_ratio_handles_zero_optima():
    ratio = fitness_ratio(np.array([2.0, 0.0, 1e-3]), np.array([1.0, 0.0, 0.0]))
    assert ratio.tolist() == [2.0, 1.0, np.inf]


def test_bench_kinematics_prints_jacobian_and_torch_lines(capsys):
    code = cli.main(["bench", "kinematics", "--batch", "16", "--repeat", "1"])
    out = capsys.readouterr().out
    assert code == 0
    # the existing lines are still there
    for line in ("batch of 16 ", "one shape per call", "paper-script port", "accuracy (256"):
        assert line in out, line
    assert "Jacobian of the 27 residuals (batch 16" in out
    assert "frozen JACOBIAN_COST = " in out
    for K in (3, 5):
        assert f"K={K}  evaluate(jacobian=True)" in out
    assert out.count("division_poses_jacobian") == 2
    assert out.count("Jacobians/s") == 8
    assert out.count("kernels alone") == 2 and "x the forward kernel (" in out
    assert out.count("(target Jacobian <= 3x forward: ") == 4
    assert "2K+1 = 7 forward evaluations" in out
    assert "2K+1 = 11 forward evaluations" in out
    assert "torch backend (division_poses, K=3, batch 16, 1 thread): float64 " in out
    assert "float32 " in out and "numba kernel " in out
    assert "where the time goes: " in out


def test_finite_difference_jacobian_matches_the_analytic_one():
    from contirob_gym.bench import finite_difference_jacobian
    from contirob_gym.kinematics import division_poses, evaluate

    rng = np.random.default_rng(3)
    for K in (3, 5):
        c = rng.uniform(-2.0, 2.0, (4, 2, K))
        q, t = division_poses(rng.uniform(-2.0, 2.0, (4, 2, K)))
        fd = finite_difference_jacobian(c, q, t)
        exact = evaluate(c, q, t, jacobian=True).jacobian
        assert fd.shape == exact.shape == (4, 27, 2 * K)
        np.testing.assert_allclose(fd, exact, atol=1e-6)
