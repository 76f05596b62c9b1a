"""``contirob bench env``: steps per second of ContinuumFit-v0, ContinuumTrack-v0, Pendulum-v1 and
the vector envs.

All figures are measured in one process, in ``--repeats`` interleaved passes, so that their
ratios hold even on a loaded machine; the reported rate of each is the median over the passes.
Targets (the env issue): the single env at least half Pendulum-v1's rate, and the 64-env vector
env at least 10x the single env's env-steps per second. The tracking env (skipped with
``--skip-track``) has the targets of its issue: the single env at least half Pendulum-v1's
rate, and the 64-env vector env at least 10x Pendulum-v1's (single-env) steps per second.
"""

from __future__ import annotations

import argparse
import statistics
import time

import gymnasium as gym
import numpy as np

import contirob_gym  # noqa: F401  (registers the envs)
from contirob_gym._cli_text import add_deprecated_alias, doc_summary

#: Used when the requested id's dataset is not built yet (same K, same per-step cost).
FALLBACK_ID = "ContinuumFitSynthetic-v0"
#: Synthetic trajectories of the tracking env when its dataset is not built yet: (n, T), K = 3
#: as the default dataset's (the step cost does not depend on the shapes).
TRACK_FALLBACK_SIZE = (16, 200)


def _single_rate(env: gym.Env, actions: np.ndarray) -> float:
    """Env steps per second over ``len(actions)`` steps (reset on episode end)."""
    step, reset = env.step, env.reset
    t0 = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = step(a)
        if terminated or truncated:
            reset()
    return len(actions) / (time.perf_counter() - t0)


def _vector_rate(env: gym.vector.VectorEnv, actions: np.ndarray) -> float:
    """Env steps per second (vector steps x num_envs) over ``len(actions)`` vector steps."""
    step = env.step
    t0 = time.perf_counter()
    for a in actions:
        step(a)
    return actions.shape[0] * actions.shape[1] / (time.perf_counter() - t0)


def _make(env_id: str) -> tuple[str, gym.Env, str]:
    try:
        return env_id, gym.make(env_id), ""
    except ValueError as exc:  # dataset not built yet
        note = f"{env_id} unavailable ({exc}); measuring {FALLBACK_ID} (same K and step cost)"
        return FALLBACK_ID, gym.make(FALLBACK_ID), note


def _track_kwargs(env_id: str, seed: int) -> tuple[dict, str]:
    """Keywords for the tracking env: none when its dataset loads, else synthetic trajectories."""
    try:
        gym.make(env_id).close()
        return {}, ""
    except ValueError as exc:  # dataset not built yet
        from contirob_gym.datasets import synthetic_trajectories

        n, t = TRACK_FALLBACK_SIZE
        rng = np.random.default_rng(np.random.SeedSequence(seed))
        reason = str(exc).split(": ", 1)[0]  # "... dataset 'v1' (...), which cannot be loaded"
        note = f"{reason}; measuring synthetic_trajectories({n}, {t}, K=3) (same step cost)"
        return {"trajectories": synthetic_trajectories(n, t, 3, rng=rng)}, note


