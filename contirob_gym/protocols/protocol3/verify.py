"""``contirob verify RAW``: re-evaluate a seeded sample of a protocol-3 raw file's rows.

Each sampled ``ok`` row (:mod:`contirob_gym.protocols.protocol3.raw`) is checked independently of
the run that wrote it:

- its target is rebuilt from the dataset (``get_task(task, 3).targets(split)``, looked up by
  ``target_id``; ``target_index`` must point at it), and the recorded ``optimum`` must be the
  dataset's reference optimum of that target exactly;
- its stored coefficients must lie in the task's box, and are re-evaluated against the
  noise-free target (all eight division points and the TCP vector, what a trial is scored
  against) with the torch twin of the model (:func:`contirob_gym.kinematics.torch.residuals`,
  float64), not the run's numba kernel: ``MSE1 = sum(r[:24]**2)``, ``MSE2 = sum(r[24:]**2)``;
- the recorded ``fitness`` must match within ``FITNESS_RTOL * fitness + ABS_TOL`` and ``mse1``,
  ``mse2`` within ``TERM_RTOL * fitness + ABS_TOL`` (:data:`FITNESS_RTOL`, :data:`TERM_RTOL`:
  docs/design.md §6's tolerances for a reference optimum's fitness and its terms; the two
  implementations differ by a few 1e-15 in the residuals, so :data:`ABS_TOL` covers fitness
  values near 0), and ``fitness`` must equal ``mse1 + mse2``;
- ``evaluations`` must not exceed the budget; the best-so-far curve must be non-increasing in
  fitness, its last point no later than ``evaluations``, and it must end at the recorded
  ``fitness``, ``mse1`` and ``mse2`` exactly.

The sample is ``--sample N`` rows (default :data:`DEFAULT_SAMPLE`; all rows if fewer) drawn
without replacement from the ``ok`` rows with ``numpy.random.default_rng(SeedSequence(S))``,
``--seed S`` (default 0). A table of the sampled rows is printed; the exit code is 0 when every
check passes, 1 when any fails (each failure names the row as ``file:line`` with its label,
target and repeat), 2 when the file cannot be read (its first problem as ``file:line``).
"""

from __future__ import annotations

import itertools
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["ABS_TOL", "FITNESS_RTOL", "TERM_RTOL", "RowCheck", "main", "reevaluate", "verify"]

#: Relative tolerance on a re-evaluated fitness (docs/design.md §6, reference-optimum fitness).
FITNESS_RTOL = 1e-9
#: Tolerance on a re-evaluated MSE1 or MSE2, relative to the fitness (docs/design.md §6).
TERM_RTOL = 1e-6
#: Absolute tolerance added to both (rounding of two implementations near a zero fitness).
ABS_TOL = 1e-15
#: Rows re-evaluated when ``--sample`` is not given.
DEFAULT_SAMPLE = 20


@dataclass
class RowCheck:
    """The verdict on one sampled row.

    Attributes
    ----------
    where : str
        ``file:line (label, target id, repeat)``.
    fitness : float
        The recorded fitness.
    refit : float
        The re-evaluated fitness.
    problems : list of str
        What failed (empty: the row verifies).
    """

    where: str
    fitness: float
    refit: float
    problems: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """Whether every check passed."""
        return not self.problems


def reevaluate(
    coeffs: np.ndarray, points: np.ndarray, tcp: np.ndarray, length: float, K: int
) -> tuple[np.ndarray, np.ndarray]:
    """``MSE1`` and ``MSE2`` of coefficients by the torch twin, independent of the numba kernel.

    Parameters
    ----------
    coeffs : ndarray, shape (n, 2K)
        Flat coefficients.
    points : ndarray, shape (n, 8, 3)
        Noise-free ideal division points.
    tcp : ndarray, shape (n, 3)
        Ideal TCP vectors.
    length : float
        ``L``.
    K : int
        Modes per axis.

    Returns
    -------
    mse1, mse2 : ndarray, shape (n,)
        ``sum(r[:, :24]**2)`` and ``sum(r[:, 24:]**2)`` of the residuals of docs/design.md §5.
    """
    import torch

    from contirob_gym.kinematics.torch import residuals

    with torch.no_grad():
        r = residuals(
            torch.as_tensor(coeffs, dtype=torch.float64),
            torch.as_tensor(points, dtype=torch.float64),
            torch.as_tensor(tcp, dtype=torch.float64),
            float(length),
            K=K,
        ).numpy()
    return np.sum(r[:, :24] ** 2, axis=1), np.sum(r[:, 24:] ** 2, axis=1)


def _close(a: float, b: float, tol: float) -> bool:
    return abs(a - b) <= tol


