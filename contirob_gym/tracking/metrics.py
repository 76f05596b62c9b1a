"""Tracking metrics of a tracker's :class:`~contirob_gym.tracking.run.FrameRecords`.

- per-frame true fitness ``MSE1 + MSE2``: mean and 95th percentile;
- RMS backbone error ``sqrt(MSE1) L`` in mm (the root-mean-square distance of the eight division
  points from the noise-free frame's): mean and 95th percentile;
- share of frames *solved*: RMS error at most :data:`SOLVED_FRACTION` of ``L`` (0.5 %);
- frames until first solved: median over trajectories (trajectories never solved count as their
  length), and the share of trajectories that are ever solved;
- lock through direction changes: of the frames where the tip's motion reverses, after the
  trajectory's first solved frame, the share that are solved;
- gap to the optimum: median of ``fitness / reference optimum`` over the frames;
- cost: evaluations per frame (mean), wall time per update (mean and 99th percentile, in
  microseconds) and the share of one core it takes at the 50 Hz frame rate (mean wall time x 50);
  where recorded, the same of the CPU time per update (``time.process_time``), which other
  processes loading the machine do not inflate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from contirob_gym.datasets import FRAME_DT
from contirob_gym.scoring import SOLVED
from contirob_gym.tracking.run import FrameRecords

__all__ = ["FRAME_RATE", "SOLVED_FRACTION", "TrackingScores", "score_frames"]

#: RMS backbone error, as a fraction of ``L``, at or below which a frame counts as solved: the
#: benchmark's one "solved" rule (:data:`contirob_gym.scoring.SOLVED`).
SOLVED_FRACTION = SOLVED
#: Frame rate of the trajectories [Hz] (``1 / FRAME_DT``).
FRAME_RATE = 1.0 / FRAME_DT


@dataclass(frozen=True)
class TrackingScores:
    """Scores of one tracker on one trajectory set (see the module docstring for each)."""

    frames: int
    trajectories: int
    mean_fitness: float
    p95_fitness: float
    mean_rms_mm: float
    p95_rms_mm: float
    solved: float
    first_solved: float
    ever_solved: float
    lock_at_reversals: float
    reversals: int
    gap: float
    evaluations: float
    wall_mean_us: float
    wall_p99_us: float
    core_share: float
    cpu_mean_us: float = float("nan")
    cpu_p99_us: float = float("nan")
    cpu_core_share: float = float("nan")


def score_frames(records: FrameRecords, length: float) -> TrackingScores:
    """Tracking scores of ``records`` for a robot of length ``length`` [m]."""
    rms = np.sqrt(np.maximum(records.mse1, 0.0))  # in units of L
    solved = rms <= SOLVED_FRACTION
    firsts, lock, n_rev = [], [], 0
    trajectories = np.unique(records.trajectory)
    for tid in trajectories:
        sel = records.trajectory == tid
        hit = np.flatnonzero(solved[sel])
        n_frames = int(sel.sum())
        first = int(hit[0]) if hit.size else n_frames
        firsts.append(first)
        rev = np.flatnonzero(records.reversal[sel])
        rev = rev[rev > first]
        n_rev += rev.size
        lock.extend(solved[sel][rev].tolist())
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = records.fitness / records.optimum
    return TrackingScores(
        frames=int(records.fitness.size),
        trajectories=int(trajectories.size),
        mean_fitness=float(np.mean(records.fitness)),
        p95_fitness=float(np.quantile(records.fitness, 0.95)),
        mean_rms_mm=float(np.mean(rms) * length * 1e3),
        p95_rms_mm=float(np.quantile(rms, 0.95) * length * 1e3),
        solved=float(np.mean(solved)),
        first_solved=float(np.median(firsts)),
        ever_solved=float(np.mean([f < n for f, n in zip(firsts, _lengths(records), strict=True)])),
        lock_at_reversals=float(np.mean(lock)) if lock else float("nan"),
        reversals=int(n_rev),
        gap=float(np.median(ratio[np.isfinite(ratio)])) if np.isfinite(ratio).any() else np.nan,
        evaluations=float(np.mean(records.evaluations)),
        wall_mean_us=float(np.mean(records.wall) * 1e6),
        wall_p99_us=float(np.quantile(records.wall, 0.99) * 1e6),
        core_share=float(np.mean(records.wall) * FRAME_RATE),
        **_cpu(records.cpu),
    )


def _cpu(cpu: np.ndarray | None) -> dict[str, float]:
    if cpu is None:
        return {}
    return {
        "cpu_mean_us": float(np.mean(cpu) * 1e6),
        "cpu_p99_us": float(np.quantile(cpu, 0.99) * 1e6),
        "cpu_core_share": float(np.mean(cpu) * FRAME_RATE),
    }


def _lengths(records: FrameRecords) -> list[int]:
    return [int(np.sum(records.trajectory == t)) for t in np.unique(records.trajectory)]
