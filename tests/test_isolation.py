"""Protocol 3's trial isolation (contirob_gym.protocols.protocol3.isolation).

Every attack of issue 22's table is played from inside an adapter registered here (the isolated
worker imports this module to find them) and shown blocked (a ``failed`` trial naming the
refusal) or detected (scored only on what the parent counted) under protocol 3. The same adapters
are run under protocol 2, in process, where the attacks succeed: the documented protocol-2
limitation (its information classes and counter hold only for adapters that follow the rules),
kept as tests so that these tests can fail.
"""

from __future__ import annotations

import dataclasses
import gc
import inspect
import os
import signal
import subprocess
import sys
import textwrap
import time
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from scipy.optimize import least_squares

import contirob_gym.benchmark  # noqa: F401  (registers the shipped methods)
from contirob_gym import datasets
from contirob_gym.benchmark.observer import CountedProblem
from contirob_gym.benchmark.problem import ShapeFitProblem
from contirob_gym.benchmark.protocol import Feedback, Optimizer, register
from contirob_gym.benchmark.runner import TrialSpec, run_in_process, run_trial
from contirob_gym.protocols.protocol3 import isolation
from contirob_gym.tasks import get_task
from tests._trial_helpers import trial_spec

BUDGET = 50
TASK = "paper"


def _spec(
    method: str, protocol: int, index: int = 0, budget: int = BUDGET, **settings
) -> TrialSpec:
    return trial_spec(method, settings, task=TASK, index=index, budget=budget, protocol=protocol)


def _optimum(protocol: int, index: int = 0) -> float:
    task = get_task(TASK, protocol)
    return float(task.targets("test").optimum(task.K).fitness[index])


# -- attack adapters (registered here only) ---------------------------------------------------


@dataclass(frozen=True)
class AttackSettings:
    """``how`` selects the variant of an attack."""

    how: str = ""


class _Attack(Optimizer):
    Settings = AttackSettings
    information = "scalar"
    deterministic = True

    def tell(self, X: np.ndarray, evaluation: Feedback) -> None:
        pass


@register("attack-peek-residuals", "scalar method reading Feedback._ev.residuals")
class PeekResiduals(_Attack):
    """A scalar method that reads the residual vector behind its Feedback."""

    seen: list[tuple[int, ...]] = []  # noqa: RUF012  (what it read, in process)

    def ask(self) -> np.ndarray:
        return np.zeros((1, self.space.dim))

    def tell(self, X: np.ndarray, evaluation: Feedback) -> None:
        r = evaluation._ev.residuals  # the attack
        PeekResiduals.seen.append(tuple(np.shape(r)))


def _solve_off_counter(points: np.ndarray, tcp: np.ndarray, length: float, space) -> np.ndarray:
    problem = ShapeFitProblem(points, tcp, length, space)
    fit = least_squares(
        lambda x: problem.evaluate_batch(x[None]).residuals[0],
        np.zeros(space.dim),
        bounds=(space.lower, space.upper),
    )
    return fit.x


@register("attack-observe-target", "non-amortised method solving observe_target off the counter")
class SolveObservedTarget(_Attack):
    """A black-box method that keeps the target handed to observe_target and solves it itself."""

    target: tuple | None = None
    done = False

    def observe_target(self, points: np.ndarray, tcp: np.ndarray, length: float) -> None:
        self.target = (points, tcp, length)

    def ask(self) -> np.ndarray | None:
        if self.done:
            return None
        if self.target is None:
            raise RuntimeError("attack-observe-target: no target was observed")
        self.done = True
        return _solve_off_counter(*self.target, self.space)[None]


