"""Label costs: what the reference optima that amortised methods learn from cost to compute.

An amortised method (a lookup table of the ``train`` split's optima, a regressor trained on them)
answers a target in a few counted evaluations because somebody already paid for its labels: the
multi-start fits that made the dataset's reference optima. Protocol 3 charges that cost as
training cost (issue 22, item 5), beside the env steps PPO and SAC train with.

The cost is *measured*, not estimated: each shape's optima are refitted by the dataset's own
procedure, from the same seeds and in the same order as its build, with every model evaluation
counted, and the refit must land on the stored optimum (coefficients within
:data:`~contirob_gym.datasets.compare.TOLERANCES`' ``coeffs``, fitness within its ``fitness``
tolerance), which shows that the counted procedure is the one that made the labels:

- dataset v0 (:func:`contirob_gym.datasets.build.shape_optima`): multi-start MINPACK
  Levenberg-Marquardt with a central-difference Jacobian; every evaluation is a forward one
  (``4K`` per Jacobian);
- dataset v1 (:func:`contirob_gym.datasets.build_v1._optima`): :func:`contirob_gym.identify`
  from the straight rod and 8 random starts, with the analytic Jacobian; forward evaluations and
  Jacobians are counted apart, so that a protocol charges Jacobians at its own cost.

A task at ``K`` pays for the fits at every ``K' <= K`` of the dataset's config (the optimum at a
smaller ``K`` is a start of the next one). Synthetic tasks have no labels to pay for: their
coefficients are drawn, not fitted.

The measured costs are protocol data, ``contirob_gym/data/protocol3-label-costs.json`` (per
shape, so a sample can be re-measured). Build and check::

    python -m contirob_gym.protocols.protocol3.labels --build
    python -m contirob_gym.protocols.protocol3.labels --check --sample 20

``--check`` re-measures a seeded sample of shapes of every entry: on the platform that built the
file the counts must be equal; elsewhere a fit may stop one LM step earlier or later (the last
bits of a residual differ), so each shape's count must be within :data:`CHECK_RTOL` of the stored
one, and every refit must still land on the stored optimum.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "CHECK_RTOL",
    "LABEL_COSTS",
    "LabelCost",
    "check_label_costs",
    "label_cost",
    "load_label_costs",
    "main",
    "measure_label_cost",
]

#: The shipped label costs (protocol data; immutable once protocol 3 is published).
LABEL_COSTS = Path(__file__).resolve().parents[2] / "data" / "protocol3-label-costs.json"
#: Relative tolerance of a re-measured shape's count on another platform (see the module doc).
CHECK_RTOL = 0.05
#: Which (dataset, robot, K) the tasks of protocol 3 learn from (the synthetic ones: none).
_ENTRIES = (
    ("v0", "one_segment", 3),
    ("v0", "two_segment", 5),
    ("v1", "one_segment", 3),
    ("v1", "two_segment", 5),
    ("v1", "one_segment_helical", 3),
    ("v1", "two_segment_helical", 5),
)


@dataclass(frozen=True)
class LabelCost:
    """What the reference optima of one split cost.

    Attributes
    ----------
    dataset, robot, split : str
        Where the labels are.
    K : int
        Modes per axis of the labels (the fits at every smaller ``K`` of the config included).
    ids : ndarray of int, shape (N,)
        The shapes measured.
    forward : ndarray of int, shape (N,)
        Forward model evaluations per shape (v0: all of them, finite differences included).
    jacobians : ndarray of int, shape (N,)
        Analytic Jacobians per shape (v1; 0 for v0).
    coeff_deviation : float
        Largest ``|c_refit - c_stored|`` over the shapes, radians.
    fitness_deviation : float
        Largest ``|f_refit - f_stored| / f_stored`` over the shapes.
    seconds : float
        Wall time of the measurement.
    """

    dataset: str
    robot: str
    split: str
    K: int
    ids: np.ndarray
    forward: np.ndarray
    jacobians: np.ndarray
    coeff_deviation: float
    fitness_deviation: float
    seconds: float

    def evaluations(self, jacobian_cost: float) -> float:
        """Total cost in evaluations, a Jacobian charged ``jacobian_cost`` forward ones."""
        return float(self.forward.sum() + jacobian_cost * self.jacobians.sum())

    def per_target(self, jacobian_cost: float) -> float:
        """Mean cost per labelled shape, in evaluations."""
        return self.evaluations(jacobian_cost) / max(len(self.ids), 1)


def _config(dataset: str) -> Any:  # DatasetConfig or DatasetConfigV1
    from contirob_gym._config_io import resolve_config

    if dataset not in ("v0", "v1"):
        raise ValueError(f"dataset {dataset!r} has no fitted labels; valid: ['v0', 'v1']")
    path = resolve_config(dataset, "dataset")
    if dataset == "v0":
        from contirob_gym.datasets.build import load_config

        return load_config(path)
    from contirob_gym.datasets.build_v1 import load_config_v1

    return load_config_v1(path)


def _up_to(config: Any, K: int) -> Any:
    ks = [k for k in sorted(config.optimum.K) if k <= K]
    if K not in ks:
        raise ValueError(f"the dataset's optima are at K in {sorted(config.optimum.K)}, not {K}")
    return dataclasses.replace(config, optimum=dataclasses.replace(config.optimum, K=ks))


def measure_label_cost(
    dataset: str,
    robot: str,
    K: int,
    split: str = "train",
    *,
    indices: np.typing.ArrayLike | None = None,
    progress: bool = True,
) -> LabelCost:
    """Refit the stored optima of a split with counted evaluations (see the module doc).

    Parameters
    ----------
    dataset : {"v0", "v1"}
        Dataset version.
    robot : str
        Robot of the dataset.
    K : int
        Modes per axis of the labels.
    split : str
        Split of the labels (amortised methods learn from ``"train"``).
    indices : array_like of int, optional
        Rows of the split to measure (default: all).
    progress : bool
        Show a progress bar.

    Returns
    -------
    LabelCost

    Raises
    ------
    RuntimeError
        A refit that does not land on the stored optimum (the procedure is not the one that made
        the labels, or the platform differs beyond the dataset tolerances).
    """
    from tqdm import tqdm

    from contirob_gym.datasets import ROBOTS, SPLITS, load
    from contirob_gym.datasets.compare import TOLERANCES

    config = _up_to(_config(dataset), K)
    shapes = load(dataset, split=split, robot=robot)
    stored = shapes.optimum(K)
    rows = np.arange(len(shapes)) if indices is None else np.asarray(indices, dtype=np.int64)
    forward = np.zeros(len(rows), dtype=np.int64)
    jacobians = np.zeros(len(rows), dtype=np.int64)
    dc = df = 0.0
    start = time.perf_counter()
    desc = f"labels {dataset}/{robot}/{split} K={K}"
    for n, i in enumerate(tqdm(rows, desc=desc, disable=not progress, leave=False)):
        sid = int(shapes.ids[i])
        points, tcp = shapes.division_points[i], shapes.tcp[i]
        if dataset == "v0":
            from contirob_gym.datasets.build import shape_optima

            counts: dict[int, int] = {}
            key = [config.seed, ROBOTS.index(robot), SPLITS.index(split), sid]
            one = shape_optima(config, points, tcp, shapes.length, key, counts=counts)
            forward[n] = sum(counts.values())
            coeffs = np.asarray(one[f"optimum_k{K}/coeffs"])
            fitness = float(one[f"optimum_k{K}/fitness"])
        else:
            from contirob_gym.datasets.build_v1 import ROBOTS_V1, _optima

            key = [config.seed, list(ROBOTS_V1).index(robot), SPLITS.index(split), 0, sid]
            fit = _optima(config, points[None], tcp[None], shapes.length, key, False, counts=True)
            ks = config.optimum.K
            forward[n] = sum(int(fit[f"optimum_k{k}/forward"][0]) for k in ks)
            jacobians[n] = sum(int(fit[f"optimum_k{k}/jacobians"][0]) for k in ks)
            coeffs = fit[f"optimum_k{K}/coeffs"][0]
            fitness = float(fit[f"optimum_k{K}/fitness"][0])
        c_dev = float(np.max(np.abs(np.asarray(coeffs) - stored.coeffs[i])))
        f_dev = abs(fitness - float(stored.fitness[i])) / max(float(stored.fitness[i]), 1e-300)
        if c_dev > TOLERANCES.coeffs or f_dev > TOLERANCES.fitness:
            raise RuntimeError(
                f"{dataset}/{robot}/{split} shape {sid}: the refit lands {c_dev:.3g} rad and "
                f"{f_dev:.3g} (relative fitness) from the stored optimum at K={K}; the counted "
                "procedure is not the one that made the labels"
            )
        dc, df = max(dc, c_dev), max(df, f_dev)
    return LabelCost(
        dataset=dataset,
        robot=robot,
        split=split,
        K=int(K),
        ids=np.asarray(shapes.ids[rows], dtype=np.int64),
        forward=forward,
        jacobians=jacobians,
        coeff_deviation=dc,
        fitness_deviation=df,
        seconds=time.perf_counter() - start,
    )


def _entry_key(dataset: str, robot: str, K: int, split: str) -> str:
    return f"{dataset}/{robot}/K{K}/{split}"


def load_label_costs(path: str | Path = LABEL_COSTS) -> dict[str, LabelCost]:
    """The shipped label costs by ``"<dataset>/<robot>/K<K>/<split>"``.

    Raises
    ------
    FileNotFoundError
        The file has not been built (``python -m contirob_gym.protocols.protocol3.labels
        --build``).
    ValueError
        Its checksum does not match its entries.
    """
    data = json.loads(Path(path).read_text())
    body = json.dumps(data["entries"], sort_keys=True, separators=(",", ":"))
    if hashlib.sha256(body.encode()).hexdigest() != data["sha256"]:
        raise ValueError(f"{path}: the checksum does not match the entries (edited by hand?)")
    out = {}
    for key, e in data["entries"].items():
        out[key] = LabelCost(
            dataset=e["dataset"],
            robot=e["robot"],
            split=e["split"],
            K=e["K"],
            ids=np.asarray(e["ids"], dtype=np.int64),
            forward=np.asarray(e["forward"], dtype=np.int64),
            jacobians=np.asarray(e["jacobians"], dtype=np.int64),
            coeff_deviation=e["coeff_deviation"],
            fitness_deviation=e["fitness_deviation"],
            seconds=e["seconds"],
        )
    return out


def label_cost(dataset: str, robot: str, K: int, split: str = "train") -> LabelCost:
    """The shipped, measured label cost of one split (:func:`load_label_costs`)."""
    costs = load_label_costs()
    key = _entry_key(dataset, robot, K, split)
    if key not in costs:
        raise ValueError(f"no label cost for {key}; measured: {sorted(costs)}")
    return costs[key]


def build_label_costs(path: str | Path = LABEL_COSTS, progress: bool = True) -> dict:
    """Measure every entry's train split and write the file (its platform recorded)."""
    from contirob_gym._machine import fingerprint

    entries = {}
    for dataset, robot, K in _ENTRIES:
        cost = measure_label_cost(dataset, robot, K, "train", progress=progress)
        entries[_entry_key(dataset, robot, K, "train")] = {
            "dataset": dataset,
            "robot": robot,
            "split": "train",
            "K": K,
            "ids": cost.ids.tolist(),
            "forward": cost.forward.tolist(),
            "jacobians": cost.jacobians.tolist(),
            "coeff_deviation": cost.coeff_deviation,
            "fitness_deviation": cost.fitness_deviation,
            "seconds": round(cost.seconds, 1),
        }
        print(
            f"{dataset}/{robot} K={K}: {len(cost.ids)} shapes, {cost.forward.sum():,} forward "
            f"+ {cost.jacobians.sum():,} Jacobians in {cost.seconds:.0f} s "
            f"(refit within {cost.coeff_deviation:.1e} rad, {cost.fitness_deviation:.1e})",
            flush=True,
        )
    body = json.dumps(entries, sort_keys=True, separators=(",", ":"))
    data = {
        "what": "label costs of the reference optima (contirob_gym.protocols.protocol3.labels)",
        "command": "python -m contirob_gym.protocols.protocol3.labels --build",
        "platform": fingerprint(),
        "sha256": hashlib.sha256(body.encode()).hexdigest(),
        "entries": entries,
    }
    Path(path).write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")
    return data