def main(argv: list[str] | None = None, prog: str = "contirob bench env") -> int:
    """Run the benchmark and print the rates and their ratios; returns 0 (1 if a target missed)."""
    parser = argparse.ArgumentParser(prog=prog, description=doc_summary(__doc__))
    parser.add_argument(
        "--env-id", default="ContinuumFit-v0", help="single env id (default: ContinuumFit-v0)"
    )
    parser.add_argument(
        "--steps", type=int, default=20000, help="single-env steps per pass (default: 20000)"
    )
    parser.add_argument(
        "--num-envs", type=int, default=64, help="sub-envs of the vector env (default: 64)"
    )
    parser.add_argument(
        "--vector-steps", type=int, default=1000, help="vector steps per pass (default: 1000)"
    )
    parser.add_argument(
        "--repeats",
        type=int,
        default=5,
        help="interleaved timing passes; the median is reported (default: 5)",
    )
    add_deprecated_alias(parser, "--rounds", "--repeats", dest="repeats", type=int)
    parser.add_argument(
        "--threads",
        type=int,
        nargs="+",
        default=[1, 2],
        help="thread counts of the vector kernel (default: 1 2)",
    )
    parser.add_argument(
        "--track-id",
        default="ContinuumTrack-v0",
        help="tracking env id (default: ContinuumTrack-v0)",
    )
    parser.add_argument("--skip-track", action="store_true", help="do not measure tracking")
    parser.add_argument(
        "--seed", type=int, default=0, help="seed of the resets and random actions (default: 0)"
    )
    parser.add_argument("--strict", action="store_true", help="exit 1 when a target is missed")
    args = parser.parse_args(argv)
    for name in ("steps", "num_envs", "vector_steps", "repeats"):
        if getattr(args, name) < 1:
            parser.error(f"--{name.replace('_', '-')} must be >= 1")

    env_id, env, note = _make(args.env_id)
    if note:
        print(f"note: {note}")
    pendulum = gym.make("Pendulum-v1")
    vectors = {
        t: gym.make_vec(
            env_id,
            num_envs=args.num_envs,
            vectorization_mode="vector_entry_point",
            num_threads=t,
        )
        for t in args.threads
    }
    rng = np.random.default_rng(np.random.SeedSequence(args.seed))
    env.reset(seed=args.seed)
    pendulum.reset(seed=args.seed)
    single_shape = env.action_space.shape
    vec_shape = next(iter(vectors.values())).action_space.shape
    assert single_shape is not None and vec_shape is not None  # (Box spaces)
    single_actions = rng.uniform(-1, 1, (args.steps, *single_shape)).astype(np.float32)
    pend_actions = rng.uniform(-2, 2, (args.steps, 1)).astype(np.float32)
    vec_actions = rng.uniform(-1, 1, (args.vector_steps, *vec_shape)).astype(np.float32)
    track = None
    track_vectors: dict[int, gym.vector.VectorEnv] = {}
    if not args.skip_track:
        track_kwargs, track_note = _track_kwargs(args.track_id, args.seed)
        if track_note:
            print(f"note: {track_note}")
        track = gym.make(args.track_id, **track_kwargs)
        track_vectors = {
            t: gym.make_vec(
                args.track_id,
                num_envs=args.num_envs,
                vectorization_mode="vector_entry_point",
                num_threads=t,
                **track_kwargs,
            )
            for t in args.threads
        }
        track.reset(seed=args.seed)
    for v in (*vectors.values(), *track_vectors.values()):
        v.reset(seed=args.seed)
        _vector_rate(v, vec_actions[:10])  # compile / warm up
    _single_rate(env, single_actions[:100])
    _single_rate(pendulum, pend_actions[:100])
    if track is not None:
        _single_rate(track, single_actions[:100])

    rates: dict[str, list[float]] = {"env": [], "pendulum": [], "track": []}
    rates.update({f"vector{t}": [] for t in vectors})
    rates.update({f"track_vector{t}": [] for t in track_vectors})
    for _ in range(args.repeats):
        rates["pendulum"].append(_single_rate(pendulum, pend_actions))
        rates["env"].append(_single_rate(env, single_actions))
        for t, v in vectors.items():
            rates[f"vector{t}"].append(_vector_rate(v, vec_actions))
        if track is not None:
            rates["track"].append(_single_rate(track, single_actions))
        for t, v in track_vectors.items():
            rates[f"track_vector{t}"].append(_vector_rate(v, vec_actions))
    med = {k: statistics.median(v) for k, v in rates.items() if v}

    print(f"{'what':<46} {'env-steps/s':>12}")
    print(f"{'Pendulum-v1 (gym.make)':<46} {med['pendulum']:>12,.0f}")
    print(f"{env_id + ' (gym.make)':<46} {med['env']:>12,.0f}")
    for t in vectors:
        label = f"{env_id} vector x{args.num_envs}, {t} thread(s)"
        print(f"{label:<46} {med[f'vector{t}']:>12,.0f}")
    ok = True
    ratio = med["env"] / med["pendulum"]
    hit = ratio >= 0.5
    ok &= hit
    print(f"single / Pendulum-v1: {ratio:.2f} (target >= 0.5: {'met' if hit else 'MISSED'})")
    best = max(med[f"vector{t}"] for t in vectors)
    for t in vectors:
        r = med[f"vector{t}"] / med["env"]
        verdict = "met" if r >= 10 else "MISSED"
        print(f"vector ({t} thread(s)) / single: {r:.1f}x (target >= 10x: {verdict})")
    ok &= best / med["env"] >= 10
    if track is not None:
        ok &= _report_track(args, med, track_vectors)
    return 0 if ok or not args.strict else 1


def _report_track(
    args: argparse.Namespace, med: dict[str, float], track_vectors: dict[int, gym.vector.VectorEnv]
) -> bool:
    """Print the tracking env's rates and ratios; whether both of its targets are met."""
    tid = args.track_id
    print(f"{tid + ' (gym.make)':<46} {med['track']:>12,.0f}")
    for t in track_vectors:
        label = f"{tid} vector x{args.num_envs}, {t} thread(s)"
        print(f"{label:<46} {med[f'track_vector{t}']:>12,.0f}")
    ratio = med["track"] / med["pendulum"]
    ok = ratio >= 0.5
    print(f"{tid} single / Pendulum-v1: {ratio:.2f} (target >= 0.5: {'met' if ok else 'MISSED'})")
    best = 0.0
    for t in track_vectors:
        r = med[f"track_vector{t}"] / med["pendulum"]
        best = max(best, r)
        verdict = "met" if r >= 10 else "MISSED"
        single = med[f"track_vector{t}"] / med["track"]
        print(
            f"{tid} vector ({t} thread(s)) / Pendulum-v1: {r:.1f}x (target >= 10x: {verdict}); "
            f"/ single: {single:.1f}x"
        )
    return ok and best >= 10
