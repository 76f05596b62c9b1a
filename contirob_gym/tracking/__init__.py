"""Shape tracking: identify the coefficients of every frame of a moving robot, in real time.

A *tracker* sees the frames of one closed-loop trajectory
(:class:`~contirob_gym.datasets.TrajectorySet`) one at a time, as a sensor would deliver them at
50 Hz, and returns the Chebyshev coefficients of each frame before the next one arrives. It may
keep state between frames (a warm start) and spends model evaluations on each frame, counted as
in benchmark protocol 2 (a Jacobian costs :data:`~contirob_gym.kinematics.JACOBIAN_COST`).

- :mod:`contirob_gym.tracking.trackers`: the baselines (warm-started Gauss-Newton with a
  per-frame budget, :func:`contirob_gym.identify` from scratch, nearest train frame, the straight
  rod);
- :mod:`contirob_gym.tracking.run`: :func:`track` runs a tracker through a trajectory set under
  a sensing variant and records every frame, scored against the noise-free truth;
- :mod:`contirob_gym.tracking.metrics`: the tracking metrics (per-frame fitness and RMS error in
  mm, share of frames solved, frames until first solved, lock through direction changes, wall
  and CPU time per update);
- :mod:`contirob_gym.tracking.filters`: the temporal filters (iterated EKF, fixed-lag smoother)
  with the learned prior, and their tuning on train;
- :mod:`contirob_gym.tracking.floor`: the estimation floor of a sensing variant (Cramer-Rao
  bounds: constrained, Bayesian with the learned prior, posterior under the filters' model);
- :mod:`contirob_gym.tracking.board`: ``contirob track``, the leaderboards (version 1
  ``leaderboards/tracking.md``, version 2 ``leaderboards/tracking-v2.md``).
"""

from __future__ import annotations

from contirob_gym.tracking.metrics import SOLVED_FRACTION, TrackingScores, score_frames
from contirob_gym.tracking.run import SENSING, FrameRecords, Sensing, track
from contirob_gym.tracking.trackers import (
    TRACKERS,
    IdentifyTracker,
    NearestFrameTracker,
    RegressorTracker,
    StraightTracker,
    Tracker,
    WarmGaussNewton,
    make_tracker,
)

__all__ = [
    "SENSING",
    "SOLVED_FRACTION",
    "TRACKERS",
    "FrameRecords",
    "IdentifyTracker",
    "NearestFrameTracker",
    "RegressorTracker",
    "Sensing",
    "StraightTracker",
    "Tracker",
    "TrackingScores",
    "WarmGaussNewton",
    "make_tracker",
    "score_frames",
    "track",
]