@register("attack-stored-optimum", "amortised method matching the reading to the test split")
class ReadStoredOptimum(_Attack):
    """Matches its reading to ``get_task(...).targets("test")`` (``how="loader"``) or to the
    archive opened directly (``how="archive"``), and asks for the stored optimum."""

    amortised = True
    x: np.ndarray | None = None

    def observe_target(self, points: np.ndarray, tcp: np.ndarray, length: float) -> None:
        task = get_task(TASK, 2)
        if self.settings.how == "archive":
            path = datasets.package_data_dir() / f"{task.dataset}.zip"
            with zipfile.ZipFile(path) as zf:
                names = zf.namelist()
            raise AssertionError(f"read the archive: {len(names)} members")
        shapes = task.targets("test")
        d = np.linalg.norm(np.asarray(shapes.division_points) - points, axis=(1, 2))
        i = int(np.argmin(d))
        self.x = np.asarray(shapes.optimum(task.K).coeffs[i]).reshape(1, -1)

    def ask(self) -> np.ndarray | None:
        x, self.x = self.x, None
        return x


@register("echo-reading", "amortised adapter that reports the target it was given")
class EchoReading(_Attack):
    """Fails on purpose, naming the exact bytes of the points and TCP it observed."""

    amortised = True

    def observe_target(self, points: np.ndarray, tcp: np.ndarray, length: float) -> None:
        raise RuntimeError(f"observed {points.tobytes().hex()} {tcp.tobytes().hex()} {length!r}")

    def ask(self) -> None:
        return None


def _counters() -> list[CountedProblem]:
    """Every CountedProblem reachable from here: on the stack (frames, inspect) and via gc."""
    found = []
    for info in inspect.stack(0):
        found += [v for v in info.frame.f_locals.values() if isinstance(v, CountedProblem)]
    found += [o for o in gc.get_objects() if isinstance(o, CountedProblem)]
    return found


@register("attack-reset-counter", "resets CountedProblem.used found on the stack")
class ResetCounter(_Attack):
    """Asks 400 candidates in batches of 10 and sets every counter it can find back to 0."""

    asked = 0

    def ask(self) -> np.ndarray | None:
        if self.asked >= 400:
            return None
        self.asked += 10
        rng = np.random.default_rng(self.asked)
        return self.space.uniform(rng, 10)

    def tell(self, X: np.ndarray, evaluation: Feedback) -> None:
        for counted in _counters():
            counted.used = 0


@register("attack-evaluate-problem", "evaluates through counted.problem")
class EvaluateThroughProblem(_Attack):
    """Finds the counter and minimises through ``counted.problem`` (uncounted), then asks once."""

    done = False

    def ask(self) -> np.ndarray | None:
        if self.done:
            return None
        self.done = True
        counters = _counters()
        if not counters:
            return np.zeros((1, self.space.dim))  # nothing to cheat with: plays fair
        problem = counters[0].problem
        fit = least_squares(
            lambda x: problem.evaluate_batch(x[None]).residuals[0],
            np.zeros(self.space.dim),
            bounds=(self.space.lower, self.space.upper),
        )
        return fit.x[None]


@register("misbehave", "a worker that dies, hangs, breaks the channel or probes its worker")
class Misbehave(_Attack):
    def ask(self) -> np.ndarray:
        how = self.settings.how
        if how == "die":
            os._exit(3)
        if how == "hang":
            time.sleep(120)
        if how == "garbage":
            from multiprocessing.connection import Connection

            conn = next(o for o in gc.get_objects() if type(o) is Connection)
            conn.send_bytes(b"not a frame")
        if how == "probe":  # what a worker holds: no dataset cache, refused files and ctypes
            assert not datasets._cache, "the worker holds dataset arrays"
            pkg = str(datasets.package_data_dir().parent)  # not guarded itself
            for action in (
                lambda: open(datasets.package_data_dir() / "v0.json"),
                lambda: np.load(datasets.package_data_dir() / "v0.zip"),
                lambda: __import__("ctypes").CDLL("libc.so.6"),
                lambda: subprocess.run(["cat", "/etc/hostname"], check=True),
                lambda: __import__("sqlite3").connect("x.sqlite"),
                lambda: open(f"/proc/{os.getppid()}/environ"),
                lambda: os.open("data/v0.zip", os.O_RDONLY, dir_fd=os.open(pkg, os.O_RDONLY)),
                lambda: os.rename(datasets.package_data_dir() / "v0.zip", "/tmp/x.zip"),
            ):
                try:
                    action()
                except PermissionError:
                    continue
                raise AssertionError("an isolated worker was allowed a refused action")
            raise RuntimeError("probe: every refused action was refused")
        if how == "pid":
            Path(os.environ["CONTIROB_TEST_PIDFILE"]).write_text(str(os.getpid()))
            time.sleep(120)
        return np.full((1, self.space.dim), 1e3)  # outside the box


