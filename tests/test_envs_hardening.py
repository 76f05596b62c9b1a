"""Hardening: copied envs render, wrong-kind actions fail, ``target_index`` vs ``target_id``."""

from __future__ import annotations

import copy
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import SyncVectorEnv

import contirob_gym  # noqa: F401
from contirob_gym.envs import _core
from contirob_gym.envs._testing import assert_same

COPIES = {
    "deepcopy": copy.deepcopy,
    "pickle": lambda env: pickle.loads(pickle.dumps(env)),
}


def _assert_same(a, b, what):
    assert_same(a, b, what, ordered=True)


# ----------------------------------------------------------------------------- 1. copies render


@pytest.mark.parametrize("how", COPIES)
@pytest.mark.parametrize("kwargs", [{}, {"sensor_noise": 0.02}], ids=["exact", "noisy"])
def test_copied_rgb_array_env_renders_like_the_original(how, kwargs):
    env = gym.make("ContinuumFitSynthetic-v0", render_mode="rgb_array", **kwargs)
    env.reset(seed=0)
    env.step(np.full(6, 0.5, np.float32))
    env.render()
    assert b"matplotlib" not in pickle.dumps(env)  # figures are never pickled
    twin = COPIES[how](env)
    assert twin.unwrapped._renderer is not env.unwrapped._renderer
    np.testing.assert_array_equal(twin.render(), env.render())
    action = np.array([1, -1, 0.5, 0, 0.25, -0.5], np.float32)
    _assert_same(twin.step(action), env.step(action), "step")
    np.testing.assert_array_equal(twin.render(), env.render())
    twin.close()
    np.testing.assert_array_equal(env.render(), env.render())  # the original is unaffected
    env.close()


@pytest.mark.parametrize("how", COPIES)
def test_copied_vector_env_renders_like_the_original(how):
    vec = gym.make_vec(
        "ContinuumFitSynthetic-v0", num_envs=3, vectorization_mode="vector_entry_point",
        render_mode="rgb_array",
    )  # fmt: skip
    vec.reset(seed=0)
    vec.step(np.full((3, 6), 0.5, np.float32))
    vec.render()
    assert b"matplotlib" not in pickle.dumps(vec)
    twin = COPIES[how](vec)
    _assert_same(twin.render(), vec.render(), "render")
    actions = np.random.default_rng(0).uniform(-1, 1, (3, 6)).astype(np.float32)
    _assert_same(twin.step(actions), vec.step(actions), "step")
    frames = vec.render()
    _assert_same(twin.render(), frames, "render after step")
    assert not np.array_equal(frames[0], frames[1])
    twin.close()
    vec.close()


@pytest.mark.parametrize("how", COPIES)
def test_copied_human_env_renders_into_its_own_figure(how, monkeypatch):
    import matplotlib

    monkeypatch.setattr(matplotlib, "get_backend", lambda: "agg")
    matplotlib.use("Agg")  # no display: pyplot figures on Agg canvases
    env = gym.make("ContinuumFitSynthetic-v0", render_mode="human")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Agg cannot show a window; drawing must still work
        env.reset(seed=0)  # human mode renders at reset: the renderer holds pyplot now
        env.step(np.full(6, 0.5, np.float32))
        twin = COPIES[how](env)
        action = np.array([1, -1, 0.5, 0, 0.25, -0.5], np.float32)
        _assert_same(twin.step(action), env.step(action), "step")  # both render
        assert twin.render() is None and env.render() is None
    figures = [e.unwrapped._renderer.fig for e in (env, twin)]
    assert figures[0] is not figures[1]
    frames = [np.asarray(f.canvas.buffer_rgba()).copy() for f in figures]
    np.testing.assert_array_equal(frames[1], frames[0])
    twin.close()
    env.close()


# ----------------------------------------------------------------------------- 2. action kinds

WRONG_KINDS = {
    "complex": (np.full(6, 0.1 + 0.2j), "complex"),
    "object": (np.full(6, 0.1, dtype=object), "object"),
    "unicode": (np.array(["0.1"] * 6), "string"),
    "bytes": (np.array([b"0.1"] * 6), "string"),
    "bool": (np.ones(6, np.bool_), "bool"),
    "str-list": (["0.1"] * 6, "string"),
    "bool-list": ([True, False] * 3, "bool"),
}


