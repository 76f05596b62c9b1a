"""``track``: run a tracker through every trajectory of a set, frame by frame, and record it.

Sensing variants (:data:`SENSING`), always scored against the noise-free frame (the true
``MSE1 + MSE2`` over all eight division points and the TCP vector):

============  =====================================================================================
name          what the tracker is given per frame
============  =====================================================================================
``clean``     the eight division points and the TCP vector
``noisy``     the points plus ``N(0, (0.01 L)^2)`` noise per coordinate (TCP exact), one fixed draw
              per frame, seeded by ``crc32("track/noisy/<robot>/<split>/<trajectory id>")``
``sparse``    tip pose plus two intermediate points, as electromagnetic trackers give: the points at
              ``s = 3L/8, 6L/8, L`` and the TCP vector (the others are NaN)
``fewer``     every other division point, ``s = L/4, L/2, 3L/4, L``, and the TCP vector
============  =====================================================================================
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from contirob_gym.datasets import TrajectorySet
from contirob_gym.kinematics import N_DIVISIONS, evaluate
from contirob_gym.tasks import Sensing as TaskSensing
from contirob_gym.tracking.trackers import Tracker

__all__ = ["SENSING", "FrameRecords", "Sensing", "track"]


@dataclass(frozen=True)
class Sensing:
    """A sensing variant: which division points are sensed and the point noise (fraction of L).

    A name for the sensing contract of :class:`contirob_gym.tasks.Sensing`, which
    :meth:`contract` builds for one robot (the readings of :func:`sensed_frames` are its).
    """

    name: str
    mask: tuple[bool, ...] | None = None
    noise: float = 0.0

    def mask_array(self) -> np.ndarray | None:
        """The mask as a bool array (8,), or ``None`` when every point is sensed."""
        return None if self.mask is None else np.array(self.mask, dtype=bool)

    def contract(self, robot: str) -> TaskSensing:
        """The sensing contract of this variant on ``robot``'s trajectories: its sensed points
        and, when noisy, one fixed draw per trajectory seeded by
        ``crc32("track/<name>/<robot>/<split>/<trajectory id>")`` (``"per-target"``)."""
        sensed = tuple(range(N_DIVISIONS)) if self.mask is None else tuple(
            i for i, m in enumerate(self.mask) if m
        )  # fmt: skip
        if self.noise == 0.0:
            return TaskSensing(sensed)
        return TaskSensing(sensed, self.noise, "per-target", f"track/{self.name}/{robot}")


def _mask(indices: tuple[int, ...]) -> tuple[bool, ...]:
    return tuple(i in indices for i in range(N_DIVISIONS))


#: The sensing variants by name (see the module docstring).
SENSING: dict[str, Sensing] = {
    "clean": Sensing("clean"),
    "noisy": Sensing("noisy", noise=0.01),
    "sparse": Sensing("sparse", mask=_mask((2, 5, 7))),
    "fewer": Sensing("fewer", mask=_mask((1, 3, 5, 7))),
}


@dataclass(frozen=True)
class FrameRecords:
    """Every frame a tracker processed (``F`` frames, trajectory-major).

    Attributes
    ----------
    trajectory : ndarray, shape (F,)
        Trajectory id of each frame.
    frame : ndarray, shape (F,)
        Frame index within its trajectory.
    kind : ndarray, shape (F,)
        Trajectory kind index (into the set's ``kinds``).
    fitness, mse1, mse2 : ndarray, shape (F,)
        True ``MSE1 + MSE2`` (against the noise-free frame) and its terms.
    optimum : ndarray, shape (F,)
        The frame's reference optimum fitness at ``K``.
    evaluations : ndarray, shape (F,)
        Model evaluations spent on the frame.
    wall : ndarray, shape (F,)
        Wall time of the tracker's update [s].
    reversal : ndarray, shape (F,)
        True where the tip's motion reverses (:func:`reversals`).
    coeffs : ndarray, shape (F, 2, K), or None
        The tracker's coefficients (``None`` for records read back from a raw file).
    cpu : ndarray, shape (F,), or None
        CPU time of the process during the tracker's update [s] (``time.process_time``: every
        thread of the process, not the time other processes take from the machine), ``None``
        where not recorded (raw files of version 1).
    """

    trajectory: np.ndarray
    frame: np.ndarray
    kind: np.ndarray
    fitness: np.ndarray
    mse1: np.ndarray
    mse2: np.ndarray
    optimum: np.ndarray
    evaluations: np.ndarray
    wall: np.ndarray
    reversal: np.ndarray
    coeffs: np.ndarray | None = None
    cpu: np.ndarray | None = None


def sensed_frames(
    trajectories: TrajectorySet, index: int, sensing: Sensing | TaskSensing
) -> np.ndarray:
    """The sensed division points of trajectory ``index``, shape (T, 8, 3) (NaN where unsensed).

    The reading of the sensing contract (:meth:`Sensing.contract` of a variant on the set's
    robot, or a :class:`contirob_gym.tasks.Sensing` itself): one fixed draw per trajectory.
    A ``"per-step"`` contract is refused (``ValueError``): a tracker is given fixed readings.
    """
    contract = sensing.contract(trajectories.robot) if isinstance(sensing, Sensing) else sensing
    if contract.model == "per-step":
        raise ValueError(
            f"tracking gives fixed readings per trajectory; a 'per-step' sensing ({contract.key}) "
            "cannot be honoured: use a 'per-target' one"
        )
    tid = str(int(trajectories.ids[index]))
    points = contract.read(
        trajectories.division_points[index], trajectories.length, trajectories.split, tid
    )
    if contract.partial:
        points[:, ~contract.mask] = np.nan
    return points


#: Frames on either side of a frame over which its direction change is measured.
REVERSAL_WINDOW = 3


def reversals(tip: np.ndarray, min_move: float = 2e-3, window: int = REVERSAL_WINDOW) -> np.ndarray:
    """Frames where the tip's motion reverses, bool (T,): see :class:`FrameRecords`.

    Frame ``k`` is a reversal when the tip displacements over ``[k - w, k]`` and ``[k, k + w]``
    (``w = window``) make an angle above 90 degrees and both exceed ``min_move`` [m]; of a run of
    consecutive such frames only the one where the two displacements' dot product is most
    negative (the sharpest, fastest turn) counts.
    """
    t, w = tip.shape[0], int(window)
    out = np.zeros(t, dtype=bool)
    if t < 2 * w + 1:
        return out
    before = tip[w:-w] - tip[: -2 * w]
    after = tip[2 * w :] - tip[w:-w]
    nb, na = np.linalg.norm(before, axis=-1), np.linalg.norm(after, axis=-1)
    dot = np.sum(before * after, axis=-1)
    turn = (dot < 0.0) & (nb > min_move) & (na > min_move)
    k = 0
    while k < turn.size:
        if turn[k]:
            end = k
            while end + 1 < turn.size and turn[end + 1]:
                end += 1
            out[w + k + int(np.argmin(dot[k : end + 1]))] = True
            k = end + 1
        else:
            k += 1
    return out


def track(
    tracker: Tracker,
    trajectories: TrajectorySet,
    K: int,
    sensing: str | Sensing = "clean",
    *,
    progress: bool = False,
) -> FrameRecords:
    """Run ``tracker`` through every trajectory of ``trajectories`` and score every frame.

    Parameters
    ----------
    tracker : Tracker
    trajectories : TrajectorySet
    K : int
        Modes per axis (the set must hold reference optima at ``K``).
    sensing : str or Sensing or contirob_gym.tasks.Sensing
        A name of :data:`SENSING`, a :class:`Sensing` variant, or a sensing contract (for
        example a task's, ``get_task("sparse").sensing``; a ``"per-step"`` one is refused).
    progress : bool
        Show a tqdm bar over the trajectories.

    Returns
    -------
    FrameRecords
    """
    from tqdm import tqdm

    if isinstance(sensing, str):
        if sensing not in SENSING:
            raise ValueError(f"unknown sensing {sensing!r}; valid: {list(SENSING)}")
        sensing = SENSING[sensing]
    if not isinstance(sensing, Sensing | TaskSensing):
        raise ValueError(f"sensing must be a variant name or a Sensing, got {sensing!r}")
    if not isinstance(tracker, Tracker):
        raise ValueError(f"tracker must be a Tracker, got {type(tracker).__name__}")
    trajectories.optimum(K)  # fail early, before tracking, without an optimum at K
    contract = sensing.contract(trajectories.robot) if isinstance(sensing, Sensing) else sensing
    mask = contract.mask if contract.partial else None
    n, t = len(trajectories), trajectories.n_frames
    coeffs = np.zeros((n, t, 2, K))
    evals = np.zeros((n, t), dtype=np.int64)
    wall = np.zeros((n, t))
    cpu = np.zeros((n, t))
    for i in tqdm(range(n), desc=tracker.label, disable=not progress, unit="trajectory"):
        sensed = sensed_frames(trajectories, i, sensing)
        tcp = np.asarray(trajectories.tcp[i], dtype=np.float64)
        tracker.reset(trajectories.length, K)
        for k in range(t):
            start, start_cpu = time.perf_counter(), time.process_time()
            coeffs[i, k] = tracker.update(sensed[k], tcp[k], mask)
            cpu[i, k] = time.process_time() - start_cpu
            wall[i, k] = time.perf_counter() - start
            evals[i, k] = tracker.evaluations
    ev = evaluate(coeffs, trajectories.division_points, trajectories.tcp, trajectories.length, K=K)
    return frame_records(
        trajectories, K, coeffs, ev.mse1 + ev.mse2, ev.mse1, ev.mse2, evals, wall, cpu
    )


def frame_records(
    trajectories: TrajectorySet,
    K: int,
    coeffs: np.ndarray,
    fitness: np.ndarray,
    mse1: np.ndarray,
    mse2: np.ndarray,
    evals: np.ndarray,
    wall: np.ndarray,
    cpu: np.ndarray | None = None,
) -> FrameRecords:
    """:class:`FrameRecords` of per-frame results shaped ``(n, T, ...)`` on ``trajectories``
    (the frame bookkeeping, the optima at ``K`` and the tip reversals added)."""
    n, t = len(trajectories), trajectories.n_frames
    tips = trajectories.division_points[:, :, -1]
    kind = trajectories.inputs.get("kind", np.zeros(n, dtype=np.int64))
    return FrameRecords(
        trajectory=np.repeat(np.asarray(trajectories.ids), t),
        frame=np.tile(np.arange(t), n),
        kind=np.repeat(np.asarray(kind), t),
        fitness=np.reshape(fitness, -1),
        mse1=np.reshape(mse1, -1),
        mse2=np.reshape(mse2, -1),
        optimum=np.asarray(trajectories.optimum(K).fitness).reshape(-1),
        evaluations=np.reshape(evals, -1),
        wall=np.reshape(wall, -1),
        reversal=np.concatenate([reversals(tip) for tip in tips]),
        coeffs=np.reshape(coeffs, (n * t, 2, K)),
        cpu=None if cpu is None else np.reshape(cpu, -1),
    )