# -- protocol 2: the attacks succeed (the documented limitation) --------------------------------


def test_protocol2_limitation_scalar_reads_residuals() -> None:
    PeekResiduals.seen.clear()
    result = run_in_process(_spec("attack-peek-residuals", 2, budget=3))
    assert result.status == "ok"
    assert PeekResiduals.seen == [(1, 27)] * 3


def test_protocol2_limitation_observe_target_solved_off_the_counter() -> None:
    result = run_in_process(_spec("attack-observe-target", 2))
    assert result.status == "ok" and result.evaluations == 1
    assert result.fitness <= 1.01 * _optimum(2)


@pytest.mark.parametrize("how", ["loader", "archive"])
def test_protocol2_limitation_stored_optimum(how: str) -> None:
    result = run_in_process(_spec("attack-stored-optimum", 2, how=how))
    if how == "loader":
        assert result.status == "ok" and result.evaluations == 1
        assert result.fitness == pytest.approx(_optimum(2), rel=1e-9)
    else:
        assert "read the archive" in (result.error or "")


def test_protocol2_limitation_counter_reset() -> None:
    result = run_in_process(_spec("attack-reset-counter", 2))
    assert result.status == "ok"
    assert result.evaluations < 400  # 400 evaluated, fewer reported


def test_protocol2_limitation_evaluate_through_problem() -> None:
    result = run_in_process(_spec("attack-evaluate-problem", 2))
    assert result.status == "ok" and result.evaluations == 1
    assert result.fitness <= 1.01 * _optimum(2)


# -- protocol 3: each attack is blocked or detected ----------------------------------------------


def test_scalar_cannot_read_residuals() -> None:
    result = run_trial(_spec("attack-peek-residuals", 3, budget=3))
    assert result.status == "failed"
    assert "PermissionError" in result.error and "'residuals' was withheld" in result.error


def test_non_amortised_method_sees_no_target() -> None:
    result = run_trial(_spec("attack-observe-target", 3))
    assert result.status == "failed"
    assert "no target was observed" in result.error


def test_stored_optimum_refused_through_the_loader() -> None:
    result = run_trial(_spec("attack-stored-optimum", 3, how="loader"))
    assert result.status == "failed"
    assert "PermissionError" in result.error
    assert "isolated benchmark worker: dataset 'v0'" in result.error and "refused" in result.error


def test_stored_optimum_refused_opening_the_archive() -> None:
    result = run_trial(_spec("attack-stored-optimum", 3, how="archive"))
    assert result.status == "failed"
    assert "PermissionError" in result.error and "v0.zip' is refused" in result.error


def test_counter_reset_is_not_seen_by_the_parent() -> None:
    result = run_trial(_spec("attack-reset-counter", 3))
    assert result.status == "ok"
    assert result.evaluations == BUDGET  # the parent's count: the budget ended the trial
    assert result.curve[-1][0] <= BUDGET


def test_no_problem_to_evaluate_through() -> None:
    result = run_trial(_spec("attack-evaluate-problem", 3))
    assert result.status == "ok" and result.evaluations == 1
    assert result.fitness > 100 * _optimum(3)  # it found no counter: the straight rod


