"""PPO on ``ContinuumTrack-v0``: training on the train trajectories and tracking with the policy.

``contirob train ppo-track --robot one_segment --out configs/tracking/ppo-one_segment.seed0.zip``
trains stable-baselines3's PPO (``MlpPolicy``) on the batched ``ContinuumTrack-v0`` vector env over
the robot's ``train`` trajectories of dataset v1 (one evaluation per frame) and writes the model,
its training curve (``.training.csv``: timesteps, mean episode return, median per-frame RMS
error in mm of recent episodes) and its cost (``.training.json``: wall time, timesteps, settings,
package versions, the model's SHA-256).

:func:`track_policy` runs a trained policy through a trajectory set the way
:func:`~contirob_gym.tracking.run.track` runs a tracker: one env step per frame (the policy's
action is its update, one evaluation), deterministic actions, every frame scored against the
noise-free truth. Under the ``noisy`` sensing variant the env draws its own reading each step
(seeded per trajectory), so the noise realisation differs from the other trackers' fixed
reading; its distribution is the same.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from contirob_gym._cli_text import doc_summary
from contirob_gym.datasets import TrajectorySet
from contirob_gym.tracking.run import SENSING, FrameRecords, Sensing, frame_records

if TYPE_CHECKING:
    from contirob_gym.learned.sb3 import PPOTrainSettings

__all__ = ["main", "track_policy", "train"]


def _env_kwargs(sensing: Sensing) -> dict:
    kw: dict = {}
    if sensing.noise:
        kw["sensor_noise"] = sensing.noise
    if sensing.mask is not None:
        kw["mask"] = sensing.mask_array()
    return kw


def train(
    robot: str,
    out: Path,
    *,
    dataset: str = "v1",
    K: int = 3,
    timesteps: int = 1_000_000,
    seed: int = 0,
    settings: PPOTrainSettings | None = None,
    progress: bool = True,
    trajectories: TrajectorySet | None = None,
) -> dict[str, Path]:
    """Train PPO on ``ContinuumTrack-v0`` over ``robot``'s train trajectories; returns the files.

    Parameters
    ----------
    robot : str
        Robot of the dataset.
    out : Path
        Model file (``.zip``); the curve and cost files are written beside it.
    dataset : str
        Dataset version with trajectories.
    K : int
        Modes per axis.
    timesteps : int
        Environment steps (frames) of training.
    seed : int
        Seed of the env stream and of the policy's initial weights.
    settings : PPOTrainSettings, optional
        SB3 keywords (default: those of the benchmark's PPO agent).
    progress : bool
        Show SB3's progress bar.
    trajectories : TrajectorySet, optional
        Train on these instead of the dataset's train trajectories (tests, custom sets).
    """
    import dataclasses

    import contirob_gym  # noqa: F401  (registers the envs)
    from contirob_gym import datasets
    from contirob_gym.learned import sb3

    t = dataclasses.replace(settings or sb3.PPOTrainSettings(), seed=int(seed))
    if trajectories is None:
        trajectories = datasets.load_trajectories(dataset, "train", robot)
    return sb3.train(
        t,
        "ContinuumTrack-v0",
        {"trajectories": trajectories, "K": K},
        out,
        what="ppo-track",
        task=None,
        timesteps=timesteps,
        metric=sb3.CurveMetric("rms_mm", at="step", window=5000),
        extra={"dataset": dataset, "robot": robot, "K": K, "length": trajectories.length},
        progress=progress,
    )


def track_policy(
    model_path: str | Path, trajectories: TrajectorySet, K: int, sensing: str | Sensing = "clean"
) -> FrameRecords:
    """Run a trained ``ContinuumTrack-v0`` policy through every trajectory (see the module).

    The model's ``.training.json`` must exist beside it and match its SHA-256 and ``K``.
    """
    from stable_baselines3 import PPO

    from contirob_gym.envs.continuum_track import ContinuumTrackEnv
    from contirob_gym.learned.records import file_sha256, record_path
    from contirob_gym.learned.torch_state import torch_threads

    model_path = Path(model_path)
    meta_path = record_path(model_path)
    meta = json.loads(meta_path.read_text())
    if meta["model_sha256"] != file_sha256(model_path):
        raise ValueError(f"{model_path} does not match the SHA-256 recorded in {meta_path.name}")
    if int(meta["K"]) != K:
        raise ValueError(f"{model_path} was trained at K={meta['K']}, asked K={K}")
    if isinstance(sensing, str):
        sensing = SENSING[sensing]
    n, t = len(trajectories), trajectories.n_frames
    coeffs = np.zeros((n, t, 2, K))
    fitness = np.zeros((n, t))
    mse1 = np.zeros((n, t))
    mse2 = np.zeros((n, t))
    wall = np.zeros((n, t))
    cpu = np.zeros((n, t))
    with torch_threads(1):
        model = PPO.load(model_path, device="cpu")
        env = ContinuumTrackEnv(trajectories=trajectories, K=K, **_env_kwargs(sensing))
        for i in range(n):
            obs, _ = env.reset(seed=i, options={"trajectory": i})
            for k in range(t):
                start, start_cpu = time.perf_counter(), time.process_time()
                action, _ = model.predict(obs, deterministic=True)
                obs, _, _, _, info = env.step(action)
                cpu[i, k] = time.process_time() - start_cpu
                wall[i, k] = time.perf_counter() - start
                coeffs[i, k] = np.reshape(info["coeffs"], (2, K))
                fitness[i, k], mse1[i, k], mse2[i, k] = info["fitness"], info["mse1"], info["mse2"]
        env.close()
    evals = np.ones((n, t), dtype=np.int64)
    return frame_records(trajectories, K, coeffs, fitness, mse1, mse2, evals, wall, cpu)


def main(argv: list[str] | None = None, prog: str = "contirob train ppo-track") -> int:
    """Command-line entry point of :func:`train`."""
    parser = argparse.ArgumentParser(prog=prog, description=doc_summary(__doc__))
    parser.add_argument("--robot", required=True, help="robot of the dataset, e.g. one_segment")
    parser.add_argument("--out", type=Path, required=True, help="model file (.zip) to write")
    parser.add_argument("--dataset", default="v1",
                        help="dataset version with trajectories (default v1)")  # fmt: skip
    parser.add_argument("--K", type=int, default=3,
                        help="Chebyshev modes per axis of the model (default 3)")  # fmt: skip
    parser.add_argument("--timesteps", type=int, default=1_000_000,
                        help="env steps of training (default 1,000,000)")  # fmt: skip
    parser.add_argument("--seed", type=int, default=0,
                        help="training seed: the policy's initialisation and the envs' resets "
                        "(default 0)")  # fmt: skip
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    args = parser.parse_args(argv)
    if not args.out.name.endswith(".zip"):
        print(f"{prog}: --out must name a .zip file, got {args.out}", file=sys.stderr)
        return 2
    files = train(args.robot, args.out, dataset=args.dataset, K=args.K, timesteps=args.timesteps,
                  seed=args.seed, progress=not args.no_progress)  # fmt: skip
    for what, path in files.items():
        print(f"wrote {what}: {path}")
    return 0