def _row_problems(row: dict, mse1: float, mse2: float, optimum: float, box: tuple) -> list[str]:
    out = []
    f, m1, m2 = row["fitness"], row["mse1"], row["mse2"]
    refit = mse1 + mse2
    if not _close(f, refit, FITNESS_RTOL * f + ABS_TOL):
        out.append(f"fitness {f!r} but the coefficients re-evaluate to {refit!r}")
    for name, got, want in (("mse1", m1, mse1), ("mse2", m2, mse2)):
        if not _close(got, want, TERM_RTOL * f + ABS_TOL):
            out.append(f"{name} {got!r} but the coefficients re-evaluate to {want!r}")
    if abs(f - (m1 + m2)) > 1e-12 * max(1.0, m1 + m2):
        out.append(f"fitness {f!r} is not mse1 + mse2 = {m1 + m2!r}")
    if row["optimum"] != optimum:
        out.append(f"optimum {row['optimum']!r} is not the dataset's {optimum!r}")
    lo, hi = box
    c = np.asarray(row["coeffs"])
    if np.any(c < lo) or np.any(c > hi):
        out.append("coefficients lie outside the task's box")
    if row["budgeted"] and row["evaluations"] > row["budget"]:
        out.append(f"evaluations {row['evaluations']} exceed the budget {row['budget']}")
    curve = row["curve"]
    # the best-so-far is of what the method saw: on a noisy task the reading's fitness (the
    # "seen" column), whose improvements may raise the truth's
    seen = row.get("seen")
    fits = list(seen) if seen else [p[1] for p in curve]
    if any(b > a for a, b in itertools.pairwise(fits)):
        out.append("the best-so-far curve increases")
    if curve[-1][0] > row["evaluations"]:
        out.append(f"the curve reaches {curve[-1][0]} evaluations, more than {row['evaluations']}")
    if tuple(curve[-1][1:]) != (f, m1, m2):
        out.append(
            f"the curve ends at (fitness, mse1, mse2) = {tuple(curve[-1][1:])}, not the "
            f"recorded {(f, m1, m2)}"
        )
    return out


def verify(path: str | Path, sample: int = DEFAULT_SAMPLE, seed: int = 0) -> list[RowCheck]:
    """Check a seeded sample of the ``ok`` rows of a protocol-3 raw file (module docstring).

    Raises
    ------
    contirob_gym.leaderboard._common.RawResultsError
        The file cannot be read as a protocol-3 raw file.
    """
    from contirob_gym.protocols.protocol3.raw import read_raw
    from contirob_gym.tasks import get_task

    raw = read_raw(path)
    ok = [i for i, r in enumerate(raw.rows) if r["status"] == "ok"]
    rng = np.random.default_rng(np.random.SeedSequence(int(seed)))
    n = min(int(sample), len(ok))
    picked = sorted(rng.choice(len(ok), size=n, replace=False).tolist()) if n else []
    rows = [(raw.lines[ok[i]], raw.rows[ok[i]]) for i in picked]
    by_task: dict[tuple[str, str], list[tuple[int, dict]]] = {}
    for line, row in rows:
        by_task.setdefault((row["task"], row["split"]), []).append((line, row))
    out = []
    for (task_name, split), group in by_task.items():
        task = get_task(task_name, 3)
        shapes = task.targets(split)
        index = {str(t.item()): i for i, t in enumerate(shapes.ids)}
        optima = np.asarray(shapes.optimum(task.K).fitness)
        box = task.bounds()
        found = [(line, row, index.get(row["target_id"])) for line, row in group]
        rows_in = [(line, row, i) for line, row, i in found if i is not None]
        if rows_in:
            idx = np.array([i for _, _, i in rows_in])
            coeffs = np.array([row["coeffs"] for _, row, _ in rows_in], dtype=np.float64)
            m1, m2 = reevaluate(
                coeffs,
                np.asarray(shapes.division_points)[idx],
                np.asarray(shapes.tcp)[idx],
                shapes.length,
                task.K,
            )
        for line, row, i in found:
            who = f"{row['label']}, {row['target_id']}, repeat {row['repeat']}"
            where = f"{raw.path}:{line} ({who})"
            if i is None:
                missing = f"target {row['target_id']!r} is not in {task_name}/{split}"
                out.append(RowCheck(where, row["fitness"], math.nan, [missing]))
                continue
            k = next(j for j, (ln, _, _) in enumerate(rows_in) if ln == line)
            problems = []
            if row["target_index"] != i:
                problems.append(f"target_index {row['target_index']} but the target is row {i}")
            problems += _row_problems(row, float(m1[k]), float(m2[k]), float(optima[i]), box)
            out.append(RowCheck(where, row["fitness"], float(m1[k] + m2[k]), problems))
    return sorted(out, key=lambda c: c.where)


def _table(checks: list[RowCheck]) -> str:
    lines = ["| row | fitness | re-evaluated | rel. deviation | verdict |", "|---|---|---|---|---|"]
    for c in checks:
        dev = abs(c.refit - c.fitness) / c.fitness if c.fitness > 0 else abs(c.refit - c.fitness)
        verdict = "ok" if c.ok else "MISMATCH: " + "; ".join(c.problems)
        lines.append(f"| {c.where} | {c.fitness:.6g} | {c.refit:.6g} | {dev:.1e} | {verdict} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None, prog: str = "contirob verify") -> int:
    """``contirob verify RAW [--sample N] [--seed S]``; returns the exit code."""
    from contirob_gym.commands.verify import verify_parser
    from contirob_gym.leaderboard._common import RawResultsError

    parser = verify_parser(prog)
    args = parser.parse_args(argv)
    if args.sample < 1 or args.seed < 0:
        parser.error("--sample must be >= 1 and --seed >= 0")
    start = time.perf_counter()
    try:
        checks = verify(args.raw, args.sample, args.seed)
    except RawResultsError as exc:
        print(f"contirob verify: {exc}", file=sys.stderr)
        return 2
    print(_table(checks))
    bad = [c for c in checks if not c.ok]
    seconds = time.perf_counter() - start
    print(
        f"\n{len(checks)} rows re-evaluated in {seconds:.2f} s: {len(checks) - len(bad)} verify, "
        f"{len(bad)} mismatch"
    )
    for c in bad:
        print(f"{c.where}: {'; '.join(c.problems)}", file=sys.stderr)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