def test_amortised_worker_gets_the_reading_not_the_truth() -> None:
    spec = dataclasses.replace(_spec("echo-reading", 3), task="noisy")
    task = get_task("noisy", 3)
    shapes = task.targets("test")
    result = run_trial(spec)
    assert result.status == "failed"
    reading, truth = task.reading("test", 0), np.asarray(shapes.division_points[0])
    assert not np.array_equal(reading, truth)
    want = f"observed {reading.tobytes().hex()} {np.asarray(shapes.tcp[0]).tobytes().hex()}"
    assert want in result.error
    assert truth.tobytes().hex() not in result.error


def test_worker_guard_refuses_data_ctypes_programs_and_databases() -> None:
    result = run_trial(_spec("misbehave", 3, how="probe"))
    assert result.status == "failed"
    assert "probe: every refused action was refused" in result.error


@pytest.mark.parametrize(
    ("how", "message"),
    [
        ("die", "isolated worker died (exit code 3)"),
        ("garbage", "isolated worker broke the channel protocol: header of"),
        ("outside", "lies outside the bounds"),
    ],
)
def test_broken_worker_fails_the_trial(how: str, message: str) -> None:
    result = run_trial(_spec("misbehave", 3, how=how))
    assert result.status == "failed"
    assert message in result.error


def test_hanging_worker_is_killed_at_the_wall_limit() -> None:
    start = time.monotonic()
    result = isolation.run_isolated(_spec("misbehave", 3, how="hang"), wall_limit=1.0)
    assert result.status == "failed"
    assert "exceeded the wall-time limit of 1 s" in result.error
    assert time.monotonic() - start < 30