def check_label_costs(
    path: str | Path = LABEL_COSTS, sample: int = 20, seed: int = 0, progress: bool = False
) -> list[str]:
    """Re-measure a seeded sample of every entry; the problems found (empty: all agree).

    Counts must be equal on the platform that built the file and within :data:`CHECK_RTOL`
    elsewhere (:mod:`contirob_gym._machine`); every refit must land on the stored optimum.
    """
    from contirob_gym._machine import fingerprint, same_platform

    data = json.loads(Path(path).read_text())
    exact = same_platform(data["platform"], fingerprint())
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    problems = []
    for key, cost in load_label_costs(path).items():
        picks = np.sort(rng.choice(len(cost.ids), size=min(sample, len(cost.ids)), replace=False))
        try:
            again = measure_label_cost(
                cost.dataset, cost.robot, cost.K, cost.split, indices=picks, progress=progress
            )
        except RuntimeError as exc:
            problems.append(f"{key}: {exc}")
            continue
        for name in ("forward", "jacobians"):
            old = getattr(cost, name)[picks]
            new = getattr(again, name)
            if exact:
                bad = np.nonzero(old != new)[0]
            else:
                bad = np.nonzero(np.abs(new - old) > CHECK_RTOL * np.maximum(old, 1))[0]
            for b in bad:
                problems.append(
                    f"{key} shape {int(cost.ids[picks[b]])}: {name} {int(new[b])} measured, "
                    f"{int(old[b])} stored"
                )
    return problems


def main(argv: list[str] | None = None) -> int:
    """``python -m contirob_gym.protocols.protocol3.labels --build | --check``."""
    parser = argparse.ArgumentParser(
        prog="python -m contirob_gym.protocols.protocol3.labels",
        description="Measure (--build) or re-measure a sample of (--check) the label costs.",
    )
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument("--build", action="store_true", help="measure every train split")
    group.add_argument("--check", action="store_true", help="re-measure a seeded sample")
    parser.add_argument("--sample", type=int, default=20, help="shapes per entry (--check)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the sample (--check)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    args = parser.parse_args(argv)
    if args.build:
        build_label_costs(progress=not args.no_progress)
        return 0
    problems = check_label_costs(sample=args.sample, seed=args.seed, progress=not args.no_progress)
    for p in problems:
        print(p, file=sys.stderr)
    print("label costs: " + ("ok" if not problems else f"{len(problems)} problems"))
    return 1 if problems else 0


if __name__ == "__main__":
    raise SystemExit(main())
