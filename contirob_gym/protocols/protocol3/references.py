"""Protocol 3's reading optima: the in-box optimum of every noisy target's reading.

On a noisy task a method sees one fixed reading per target (:meth:`contirob_gym.tasks.Task.
reading`: the ideal division points plus ``N(0, (sigma L)^2)`` noise) and minimises the fitness
of that reading inside the task's box. The dataset's reference optimum is the *noise-free*
truth's, which no estimator can reach from a reading (the best fits to a reading lie about
10^4.8 times above it on ``noisy``), so protocol 3 scores optimisation on a noisy task against
the optimum of the objective the method actually sees: the in-box optimum of the reading,

    c_r = argmin_{lo <= c <= hi} |r_reading(c)|^2,

stored here for every target of :data:`SPLITS` of every task in :data:`TASKS`. Its values on the
truth, ``|r_truth(c_r)|^2`` and ``MSE1_truth(c_r)``, are the *estimation floor*: how close to
the true shape a perfect optimiser of the reading lands (:mod:`.scoring` shows it beside the
estimation scores).

How an optimum is found (deterministic, one target at a time)
-------------------------------------------------------------
``scipy.optimize.least_squares`` with the box as bounds (trust-region reflective, ``x_scale=
"jac"``, ``ftol = xtol = gtol = 1e-15``) on the 27 residuals of the runner's own problem
(:meth:`~contirob_gym.benchmark.problem.ShapeFitProblem.from_task`, its analytic Jacobian), from

1. the truth's reference optimum clipped into the box,
2. the straight rod ``c = 0``,
3. :data:`N_RANDOM_STARTS` starts uniform in the box, drawn from
   ``SeedSequence(BUILD_SEED, spawn_key=(crc32("<task>/<split>/<target id>"),))``,

keeping the lowest fitness (ties: the earliest start). ``hits`` counts the starts within
:data:`HIT_RTOL` of it (evidence that it is the global in-box optimum). ``--audit`` runs an
independent multi-start (another algorithm, ``least_squares(method="dogbox")``, and another
seed, :data:`AUDIT_SEED`) and reports any target where it finds a lower fitness.

Versioned data
--------------
``contirob_gym/data/protocol3-reading-optima.npz`` (a deterministic zip of ``.npy`` members,
``<task>/<split>/<field>``) and its manifest ``protocol3-reading-optima.json`` (the archive's and
every array's SHA-256, the build command, the settings, the build platform and wall time). Built
by ``python -m contirob_gym.protocols.protocol3.references --build``.

``--check`` recomputes a seeded sample of targets and compares by value
(docs/design.md §6: a recomputation on another CPU agrees within tolerances, not bit for bit):
fitness and its terms within :data:`FITNESS_RTOL` of the stored fitness, coefficients within
:data:`COEFFS_ATOL` rad; on the build's own platform (same :func:`contirob_gym._machine.
fingerprint`) also bit for bit.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import zlib
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import numpy as np

from contirob_gym.tasks import Task

if TYPE_CHECKING:
    from contirob_gym.benchmark.problem import ShapeFitProblem

#: The bounded algorithms of ``scipy.optimize.least_squares``.
Method = Literal["trf", "dogbox"]

__all__ = [
    "AUDIT_SEED",
    "BUILD_SEED",
    "COEFFS_ATOL",
    "DATA_PATH",
    "FITNESS_RTOL",
    "HIT_RTOL",
    "N_RANDOM_STARTS",
    "SPLITS",
    "TASKS",
    "ReadingOptima",
    "audit",
    "build",
    "check",
    "compute",
    "load",
    "main",
]

#: Format version of the archive (a change of starts, tolerances or tasks is a new version).
VERSION = 1
#: Tasks whose readings are noisy (their optimisation is scored against these optima).
TASKS = ("noisy", "noisy-wide")
#: Splits stored per task.
SPLITS = ("val", "test")
#: Root entropy of every start (one SeedSequence, spawned per target).
BUILD_SEED = 20261222
#: Root entropy of the independent audit's starts.
AUDIT_SEED = 314159
#: Random starts per target, uniform in the box.
N_RANDOM_STARTS = 8
#: Random starts per target of the audit.
N_AUDIT_STARTS = 16
#: Starts within this relative distance of the best fitness count as hits.
HIT_RTOL = 1e-6
#: ``--check``: recomputed fitness, MSE1 and MSE2 within this fraction of the stored fitness.
FITNESS_RTOL = 1e-9
#: ``--check``: recomputed coefficients within this many radians.
COEFFS_ATOL = 1e-6
#: Tolerances of the bounded least-squares solves.
SOLVER_TOL = 1e-15
#: Function-evaluation cap per start.
MAX_NFEV = 400
#: The archive and its manifest.
DATA_PATH = Path(__file__).resolve().parents[2] / "data" / "protocol3-reading-optima.npz"
#: Fields stored per (task, split).
FIELDS = ("ids", "coeffs", "fitness", "mse1", "mse2", "truth_fitness", "truth_mse1",
          "truth_mse2", "hits", "starts")  # fmt: skip
#: The command that builds the archive.
BUILD_COMMAND = "python -m contirob_gym.protocols.protocol3.references --build"


@dataclass(frozen=True)
class ReadingOptima:
    """The in-box reading optima of one task's split.

    Attributes
    ----------
    task, split : str
        The task (protocol 3) and split.
    ids : ndarray of str, shape (n,)
        Target ids, in the split's order.
    coeffs : ndarray, shape (n, 2, K)
        The in-box optimum ``c_r`` of each target's reading.
    fitness, mse1, mse2 : ndarray, shape (n,)
        Its objectives on the reading (what a method sees; ``MSE1`` over the sensed points).
    truth_fitness, truth_mse1, truth_mse2 : ndarray, shape (n,)
        Its objectives on the noise-free truth (the estimation floor).
    hits, starts : ndarray of int, shape (n,)
        Starts that reached the best value (within :data:`HIT_RTOL`) and starts run.
    """

    task: str
    split: str
    ids: np.ndarray
    coeffs: np.ndarray
    fitness: np.ndarray
    mse1: np.ndarray
    mse2: np.ndarray
    truth_fitness: np.ndarray
    truth_mse1: np.ndarray
    truth_mse2: np.ndarray
    hits: np.ndarray
    starts: np.ndarray

    def index(self, target_ids: np.typing.ArrayLike) -> np.ndarray:
        """Positions of ``target_ids`` (shape ``(m,)``) in :attr:`ids`; ``KeyError`` naming an
        unknown id."""
        pos = {str(t): i for i, t in enumerate(self.ids.tolist())}
        out = []
        for t in np.atleast_1d(np.asarray(target_ids)).tolist():
            if str(t) not in pos:
                raise KeyError(
                    f"target {t!r} is not in the reading optima of {self.task}/{self.split}"
                )
            out.append(pos[str(t)])
        return np.asarray(out, dtype=np.int64)


def _task(name: str | Task) -> Task:
    from contirob_gym.tasks import get_task

    task = name if isinstance(name, Task) else get_task(name, 3)
    if task.name not in TASKS:
        raise ValueError(
            f"task {task.name!r} has no reading optima (its sensing is noise-free); tasks with "
            f"reading optima: {list(TASKS)}"
        )
    return task


def _starts(task: Task, split: str, target_id: str, truth_coeffs: np.ndarray) -> np.ndarray:
    """The starts of one target, shape ``(2 + N_RANDOM_STARTS, 2K)`` (see the module doc)."""
    lo, hi = task.bounds()
    key = zlib.crc32(f"{task.name}/{split}/{target_id}".encode())
    rng = np.random.default_rng(np.random.SeedSequence(BUILD_SEED, spawn_key=(key,)))
    fixed = [np.clip(np.asarray(truth_coeffs, dtype=np.float64).reshape(-1), lo, hi),
             np.zeros(lo.size)]  # fmt: skip
    return np.vstack([*fixed, rng.uniform(lo, hi, size=(N_RANDOM_STARTS, lo.size))])


def _solve(problem: ShapeFitProblem, x0: np.ndarray, method: Method) -> np.ndarray:
    """One bounded least-squares solve of ``problem`` (a ShapeFitProblem) from ``x0``."""
    from scipy.optimize import least_squares

    lo, hi = problem.space.lower, problem.space.upper

    def fun(x: np.ndarray) -> np.ndarray:
        return problem.evaluate_batch(np.clip(x, lo, hi)[None]).residuals[0]

    def jac(x: np.ndarray) -> np.ndarray:
        out = problem.evaluate_batch(np.clip(x, lo, hi)[None], jacobian=True).jacobian
        assert out is not None
        return out[0]

    sol = least_squares(fun, x0, jac=jac, bounds=(lo, hi), method=method, x_scale="jac",
                        ftol=SOLVER_TOL, xtol=SOLVER_TOL, gtol=SOLVER_TOL,
                        max_nfev=MAX_NFEV)  # fmt: skip
    return np.clip(sol.x, lo, hi)


def _optimum(task: Task, split: str, index: int, starts: np.ndarray, method: Method) -> dict:
    """Best of the bounded solves from ``starts`` for target ``index``: a dict of the fields."""
    from contirob_gym.benchmark.problem import ShapeFitProblem

    seen = ShapeFitProblem.from_task(task, split, index)
    truth = ShapeFitProblem.from_task(task, split, index, truth=True)
    xs = np.vstack([_solve(seen, x0, method) for x0 in starts])
    ev = seen.evaluate_batch(xs)
    fit = ev.fitness
    best = int(np.argmin(fit))
    tv = truth.evaluate_batch(xs[best : best + 1])
    return {
        "coeffs": xs[best].reshape(2, task.K),
        "fitness": float(fit[best]),
        "mse1": float(ev.mse1[best]),
        "mse2": float(ev.mse2[best]),
        "truth_fitness": float(tv.fitness[0]),
        "truth_mse1": float(tv.mse1[0]),
        "truth_mse2": float(tv.mse2[0]),
        "hits": int(np.sum(fit <= fit[best] * (1.0 + HIT_RTOL))),
        "starts": len(starts),
    }


def compute(
    task: str | Task, split: str, indices: np.typing.ArrayLike | None = None
) -> ReadingOptima:
    """Compute the in-box reading optima of ``task``'s ``split`` (all targets, or ``indices``).

    Parameters
    ----------
    task : str or Task
        A task of :data:`TASKS` (protocol 3's registry).
    split : str
        ``"val"``, ``"test"`` (or ``"train"``).
    indices : array_like of int, shape (m,), optional
        Target positions in the split; default all.

    Returns
    -------
    ReadingOptima
        The targets in the order of ``indices``.
    """
    t = _task(task)
    shapes = t.targets(split)
    opt = shapes.optimum(t.K)
    idx = np.arange(len(shapes)) if indices is None else np.asarray(indices, dtype=np.int64)
    rows = []
    for i in idx.tolist():
        tid = str(shapes.ids[i].item())
        rows.append(_optimum(t, split, i, _starts(t, split, tid, opt.coeffs[i]), "trf"))
    ids = np.array([str(shapes.ids[i].item()) for i in idx.tolist()])
    arrays = {f: np.array([r[f] for r in rows]) for f in FIELDS if f != "ids"}
    if not rows:
        arrays["coeffs"] = np.zeros((0, 2, t.K))
    return ReadingOptima(task=t.name, split=split, ids=ids, **arrays)


@cache
def _archive() -> dict[str, np.ndarray]:
    from contirob_gym.datasets._store import archive_arrays, sha256

    if not DATA_PATH.exists():
        raise FileNotFoundError(
            f"{DATA_PATH} is missing: build it with `{BUILD_COMMAND}` or reinstall the package"
        )
    data = DATA_PATH.read_bytes()
    manifest = json.loads(DATA_PATH.with_suffix(".json").read_text())
    if sha256(data) != manifest["sha256"]:
        raise RuntimeError(
            f"{DATA_PATH}: checksum mismatch (manifest {manifest['sha256']}, file "
            f"{sha256(data)}); the file is corrupt or was edited: rebuild it with "
            f"`{BUILD_COMMAND}`"
        )
    arrays = archive_arrays(data)
    for arr in arrays.values():
        arr.flags.writeable = False
    return arrays


def load(task: str | Task, split: str) -> ReadingOptima:
    """The stored reading optima of ``task``'s ``split`` (checksum verified, read-only arrays).

    Raises
    ------
    ValueError
        A task without reading optima, or a split that was not stored.
    """
    t = _task(task)
    arrays = _archive()
    if f"{t.name}/{split}/ids" not in arrays:
        raise ValueError(
            f"no reading optima stored for {t.name}/{split}; stored splits: {list(SPLITS)}"
        )
    return ReadingOptima(
        task=t.name, split=split, **{f: arrays[f"{t.name}/{split}/{f}"] for f in FIELDS}
    )


def _arrays(results: list[ReadingOptima]) -> dict[str, np.ndarray]:
    return {f"{r.task}/{r.split}/{f}": np.asarray(getattr(r, f)) for r in results for f in FIELDS}


def build(path: Path = DATA_PATH) -> dict:
    """Compute every (task, split) of :data:`TASKS` x :data:`SPLITS` and write the archive and
    its manifest; returns the manifest."""
    from contirob_gym._machine import fingerprint
    from contirob_gym.datasets._store import sha256, write_archive

    t0 = time.perf_counter()
    results = [compute(task, split) for task in TASKS for split in SPLITS]
    seconds = time.perf_counter() - t0
    arrays = _arrays(results)
    manifest = {
        "name": "protocol3-reading-optima",
        "version": VERSION,
        "protocol": "contirob-bench-v3",
        "description": "in-box optimum of every noisy target's reading (protocol 3 scores "
        "noisy-task optimisation against it; its values on the truth are the estimation floor)",
        "command": BUILD_COMMAND,
        "tasks": list(TASKS),
        "splits": list(SPLITS),
        "settings": {
            "solver": "scipy.optimize.least_squares(method='trf', bounds=box, x_scale='jac')",
            "tolerance": SOLVER_TOL,
            "max_nfev": MAX_NFEV,
            "starts": "truth optimum clipped into the box, c = 0, "
            f"{N_RANDOM_STARTS} uniform in the box",
            "seed": BUILD_SEED,
            "hit_rtol": HIT_RTOL,
        },
        "check_tolerances": {"fitness_rtol": FITNESS_RTOL, "coeffs_atol_rad": COEFFS_ATOL},
        "arrays_sha256": {
            k: sha256(np.ascontiguousarray(v).tobytes()) for k, v in sorted(arrays.items())
        },
        "build_seconds": round(seconds, 1),
        "platform": fingerprint(),
    }
    write_archive(path, arrays, manifest)
    _archive.cache_clear()
    return manifest


@dataclass(frozen=True)
class CheckRow:
    """One recomputed target of :func:`check`: the largest deviations and the verdict."""

    task: str
    split: str
    target_id: str
    fitness_dev: float
    coeffs_dev: float
    identical: bool
    ok: bool


def check(sample: int = 4, seed: int = 0) -> list[CheckRow]:
    """Recompute ``sample`` seeded targets of every stored (task, split) and compare by value.

    Parameters
    ----------
    sample : int
        Targets per (task, split), drawn without replacement by ``default_rng(seed)``.
    seed : int
        Seed of the sample.

    Returns
    -------
    list of CheckRow
        ``fitness_dev`` = ``max |new - stored|`` of fitness, MSE1 and MSE2 over the stored
        fitness (allowed :data:`FITNESS_RTOL`); ``coeffs_dev`` = ``max |new - stored|`` rad
        (allowed :data:`COEFFS_ATOL`); ``identical``: bit for bit. On the build's platform a row
        is ok only when identical.
    """
    from contirob_gym._machine import same_platform

    manifest = json.loads(DATA_PATH.with_suffix(".json").read_text())
    exact = same_platform(manifest.get("platform"))
    rng = np.random.default_rng(seed)
    rows: list[CheckRow] = []
    for task in TASKS:
        for split in SPLITS:
            stored = load(task, split)
            pick = np.sort(rng.choice(len(stored.ids), size=min(sample, len(stored.ids)),
                                      replace=False))  # fmt: skip
            new = compute(task, split, pick)
            for j, i in enumerate(pick.tolist()):
                scale = float(stored.fitness[i])
                dev = max(abs(float(getattr(new, f)[j]) - float(getattr(stored, f)[i]))
                          for f in ("fitness", "mse1", "mse2")) / scale  # fmt: skip
                cdev = float(np.max(np.abs(new.coeffs[j] - stored.coeffs[i])))
                same = all(np.array_equal(getattr(new, f)[j], getattr(stored, f)[i])
                           for f in FIELDS)  # fmt: skip
                ok = same if exact else (dev <= FITNESS_RTOL and cdev <= COEFFS_ATOL)
                rows.append(CheckRow(task, split, str(stored.ids[i]), dev, cdev, same, ok))
    return rows


def audit(task: str, split: str, indices: np.typing.ArrayLike | None = None) -> np.ndarray:
    """An independent multi-start: ``log10(stored fitness / audit fitness)`` per target.

    :data:`N_AUDIT_STARTS` starts uniform in the box from ``SeedSequence(AUDIT_SEED)``, each
    solved by ``least_squares(method="dogbox")`` (another bounded algorithm), best kept. A
    positive value is a target where the audit found a lower in-box fitness than the archive.

    Returns
    -------
    ndarray, shape (m,)
    """
    t = _task(task)
    stored = load(t, split)
    idx = np.arange(len(stored.ids)) if indices is None else np.asarray(indices, dtype=np.int64)
    lo, hi = t.bounds()
    out = []
    for i in idx.tolist():
        key = zlib.crc32(f"{t.name}/{split}/{stored.ids[i]}".encode())
        rng = np.random.default_rng(np.random.SeedSequence(AUDIT_SEED, spawn_key=(key,)))
        starts = rng.uniform(lo, hi, size=(N_AUDIT_STARTS, lo.size))
        res = _optimum(t, split, i, starts, "dogbox")
        out.append(np.log10(float(stored.fitness[i]) / res["fitness"]))
    return np.asarray(out)


def main(argv: list[str] | None = None) -> int:
    """``python -m contirob_gym.protocols.protocol3.references --build | --check | --audit``."""
    parser = argparse.ArgumentParser(
        prog="python -m contirob_gym.protocols.protocol3.references",
        description="Build or check protocol 3's in-box reading optima of the noisy tasks.",
    )
    mode = parser.add_mutually_exclusive_group(required=True)
    mode.add_argument("--build", action="store_true", help="compute every target and write "
                      "the archive and its manifest")  # fmt: skip
    mode.add_argument("--check", action="store_true", help="recompute a seeded sample and "
                      "compare by value; exit 1 on a mismatch")  # fmt: skip
    mode.add_argument("--audit", action="store_true", help="run an independent multi-start on "
                      "a sample and report targets it improves")  # fmt: skip
    parser.add_argument("--sample", type=int, default=4, help="targets per task and split "
                        "(--check, --audit; default 4)")  # fmt: skip
    parser.add_argument("--seed", type=int, default=0, help="seed of the sample (default 0)")
    args = parser.parse_args(argv)
    if args.build:
        manifest = build()
        print(f"wrote {DATA_PATH} ({manifest['build_seconds']} s)")
        for task in TASKS:
            for split in SPLITS:
                stored = load(task, split)
                lr = np.log10(stored.fitness / _truth_optima(task, split))
                q = np.quantile(lr, [0.0, 0.05, 0.5, 0.95, 1.0])
                quantiles = " ".join(f"{v:.2f}" for v in q)
                print(f"{task}/{split}: n = {stored.ids.size}, hits min {stored.hits.min()}, "
                      f"log10(reading optimum / truth optimum) min/5%/median/95%/max "
                      f"{quantiles}")  # fmt: skip
        return 0
    if args.check:
        rows = check(args.sample, args.seed)
        for r in rows:
            print(f"{'ok  ' if r.ok else 'FAIL'} {r.task}/{r.split}/{r.target_id}: fitness "
                  f"{r.fitness_dev:.1e} of the stored (allowed {FITNESS_RTOL:g}), coefficients "
                  f"{r.coeffs_dev:.1e} rad (allowed {COEFFS_ATOL:g}), "
                  f"{'bit-identical' if r.identical else 'not bit-identical'}")  # fmt: skip
        bad = sum(not r.ok for r in rows)
        print(f"{len(rows) - bad} of {len(rows)} recomputed targets agree")
        return 1 if bad else 0
    rng = np.random.default_rng(args.seed)
    worst = -np.inf
    for task in TASKS:
        for split in SPLITS:
            n = load(task, split).ids.size
            pick = np.sort(rng.choice(n, size=min(args.sample, n), replace=False))
            gain = audit(task, split, pick)
            worst = max(worst, float(gain.max()))
            print(f"{task}/{split}: {pick.size} targets, audit better on "
                  f"{int(np.sum(gain > np.log10(1 + HIT_RTOL)))}; max log10(stored / audit) "
                  f"{gain.max():.2e}")  # fmt: skip
    return 1 if worst > np.log10(1 + HIT_RTOL) else 0


def _truth_optima(task: str, split: str) -> np.ndarray:
    t = _task(task)
    return np.asarray(t.targets(split).optimum(t.K).fitness, dtype=np.float64)


if __name__ == "__main__":
    sys.exit(main())