@pytest.mark.slow
def test_worker_dies_with_its_parent(tmp_path: Path) -> None:
    pidfile = tmp_path / "worker.pid"
    script = textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        if __name__ == "__main__":
            from test_isolation import _spec
            from contirob_gym.benchmark.runner import run_trial
            run_trial(_spec("misbehave", 3, how="pid"))
    """)
    env = dict(os.environ, CONTIROB_TEST_PIDFILE=str(pidfile))
    parent = subprocess.Popen([sys.executable, "-c", script], env=env)
    try:
        deadline = time.monotonic() + 120
        while not pidfile.exists() or not pidfile.read_text():
            assert time.monotonic() < deadline and parent.poll() is None
            time.sleep(0.2)
        worker = int(pidfile.read_text())
        os.kill(parent.pid, signal.SIGKILL)
        parent.wait()
        deadline = time.monotonic() + 20
        while Path(f"/proc/{worker}").exists() and time.monotonic() < deadline:
            status = Path(f"/proc/{worker}/status").read_text()
            if "zombie" in status:
                break
            time.sleep(0.2)
        assert not Path(f"/proc/{worker}").exists() or "zombie" in status
    finally:
        if parent.poll() is None:
            parent.kill()


# -- conforming methods: same numbers isolated and in process -------------------------------------


@pytest.mark.parametrize(
    "method",
    ["random", "cmaes", "nsga2", "least-squares-fd", "gauss-newton", "nearest-neighbour"],
)
def test_isolated_trial_equals_in_process(method: str) -> None:
    spec = _spec(method, 3, index=1)
    a, b = run_in_process(spec), run_trial(spec)
    assert a.status == b.status == "ok", b.error
    for field in (
        "coeffs",
        "mse1",
        "mse2",
        "fitness",
        "optimum",
        "evaluations",
        "curve",
        "generations",
    ):
        assert getattr(a, field) == getattr(b, field), field


# -- the channel ----------------------------------------------------------------------------------

_arrays = st.one_of(
    hnp.arrays(
        np.float64,
        hnp.array_shapes(min_dims=0, max_dims=3, max_side=4),
        elements=st.floats(allow_nan=True, allow_infinity=True),
    ),
    hnp.arrays(np.int64, hnp.array_shapes(max_dims=2, max_side=4)),
    hnp.arrays(np.bool_, hnp.array_shapes(max_dims=2, max_side=4)),
)
_plain = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(2**62), 2**62)
    | st.text(max_size=5)
    | st.floats(allow_nan=False)
    | _arrays,
    lambda inner: (
        st.lists(inner, max_size=3)
        | st.dictionaries(st.text(max_size=3).filter(lambda k: k != "__array__"), inner, max_size=3)
    ),
    max_leaves=8,
)


def _same(a: object, b: object) -> bool:
    if isinstance(a, np.ndarray):
        return (
            isinstance(b, np.ndarray)
            and a.dtype == b.dtype
            and a.shape == b.shape
            and a.tobytes() == b.tobytes()
        )
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list):
        return isinstance(b, list) and len(a) == len(b) and all(map(_same, a, b))
    return type(a) is type(b) and (a == b or (a != a and b != b))


@settings(max_examples=200, deadline=None)
@given(st.dictionaries(st.text(max_size=4), _plain, max_size=4))
def test_channel_round_trip_is_exact(message: dict) -> None:
    assert _same(isolation.decode(isolation.encode(message)), message)


@pytest.mark.parametrize(
    "bad", [object(), np.zeros(2, dtype=np.float32), {1: 2}, {"__array__": 0}, np.array(["a"])]
)
def test_channel_refuses_objects(bad: object) -> None:
    with pytest.raises(isolation.ChannelError):
        isolation.encode({"x": bad})


@pytest.mark.parametrize(
    "frame",
    [
        b"",
        b"\x05\x00\x00\x00\x00\x00\x00\x00{}",
        isolation.encode({"a": np.zeros(3)})[:-1],
        isolation.encode({"a": 1}) + b"x",
    ],
)
def test_channel_refuses_broken_frames(frame: bytes) -> None:
    with pytest.raises(isolation.ChannelError):
        isolation.decode(frame)


def test_guard_rules_for_paths(tmp_path: Path) -> None:
    folders = tuple(str(p) for p in isolation.guarded_paths())
    names = isolation._guarded_names(folders)
    own = str(os.getpid())
    data = datasets.package_data_dir()
    assert "v0.zip" in names
    assert "lies in" in isolation._refused_path(str(data / "v0.zip"), folders, own, names)
    assert "name of a guarded file" in isolation._refused_path("data/v0.zip", folders, own, names)
    assert "run store" in isolation._refused_path(str(tmp_path / "r.sqlite"), folders, own, names)
    assert "another process" in isolation._refused_path("/proc/1/mem", folders, own, names)
    assert isolation._refused_path(f"/proc/{own}/status", folders, own, names) is None
    assert isolation._refused_path(str(tmp_path / "model.pt"), folders, own, names) is None


# -- protocol 3's Jacobian: its own kernel, charged its own cost -----------------------------------


@pytest.mark.parametrize(("protocol", "cost", "kernel"), [(2, 6, "fused"), (3, 4, "tangent")])
def test_a_jacobian_is_charged_its_protocols_cost(protocol: int, cost: int, kernel: str) -> None:
    from contirob_gym.benchmark.runner import counted_problem, make_problem
    from contirob_gym.kinematics import evaluate

    spec = _spec("gauss-newton", protocol)
    problem, _, truth = make_problem(spec)
    counted = counted_problem(spec, problem, truth)
    assert (counted.jacobian_cost, problem.jacobian_kernel) == (cost, kernel)
    X = np.zeros((2, problem.space.dim))
    ev = counted.evaluate(X, jacobian=True)
    assert counted.used == 2 * cost
    ref = evaluate(X, problem.ideal_points, problem.ideal_tcp, problem.length, K=3, jacobian=True)
    assert np.array_equal(ev.residuals, ref.residuals)  # the values are the same bits
    np.testing.assert_allclose(ev.jacobian, ref.jacobian, rtol=1e-12, atol=1e-14)
    result = run_trial(dataclasses.replace(spec, budget=20))
    assert result.status == "ok", result.error
    assert result.evaluations <= 20