@pytest.mark.parametrize("kind", WRONG_KINDS)
def test_action_of_the_wrong_kind_raises_and_changes_nothing(kind):
    action, word = WRONG_KINDS[kind]
    env = gym.make("ContinuumFitSynthetic-v0", sensor_noise=0.02)
    twin = gym.make("ContinuumFitSynthetic-v0", sensor_noise=0.02)
    env.reset(seed=0), twin.reset(seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no ComplexWarning: an error, before any conversion
        with pytest.raises(ValueError, match=rf"action must be .*real.*{word}"):
            env.step(action)
    zeros = np.zeros(6, np.float32)
    _assert_same(env.step(zeros), twin.step(zeros), "after the rejected action")


@pytest.mark.parametrize("kind", WRONG_KINDS)
def test_vector_action_of_the_wrong_kind_raises_and_changes_nothing(kind):
    action, word = WRONG_KINDS[kind]
    actions = np.stack([np.asarray(action)] * 4)
    kwargs = {"num_envs": 4, "vectorization_mode": "vector_entry_point", "max_episode_steps": 2}
    vec = gym.make_vec("ContinuumFitSynthetic-v0", sensor_noise=0.02, **kwargs)
    twin = gym.make_vec("ContinuumFitSynthetic-v0", sensor_noise=0.02, **kwargs)
    rng = np.random.default_rng(0)
    for env in (vec, twin):
        env.reset(seed=0)
    for t in range(5):  # with and without pending autoresets
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            with pytest.raises(ValueError, match=rf"actions must be .*real.*{word}"):
                vec.step(actions)
        good = rng.uniform(-1, 1, (4, 6)).astype(np.float32)
        _assert_same(vec.step(good), twin.step(good), f"step {t}")


@pytest.mark.parametrize(
    "dtype", [np.int8, np.uint8, np.int64, np.float16, np.float32, ">f4", np.float64]
)
def test_integer_and_real_actions_convert_as_before(dtype):
    signs = [1, 0, 1, 1, 0, 1] if np.dtype(dtype).kind == "u" else [1, -1, 0, 1, 0, -1]
    action = np.array(signs).astype(dtype)
    env, twin = gym.make("ContinuumFitSynthetic-v0"), gym.make("ContinuumFitSynthetic-v0")
    env.reset(seed=0), twin.reset(seed=0)
    _assert_same(env.step(action), twin.step(action.astype(np.float64)), str(dtype))
    kwargs = {"num_envs": 2, "vectorization_mode": "vector_entry_point"}
    vec = gym.make_vec("ContinuumFitSynthetic-v0", **kwargs)
    vtwin = gym.make_vec("ContinuumFitSynthetic-v0", **kwargs)
    vec.reset(seed=0), vtwin.reset(seed=0)
    actions = np.stack([action, action[::-1]])
    _assert_same(vec.step(actions), vtwin.step(actions.astype(np.float64)), str(dtype))


def test_action_space_section_documents_the_accepted_kinds():
    from contirob_gym.envs import ContinuumFitEnv

    section = ContinuumFitEnv.__doc__.split("## Action Space", 1)[1].split("##", 1)[0]
    for word in ("integer", "complex", "bool", "string", "object"):
        assert word in section, word


# ----------------------------------------------------------------------------- 3. target_index


def test_target_index_option_and_info_keys(fake_v0):
    env = gym.make("ContinuumFit-v0")
    ids = env.unwrapped.targets.ids
    assert str(ids[2].item()) != "2"  # the fake dataset's ids are not the indices
    obs, info = env.reset(seed=0, options={"target_index": 2})
    assert info["target_index"] == 2 and type(info["target_index"]) is int
    assert info["target_id"] == str(ids[2].item()) and type(info["target_id"]) is str
    assert list(info) == list(_core.INFO_KEYS)
    _, _, _, _, step_info = env.step(np.zeros(6, np.float32))
    assert (step_info["target_index"], step_info["target_id"]) == (2, str(ids[2].item()))
    shapes = env.unwrapped.targets
    ideal = shapes.division_points[2].reshape(-1) / shapes.length
    np.testing.assert_allclose(obs[:24], ideal, atol=1e-7)  # the index picks the shape
    _, info = env.reset(seed=1)  # drawn at random: both keys agree
    assert info["target_id"] == str(ids[info["target_index"]].item())


def test_deprecated_target_id_option_warns_and_works_identically(fake_v0):
    env = gym.make("ContinuumFit-v0")
    new = env.reset(seed=4, options={"target_index": 3, "start": "random"})
    with pytest.warns(DeprecationWarning, match=r"'target_id' is deprecated.*'target_index'"):
        old = env.reset(seed=4, options={"target_id": 3, "start": "random"})
    _assert_same(old, new, "reset")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the new name never warns
        env.reset(seed=4, options={"target_index": 3})
    with pytest.raises(ValueError, match="target_index"):
        env.reset(options={"target_index": 1, "target_id": 1})
    n = len(env.unwrapped.targets)
    with pytest.raises(ValueError, match=rf"options\['target_index'\] must be an integer in "
                       rf"\[0, {n - 1}\]"):  # fmt: skip
        env.reset(options={"target_index": n})


def test_deprecated_target_id_warning_points_at_the_caller(fake_v0):
    env = gym.make("ContinuumFit-v0")
    with pytest.warns(DeprecationWarning) as record:
        env.reset(seed=0, options={"target_id": 1})
    assert [w.filename for w in record] == [__file__]


def test_vector_target_index_option_and_info_match_sync(fake_v0):
    kwargs = {"num_envs": 4}
    vec = gym.make_vec("ContinuumFit-v0", vectorization_mode="vector_entry_point", **kwargs)
    sync = gym.make_vec("ContinuumFit-v0", vectorization_mode="sync", **kwargs)
    assert isinstance(sync, SyncVectorEnv)
    ids = vec.unwrapped._batch.shapes.ids
    _assert_same(vec.reset(seed=0), sync.reset(seed=0), "reset")
    mask = np.array([True, False, True, False])
    out_v = vec.reset(options={"reset_mask": mask.copy(), "target_index": 3})
    out_s = sync.reset(options={"reset_mask": mask.copy(), "target_index": 3})
    _assert_same(out_v, out_s, "masked reset")
    info = out_v[1]
    assert list(info["_target_index"]) == list(mask) == list(info["_target_id"])
    assert list(info["target_id"]) == [str(ids[3].item()), None, str(ids[3].item()), None]
    actions = np.full((4, 6), 0.25, np.float32)
    out_v, out_s = vec.step(actions), sync.step(actions)
    _assert_same(out_v, out_s, "step")
    info = out_v[4]
    assert info["target_id"].dtype == object
    assert list(info["target_id"]) == [str(ids[i].item()) for i in info["target_index"]]
    _, info = vec.reset(options={"target_index": [0, 1, 2, 3]})
    assert list(info["target_index"]) == [0, 1, 2, 3]
    assert list(info["target_id"]) == [str(i.item()) for i in ids[:4]]
    with pytest.warns(DeprecationWarning, match="'target_index'") as record:
        old = vec.reset(seed=7, options={"target_id": [3, 2, 1, 0]})
    assert len(record) == 1
    _assert_same(old, vec.reset(seed=7, options={"target_index": [3, 2, 1, 0]}), "deprecated")
    with pytest.raises(ValueError, match=r"options\['target_index'\] must be one index or 4"):
        vec.reset(options={"target_index": [0, 1]})


def test_runner_drives_policies_with_the_target_index_option(fake_v0):
    from contirob_gym.benchmark import runner
    from contirob_gym.benchmark.observer import CountedProblem
    from contirob_gym.tasks import get_task

    class Agent:
        env_id = "ContinuumFit-v0"

        def __init__(self):
            self.seen = []

        def env_kwargs(self, task, split):
            return {"task": task, "split": split}

        def act(self, obs):
            self.seen.append(obs.copy())
            return np.zeros(6, np.float32)

    shapes = get_task("paper").targets("val")
    spec = runner.TrialSpec(
        label="t", method="t", settings={}, task="paper", split="val", target_index=2,
        target_id=str(shapes.ids[2].item()), repeat=0, budget=4, entropy=(0,), config_hash="t",
    )  # fmt: skip
    problem, _, _ = runner.make_problem(spec)
    counted = CountedProblem(problem, spec.budget)
    agent = Agent()
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        warnings.filterwarnings("ignore", message=".*out of date.*")  # gymnasium: -v1 exists
        runner._drive_policy(agent, counted, spec, np.random.SeedSequence(0))
    assert counted.used == 4 and len(agent.seen) == 4
    ideal = shapes.division_points[2].reshape(-1) / shapes.length
    np.testing.assert_allclose(agent.seen[0][:24], ideal, atol=1e-7)
