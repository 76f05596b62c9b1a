"""ContinuumTrackEnv and its vector env: checkers, frames, rewards, warm start, masks, noise."""

from __future__ import annotations

import ast
import inspect
import re
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import contirob_gym.datasets as datasets
from contirob_gym.datasets import Optimum, TrajectorySet, synthetic_trajectories
from contirob_gym.envs import (
    ENV_IDS,
    TRACK_ENV_IDS,
    TRACK_VARIANTS,
    ContinuumTrackEnv,
    ContinuumTrackVectorEnv,
    continuum_track,
)
from contirob_gym.envs._testing import assert_same
from contirob_gym.kinematics import division_poses, evaluate
from tests._vector_helpers import compare_with_sync

L = 0.25
ZERO = np.zeros(6, np.float32)
MASK = np.array([True, False, True, True, False, True, False, True])


def _trajectories(n=4, n_frames=8, seed=0, **kwargs) -> TrajectorySet:
    return synthetic_trajectories(n, n_frames, 3, rng=np.random.default_rng(seed), **kwargs)


TS = _trajectories()  # 4 trajectories of 8 frames, L = 1
TS_SHORT = _trajectories(n=3, n_frames=4, seed=1, length=L)


def _hand_made(coeffs: np.ndarray, length: float = L, robot: str = "model") -> TrajectorySet:
    """A TrajectorySet built by hand from model coefficients ``(n, T, 2, 3)`` (optimum 0)."""
    n, t = coeffs.shape[:2]
    points, tcp = division_poses(coeffs, length)
    zeros, ones = np.zeros((n, t)), np.ones((n, t), int)
    opt = Optimum(fitness=zeros, mse1=zeros, mse2=zeros, coeffs=coeffs, hits=ones, starts=ones)
    return TrajectorySet(
        version="hand", robot=robot, split="test", length=length, dt=0.1,
        ids=np.arange(n) + 100, division_points=points, tcp=tcp, optima={3: opt},
    )  # fmt: skip


def _silent(fn, *args, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        return fn(*args, **kwargs)


def _make(env_id="ContinuumTrack-v0", trajectories=TS, **kwargs):
    return gym.make(env_id, trajectories=trajectories, **kwargs)


# ----------------------------------------------------------------------------- registry, docs


def test_ids_are_registered_next_to_the_fit_family():
    assert TRACK_ENV_IDS == ("ContinuumTrack-v0", "ContinuumTrack5-v0")
    assert not set(TRACK_ENV_IDS) & set(ENV_IDS)
    for env_id in TRACK_ENV_IDS:
        spec = gym.spec(env_id)
        assert spec.max_episode_steps is None  # the trajectory ends the episode
        assert spec.entry_point == "contirob_gym.envs.continuum_track:ContinuumTrackEnv"
        assert spec.vector_entry_point == ("contirob_gym.envs.track_vector:ContinuumTrackVectorEnv")
        assert spec.kwargs == TRACK_VARIANTS[env_id]
    assert _make("ContinuumTrack5-v0").unwrapped.config.evals_per_frame == 5


def test_manual_sections_arguments_and_observation_layout():
    doc = ContinuumTrackEnv.__doc__
    for section in ("Description", "Action Space", "Observation Space", "Rewards",
                    "Starting State", "Episode End", "Arguments", "Version History"):  # fmt: skip
        assert f"## {section}" in doc
    section = doc.split("## Arguments", 1)[1].split("##", 1)[0]
    rows = [r.strip() for r in section.splitlines() if r.strip().startswith("| `")]
    table = {c[0].strip("`"): c[2].strip("`") for c in
             ([x.strip() for x in r.strip("|").split("|")] for r in rows)}  # fmt: skip
    params = inspect.signature(ContinuumTrackEnv.__init__).parameters
    names = continuum_track.argument_names()
    assert list(table) == names
    for name in names:
        assert ast.literal_eval(table[name]) == params[name].default, name
    observation = doc.split("## Observation Space", 1)[1].split("##", 1)[0]
    starts = re.findall(r"^\s*\| (\d+(?: \+ 2K)?)", observation, re.MULTILINE)
    K = 3
    got = [sum(2 * K if t == "2K" else int(t) for t in s.split(" + ")) for s in starts]
    lay = continuum_track.obs_layout(K)
    assert got == [s.start for s in lay.values()]
    assert continuum_track.obs_size(K) == 69 == lay["progress"].stop


# ----------------------------------------------------------------------------- checkers


@pytest.mark.parametrize(
    ("env_id", "kwargs"),
    [
        ("ContinuumTrack-v0", {}),
        ("ContinuumTrack5-v0", {}),
        ("ContinuumTrack-v0", {"sensor_noise": 0.02, "mask": MASK}),
    ],
)
def test_checkers_are_silent(env_id, kwargs):
    env = _make(env_id, **kwargs)
    _silent(gym_check_env, env.unwrapped)
    _silent(sb3_check_env, _make(env_id, **kwargs), warn=True)
    env.close()


# ----------------------------------------------------------------------------- semantics


def _rollout(env, seed, n_steps=12):
    rng = np.random.default_rng(seed)
    obs, info = env.reset(seed=seed)
    out = [(obs, 0.0, info["fitness"])]
    for _ in range(n_steps):
        obs, reward, terminated, _, info = env.step(rng.uniform(-1, 1, 6).astype(np.float32))
        out.append((obs, reward, info["fitness"]))
        if terminated:
            obs, info = env.reset()
    return out


@pytest.mark.parametrize("kwargs", [{}, {"sensor_noise": 0.01, "evals_per_frame": 2}])
def test_same_seed_same_rollout(kwargs):
    a, b, c = (_rollout(_make(**kwargs), seed=s) for s in (7, 7, 8))
    for (oa, ra, fa), (ob, rb, fb) in zip(a, b, strict=True):
        assert np.array_equal(oa, ob) and ra == rb and fa == fb
    assert not all(np.array_equal(x[0], y[0]) for x, y in zip(a, c, strict=True))


def test_target_moves_on_after_evals_per_frame_steps():
    env = _make("ContinuumTrack5-v0")
    lay = continuum_track.obs_layout(3)
    obs, info = env.reset(seed=0, options={"trajectory": 2})
    assert info["frame"] == 0 and env.unwrapped.frame == 0
    shown = [obs[lay["target_points"]]]
    frames = []
    for _ in range(12):
        obs, _, _, _, info = env.step(ZERO)
        frames.append(info["frame"])
        shown.append(obs[lay["target_points"]])
    assert frames == [0] * 5 + [1] * 5 + [2] * 2  # the frame each step was scored against
    pts = TS.division_points[2].reshape(8, -1).astype(np.float32)
    # the observation returned by the 5th step already shows frame 1 (the next step's target)
    expect = [pts[0]] * 5 + [pts[1]] * 5 + [pts[2]] * 3
    for j, (got, want) in enumerate(zip(shown, expect, strict=True)):
        np.testing.assert_array_equal(got, want, err_msg=f"observation {j}")
    assert info["evaluations"] == 12 and info["time"] == pytest.approx(2 * TS.dt)


def test_reward_is_minus_the_fitness_of_the_current_frame():
    env = _make(trajectories=TS_SHORT, evals_per_frame=2)
    inner = env.unwrapped
    lay = continuum_track.obs_layout(3)
    rng = np.random.default_rng(3)
    _, info = env.reset(seed=3)
    k = info["trajectory_index"]
    for _ in range(8):
        obs, reward, _, _, info = env.step(rng.uniform(-1, 1, 6))
        f = info["frame"]
        ref = evaluate(info["coeffs"], TS_SHORT.division_points[k, f], TS_SHORT.tcp[k, f], L)
        assert reward == -(info["mse1"] + info["mse2"])
        assert reward == pytest.approx(-ref.fitness, rel=1e-12, abs=1e-15)
        assert info["fitness"] == info["mse1"] + info["mse2"]  # noise-free, unmasked
        assert info["rms_mm"] == pytest.approx(1000 * L * np.sqrt(ref.mse1), rel=1e-12)
        assert info["solved"] == (np.sqrt(ref.mse1) <= 0.005)
        assert info["optimum"] == TS_SHORT.optimum(3).fitness[k, f] == 0.0
        assert info["trajectory_id"] == str(TS_SHORT.ids[k])
        # the observation: the shown frame, the box-scaled coefficients and their residual
        s = inner.frame
        shown = evaluate(info["coeffs"], TS_SHORT.division_points[k, s], TS_SHORT.tcp[k, s], L)
        np.testing.assert_allclose(
            obs[lay["target_points"]], TS_SHORT.division_points[k, s].reshape(-1) / L, atol=1e-7
        )
        np.testing.assert_allclose(obs[lay["target_tcp"]], TS_SHORT.tcp[k, s], atol=1e-7)
        np.testing.assert_allclose(obs[lay["coeffs"]], info["coeffs"] / (2 * np.pi), atol=1e-7)
        residual = np.concatenate([obs[lay["residual_points"]], obs[lay["residual_tcp"]]])
        np.testing.assert_allclose(residual, shown.residuals, atol=1e-6)
        assert np.all(obs[lay["mask"]] == 1)
    assert info["evaluations"] == 8 and obs[lay["progress"]][0] == 1.0


def test_holding_the_true_coefficients_scores_zero_and_warm_starts_track():
    slow = _trajectories(n=2, n_frames=5, seed=4, max_rate=0.05)
    env = _make(trajectories=slow)
    true = slow.inputs["coeffs"]
    _, info = env.reset(seed=0, options={"trajectory": 1, "coeffs": true[1, 0]})
    assert info["fitness"] == 0.0
    _, reward, _, _, info = env.step(ZERO)
    assert reward == 0.0 and info["frame"] == 0 and info["solved"]
    # warm start: the frame-0 coefficients carry over and stay close to the slow frame 1
    _, reward, _, _, info = env.step(ZERO)
    assert info["frame"] == 1 and 0.0 < info["fitness"] < 1e-5 and info["solved"]
    np.testing.assert_array_equal(info["coeffs"], true[1, 0].reshape(-1))
    # from the straight rod the same frame is far off
    env.reset(seed=0, options={"trajectory": 1})
    env.step(ZERO)
    assert env.step(ZERO)[4]["fitness"] > 1e3 * info["fitness"]


def test_episode_is_every_frame_times_evals_per_frame_and_terminates():
    for epf in (1, 3):
        env = _make(trajectories=TS_SHORT, evals_per_frame=epf)
        env.reset(seed=1)
        n, terminated = 0, False
        while not terminated:
            _, _, terminated, truncated, info = env.step(ZERO)
            n += 1
            assert not truncated
        assert n == TS_SHORT.n_frames * epf == info["evaluations"]
        assert info["frame"] == TS_SHORT.n_frames - 1
    with pytest.warns(UserWarning, match="after the episode terminated"):
        obs, _, terminated, _, info = env.step(ZERO)
    assert terminated and info["frame"] == TS_SHORT.n_frames - 1
    assert env.observation_space.contains(obs)
    limited = _make(trajectories=TS_SHORT, max_episode_steps=2)
    limited.reset(seed=0)
    limited.step(ZERO)
    assert limited.step(ZERO)[3]  # a TimeLimit from gym.make truncates as usual


def test_mask_hides_points_and_the_reward_averages_the_sensed_ones():
    rng = np.random.default_rng(5)
    coeffs = rng.uniform(-1, 1, (2, 3, 2, 3))
    base = _hand_made(coeffs)
    env = _make(trajectories=base, mask=MASK)
    lay = continuum_track.obs_layout(3)
    start = np.full(6, 0.3)
    obs0, _ = env.reset(seed=0, options={"trajectory": 0, "coeffs": start})
    hidden = np.repeat(~MASK, 3)
    assert np.all(obs0[lay["target_points"]][hidden] == 0)
    assert np.all(obs0[lay["residual_points"]][hidden] == 0)
    assert np.any(obs0[lay["target_points"]][~hidden] != 0)
    np.testing.assert_array_equal(obs0[lay["mask"]], MASK.astype(np.float32))
    obs, reward, _, _, info = env.step(ZERO)
    ref = evaluate(start, base.division_points[0, 0], base.tcp[0, 0], L)
    sq = np.sum((ref.points - base.division_points[0, 0]) ** 2, axis=1)[MASK]
    assert info["mse1"] == pytest.approx(np.mean(sq) / L**2, rel=1e-12)  # the sensed mean
    assert reward == -(info["mse1"] + info["mse2"])
    assert info["fitness"] == pytest.approx(ref.fitness, rel=1e-12)  # the whole shape
    # moving the unsensed points changes the truth in info, not what the agent sees or earns
    points = np.array(base.division_points)
    points[:, :, ~MASK] += 0.05 * L
    moved = TrajectorySet(**{**base.__dict__, "division_points": points})
    env2 = _make(trajectories=moved, mask=MASK)
    obs2, _ = env2.reset(seed=0, options={"trajectory": 0, "coeffs": start})
    obs2b, reward2, _, _, info2 = env2.step(ZERO)
    assert np.array_equal(obs0, obs2) and np.array_equal(obs, obs2b) and reward2 == reward
    assert info2["fitness"] != info["fitness"]


def test_noisy_rewards_see_the_reading_and_info_the_true_frame():
    sigma = 0.02
    env = _make(trajectories=TS_SHORT, sensor_noise=sigma, evals_per_frame=4)
    lay = continuum_track.obs_layout(3)
    obs, _ = env.reset(seed=2, options={"trajectory": 0})
    readings = [obs[lay["target_points"]]]
    excess = []
    rng = np.random.default_rng(0)
    for j in range(1, 3 * 4):
        obs, reward, _, _, info = env.step(rng.uniform(-0.2, 0.2, 6))
        f = info["frame"]
        truth = evaluate(info["coeffs"], TS_SHORT.division_points[0, f], TS_SHORT.tcp[0, f], L)
        assert info["fitness"] == pytest.approx(truth.fitness, rel=1e-12)
        assert reward == -(info["mse1"] + info["mse2"]) and info["mse2"] == truth.mse2
        if j % 4:  # the target did not move on: the observation shows the scored reading
            seen = obs[lay["target_points"]].astype(np.float64).reshape(8, 3) * L
            m1 = np.mean(np.sum((truth.points - seen) ** 2, axis=1)) / L**2
            assert info["mse1"] == pytest.approx(m1, rel=1e-4)
        excess.append(info["mse1"] - truth.mse1)
        readings.append(obs[lay["target_points"]])
    assert len({r.tobytes() for r in readings}) == len(readings)  # fresh readings every step
    assert np.std(np.diff(np.asarray(readings, np.float64), axis=0)[:3]) == pytest.approx(
        np.sqrt(2) * sigma, rel=0.35
    )
    assert np.any(np.asarray(excess) != 0)


def test_box_default_and_clipping(fake_v0):
    assert np.all(_make().unwrapped.box == 2 * np.pi)  # synthetic robot: the wide box
    robot = _hand_made(np.zeros((1, 2, 2, 3)), robot="one_segment")
    env = _make(trajectories=robot)
    assert np.all(env.unwrapped.box == 2 * np.pi)  # a hand-made set: no train split to derive from
    env = _make(box=0.5, max_step=0.3)
    env.reset(seed=0)
    for _ in range(3):
        _, _, _, _, info = env.step(np.array([1, -1, 1, 0, 0, 0], np.float32))
    np.testing.assert_allclose(info["coeffs"], [0.5, -0.5, 0.5, 0, 0, 0])
    assert np.array_equal(_make(box=np.arange(1, 7)).unwrapped.box, np.arange(1.0, 7.0))


def test_optimum_is_omitted_without_one_at_k():
    env = _make(K=2)
    _, info = env.reset(seed=0)
    assert "optimum" not in info and info["coeffs"].shape == (4,)
    assert env.observation_space.shape == (67,)
    assert "optimum" not in env.step(np.zeros(4, np.float32))[4]


# ----------------------------------------------------------------------------- bad input


def test_invalid_arguments_raise_clear_value_errors():
    bad = [
        ({"evals_per_frame": 0}, "evals_per_frame must be an integer >= 1"),
        ({"evals_per_frame": 1.5}, "evals_per_frame must be an integer >= 1"),
        ({"K": 0}, "K must be an integer >= 1"),
        ({"mask": np.ones(7, bool)}, r"mask must have shape \(8,\)"),
        ({"mask": np.ones(8, int)}, "mask must be a boolean array"),
        ({"mask": np.zeros(8, bool)}, "at least one division point"),
        ({"sensor_noise": 0.5}, "sensor_noise"),
        ({"max_step": 0.0}, "max_step must be > 0"),
        ({"box": -1.0}, "box half-widths must be finite and > 0"),
        ({"box": np.ones(5)}, r"box must be a number or half-widths of shape \(6,\)"),
        ({"render_mode": "ansi"}, "render_mode"),
        ({"noise": 0.1}, r"unknown ContinuumTrackEnv argument\(s\) \['noise'\].*'sensor_noise'"),
    ]
    for kwargs, match in bad:
        with pytest.raises(ValueError, match=match):
            ContinuumTrackEnv(trajectories=TS, **kwargs)
    for wrong in (TS.frames(), {"division_points": TS.division_points}, "v1"):
        with pytest.raises(ValueError, match=r"trajectories must be a contirob_gym\.datasets"):
            ContinuumTrackEnv(trajectories=wrong)
    env = _make()
    env.reset(seed=0)  # (gymnasium's passive checker cannot take a failing first reset)
    with pytest.raises(ValueError, match=r"unknown reset option\(s\) \['start'\]"):
        env.reset(options={"start": "zeros"})
    for k in (4, -1, 1.0, True):
        with pytest.raises(ValueError, match=r"must be an integer in \[0, 3\]"):
            env.reset(options={"trajectory": k})
    with pytest.raises(ValueError, match=r"must have shape \(6,\) or \(2, 3\)"):
        env.reset(options={"coeffs": np.zeros(5)})
    with pytest.raises(ValueError, match="must lie in the box"):
        env.reset(options={"coeffs": np.full(6, 7.0)})
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action must have shape \(6,\)"):
        env.step(np.zeros(5))
    with pytest.raises(ValueError, match=r"action\[2\] must be in \[-1, 1\]"):
        env.step(np.array([0, 0, 2.0, 0, 0, 0]))
    with pytest.raises(ValueError, match="must be real numbers"):
        env.step(np.zeros(6, complex))
    assert env.step(ZERO)[4]["evaluations"] == 1  # the rejected actions changed nothing


def test_the_default_dataset_fails_naming_it_when_absent(tmp_path):
    with datasets.use_data_dir(tmp_path):  # an install without dataset v1
        with pytest.raises(ValueError, match=r"dataset 'v1' \(one_segment/train\).*unknown "
                           r"dataset version 'v1'.*synthetic_trajectories"):  # fmt: skip
            gym.make("ContinuumTrack-v0")


# ----------------------------------------------------------------------------- rendering


def test_rgb_array_frames_and_a_recorded_video(tmp_path):
    from contirob_gym.envs import rendering

    env = _make(trajectories=TS_SHORT, render_mode="rgb_array", sensor_noise=0.01, mask=MASK)
    env.reset(seed=0)
    first = env.render()
    assert first.dtype == np.uint8 and first.shape == (*rendering.FRAME_SIZE[::-1], 3)
    env.step(ZERO)
    assert not np.array_equal(first, env.render())  # the target (and the title) moved
    env.close()
    video = gym.wrappers.RecordVideo(
        _make(trajectories=TS_SHORT, render_mode="rgb_array"),
        str(tmp_path / "video"), episode_trigger=lambda e: e == 0, disable_logger=True,
    )  # fmt: skip
    video.reset(seed=0)
    terminated = False
    while not terminated:
        terminated = video.step(np.full(6, 0.5, np.float32))[2]
    video.close()
    files = list((tmp_path / "video").glob("*.mp4"))
    assert len(files) == 1 and files[0].stat().st_size > 0


# ----------------------------------------------------------------------------- vector env


@pytest.mark.parametrize(
    ("env_id", "kwargs"),
    [
        ("ContinuumTrack-v0", {"trajectories": TS_SHORT}),
        ("ContinuumTrack5-v0", {"trajectories": TS_SHORT}),
        (
            "ContinuumTrack-v0",
            {"trajectories": TS, "sensor_noise": 0.01, "mask": MASK, "evals_per_frame": 2},
        ),
        ("ContinuumTrack-v0", {"trajectories": TS_SHORT, "max_episode_steps": 3}),
        ("ContinuumTrack-v0", {"trajectories": TS_SHORT, "start": "optimum"}),
    ],
)
def test_vector_env_matches_sync_vector_env(env_id, kwargs):
    terminations, truncations = compare_with_sync(
        env_id, ContinuumTrackVectorEnv, 4, 25, seed=5, **kwargs
    )
    assert terminations > 0 or truncations > 0  # autoresets happened
    if "max_episode_steps" in kwargs:
        assert truncations > 0


def test_vector_env_resets_per_sub_env_options_and_reports_every_key():
    kwargs = {"num_envs": 4, "trajectories": TS}
    vec = gym.make_vec("ContinuumTrack-v0", vectorization_mode="vector_entry_point", **kwargs)
    sync = gym.make_vec("ContinuumTrack-v0", vectorization_mode="sync", **kwargs)
    assert_same(vec.reset(seed=0), sync.reset(seed=0), "reset")
    actions = np.full((4, 6), 0.5, np.float32)
    assert_same(vec.step(actions), sync.step(actions), "step")
    mask = np.array([True, False, True, False])
    out_v = vec.reset(options={"reset_mask": mask.copy(), "trajectory": 3})
    out_s = sync.reset(options={"reset_mask": mask.copy(), "trajectory": 3})
    assert_same(out_v, out_s, "masked reset")
    _, info = vec.reset(options={"trajectory": [0, 1, 2, 3]})
    assert list(info["trajectory_index"]) == [0, 1, 2, 3]
    _, rewards, _, _, info = vec.step(actions)
    assert list(info) == [n for key in continuum_track.INFO_KEYS for n in (key, f"_{key}")]
    assert info["_mse1"].all() and not info["_mse1"].flags.writeable
    np.testing.assert_array_equal(rewards, -(info["mse1"] + info["mse2"]))
    with pytest.raises(ValueError, match=r"must be one index or 4 indices"):
        vec.reset(options={"trajectory": [0, 1]})
    with pytest.raises(ValueError, match=r"actions\[1, 4\] must be finite"):
        bad = np.zeros((4, 6))
        bad[1, 4] = np.nan
        vec.step(bad)
    with pytest.raises(ValueError, match="num_threads"):
        ContinuumTrackVectorEnv(2, trajectories=TS, num_threads=0)


def test_threads_do_not_change_results():
    outs = []
    for threads in (1, 2):
        vec = gym.make_vec(
            "ContinuumTrack-v0",
            num_envs=32,
            vectorization_mode="vector_entry_point",
            num_threads=threads,
            trajectories=TS_SHORT,
        )
        rng = np.random.default_rng(0)
        run = [vec.reset(seed=2)[0]]
        for _ in range(10):
            run.append(vec.step(rng.uniform(-1, 1, (32, 6)))[0])
        outs.append(np.array(run))
    np.testing.assert_array_equal(outs[0], outs[1])


@pytest.mark.parametrize("how", ["deepcopy", "pickle"])
def test_copies_step_and_render_like_the_original(how):
    import copy
    import pickle

    copier = copy.deepcopy if how == "deepcopy" else (lambda e: pickle.loads(pickle.dumps(e)))
    env = _make(trajectories=TS_SHORT, render_mode="rgb_array", sensor_noise=0.01)
    env.reset(seed=0)
    env.step(np.full(6, 0.5, np.float32))
    env.render()
    twin = copier(env)
    assert not twin.unwrapped._batch.points.flags.writeable  # one compiled array type
    np.testing.assert_array_equal(twin.render(), env.render())
    action = np.full(6, 0.3, np.float32)
    assert_same(twin.step(action), env.step(action), "step", ordered=True)
    vec = gym.make_vec("ContinuumTrack-v0", num_envs=3, vectorization_mode="vector_entry_point",
                       trajectories=TS_SHORT, max_episode_steps=2)  # fmt: skip
    vec.reset(seed=0)
    vec.step(np.full((3, 6), 0.5, np.float32))
    twin = copier(vec)
    for t in range(5):  # through truncations and autoresets
        actions = np.full((3, 6), 0.1 * t, np.float32)
        assert_same(twin.step(actions), vec.step(actions), f"vector step {t}", ordered=True)


# ----------------------------------------------------------------------------- start, step limit


def test_start_optimum_begins_every_episode_at_the_first_frames_optimum():
    first = np.asarray(TS.optimum(3).coeffs)[:, 0].reshape(len(TS), 6)
    assert np.abs(first).max() > 0.1  # (a start that differs from the straight one)
    env = _make(start="optimum")
    assert env.unwrapped.config.start == "optimum"
    for k in range(len(TS)):
        _, info = env.reset(seed=k, options={"trajectory": k})
        np.testing.assert_array_equal(info["coeffs"], first[k])
        assert info["fitness"] < 1e-20  # synthetic: the optimum is the true shape
    _, info = env.reset(seed=0, options={"trajectory": 1, "coeffs": np.zeros(6)})
    assert not info["coeffs"].any()  # options["coeffs"] still overrides it
    _, info = _make().reset(seed=0, options={"trajectory": 1})
    assert not info["coeffs"].any()  # the default: the straight backbone, as before
    # clipped to the box
    _, info = _make(start="optimum", box=0.05).reset(seed=0, options={"trajectory": 1})
    np.testing.assert_array_equal(info["coeffs"], np.clip(first[1], -0.05, 0.05))
    # the vector env's autoresets start there too
    vec = gym.make_vec("ContinuumTrack-v0", num_envs=2, vectorization_mode="vector_entry_point",
                       trajectories=TS, start="optimum")  # fmt: skip
    vec.reset(seed=0)
    for _ in range(TS.n_frames + 1):
        _, _, terminated, _, infos = vec.step(np.zeros((2, 6)))
    assert not terminated.any()  # the step after the end reset both sub-envs ...
    for b in range(2):  # ... to their new trajectory's first optimum
        np.testing.assert_array_equal(
            vec.unwrapped._batch.coeffs[b].reshape(-1), first[infos["trajectory_index"][b]]
        )
    vec.close()


def test_start_is_checked():
    with pytest.raises(ValueError, match=r"start must be one of \['zeros', 'optimum'\]"):
        _make(start="random")
    no_optimum = TrajectorySet(
        version="hand", robot="model", split="test", length=1.0, dt=0.1, ids=TS.ids,
        division_points=TS.division_points, tcp=TS.tcp, optima={},
    )  # fmt: skip
    with pytest.raises(ValueError, match=r"start='optimum' needs the set's reference optima"):
        _make(trajectories=no_optimum, start="optimum")
    _make(trajectories=no_optimum)  # the default start needs none


HAVE_V1 = (datasets.data_dir() / "v1.zip").exists()


def _replay(tracker, env, traj, frames, max_step):
    """Play ``tracker``'s estimate of each of ``frames`` (0, 1, ...) of trajectory ``traj`` as one
    env step ``(c_f - c) / max_step``; returns the frames the step limit refuses, the tracker's
    fitness per frame and the largest gap between its and the env's coefficients."""
    from contirob_gym.tracking.trackers import WarmGaussNewton

    ts = env.unwrapped.trajectories
    _, info = env.reset(seed=0, options={"trajectory": traj})
    tracker = WarmGaussNewton(tracker)
    tracker.reset(ts.length, 3)
    refused, fitness, gap = [], [], 0.0
    for f in frames:
        c = tracker.update(np.asarray(ts.division_points[traj, f]), np.asarray(ts.tcp[traj, f]),
                           None).reshape(-1)  # fmt: skip
        action = (c - info["coeffs"]) / max_step
        if np.abs(action).max() > 1.0:
            refused.append(f)
            with pytest.raises(ValueError, match="action"):
                env.step(action)
            action = np.clip(action, -1.0, 1.0)
        _, reward, _, _, info = env.step(action)
        assert info["frame"] == f
        ref = evaluate(c, ts.division_points[traj, f], ts.tcp[traj, f], ts.length)
        fitness.append(ref.fitness)
        if f not in refused:
            gap = max(gap, float(np.abs(info["coeffs"] - c).max()))
            assert reward == pytest.approx(-ref.fitness, rel=1e-9, abs=1e-20)
    return refused, np.array(fitness), gap


@pytest.mark.skipif(not HAVE_V1, reason="dataset v1 not built")
def test_the_leaderboards_warm_tracker_can_be_replayed_with_a_start_and_a_larger_step():
    """Frames 132-133 of test trajectory 3 need 0.2025 per coefficient (budget 35), its first
    frame 0.33 from the straight start: the default env refuses them, the configured one
    replays every step of gauss-newton-warm (the leaderboard's rows) exactly."""
    from contirob_gym.tracking.board import read_raw

    frames = range(135)  # the first frame, then warm steps up to frames 130-134
    default = gym.make("ContinuumTrack-v0", split="test")
    refused, _, _ = _replay(35, default, 3, frames, 0.2)
    assert refused[0] == 0 and 132 in refused
    refused, _, _ = _replay(35, gym.make("ContinuumTrack-v0", split="test", start="optimum"),
                            3, frames, 0.2)  # fmt: skip
    assert refused == [132, 133]  # the step limit alone: 0.2025 > 0.2, then the lag it left
    raw = [r for r in read_raw("leaderboards/raw/tracking-v1.csv.gz")
           if r["robot"] == "one_segment" and r["sensing"] == "clean" and r["trajectory"] == "3"
           and r["tracker"].startswith("gauss-newton-warm")]  # fmt: skip
    for budget in (7, 14, 35):
        env = gym.make("ContinuumTrack-v0", split="test", start="optimum", max_step=0.25)
        refused, fitness, gap = _replay(budget, env, 3, frames, 0.25)
        assert refused == [] and gap <= 1e-14, budget
        # the same tracker as the leaderboard's (its raw file keeps 7 significant digits)
        board = {int(r["frame"]): float(r["fitness"]) for r in raw
                 if r["tracker"] == f"gauss-newton-warm(budget={budget})"}  # fmt: skip
        np.testing.assert_allclose(fitness[130:135], [board[f] for f in range(130, 135)],
                                   rtol=1e-5)  # fmt: skip
