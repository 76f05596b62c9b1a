"""The runner: plans trials, drives one trial, owns counting, budgets, timing and seeding.

A *trial* is (method entry, ideal shape of the split, repeat) (docs/design.md §5). Its seed is
``SeedSequence([run seed, crc32(method label), crc32(target id), repeat])``, so the numbers do not
depend on the executor, the worker or the order in which trials run. :func:`run_trial` is a pure,
picklable function of a :class:`TrialSpec`; it never raises: a failing method gives a ``failed``
:class:`TrialResult` carrying the traceback.
"""

from __future__ import annotations

import hashlib
import json
import time
import traceback
import zlib
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any, Protocol, cast

import numpy as np

from contirob_gym.benchmark.methods._recast import RecastOptimizer
from contirob_gym.benchmark.observer import CountedProblem
from contirob_gym.benchmark.problem import Evaluation, SearchSpace, ShapeFitProblem
from contirob_gym.benchmark.protocol import Feedback, Optimizer, Query, get_method, seed_int
from contirob_gym.kinematics import JACOBIAN_COST
from contirob_gym.tasks import get_task

if TYPE_CHECKING:
    from contirob_gym.benchmark.config import BenchmarkConfig
    from contirob_gym.datasets import ShapeSet
    from contirob_gym.envs import ContinuumFitEnv


class _Policy(Protocol):
    """What the runner uses of a ``kind = "policy"`` method (an RL agent acting in an env)."""

    env_id: str

    def env_kwargs(self, task: str, split: str) -> dict[str, Any]: ...

    def act(self, obs: np.ndarray) -> np.ndarray: ...


def canonical_hash(obj: object) -> str:
    """First 16 hex digits of the SHA-256 of ``obj`` as canonical JSON."""
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class TrialSpec:
    """Everything one trial needs, picklable (executors ship it to workers).

    Attributes
    ----------
    label : str
        The method entry's label in the run (usually the registry name).
    method : str
        Registry name of the adapter.
    settings : dict
        The adapter's resolved settings.
    task, split : str
        Task name and split of the targets.
    target_index : int
        Row of the target in ``task.targets(split)``.
    target_id : str
        The target's id in the dataset.
    repeat : int
        Repeat number ``0..repeats-1``.
    budget : int or None
        Evaluations allowed (``None`` for unbudgeted reference methods).
    entropy : tuple of int
        ``(run seed, crc32(label), crc32(target id), repeat)`` for the trial's SeedSequence.
    config_hash : str
        Hash of everything that determines the trial's numbers except target and repeat.
    protocol : int
        Benchmark protocol (task registry and scoring, docs/design.md §5).
    """

    label: str
    method: str
    settings: dict
    task: str
    split: str
    target_index: int
    target_id: str
    repeat: int
    budget: int | None
    entropy: tuple[int, ...]
    config_hash: str
    protocol: int = 2

    @property
    def key(self) -> str:
        """Unique key of the trial in a run's store."""
        return f"{self.label}/{self.target_id}/{self.repeat}/{self.config_hash}"


@dataclass
class TrialResult:
    """What a trial records (docs/design.md §5); ``status`` is ``"ok"`` or ``"failed"``.

    ``fitness``, ``mse1`` and ``mse2`` are the result's against the truth. ``curve`` is the
    best-so-far curve, one ``(evaluations, fitness, mse1, mse2)`` point per improvement of what
    the method sees; ``mse1`` and ``mse2`` are always the truth's, and ``fitness`` is

    - protocols 1 and 2: the truth's, ``mse1 + mse2``;
    - protocol 3: the fitness the method *saw* (on a noisy task its candidate's fitness on the
      reading, non-increasing along the curve; on a noise-free task the same value as
      ``mse1 + mse2``), so that the optimisation score can be read at every rung of one trial
      (:mod:`contirob_gym.protocols.protocol3.scoring`); the truth's fitness is ``mse1 + mse2``.
    """

    key: str
    status: str
    coeffs: list[float] | None = None
    mse1: float | None = None
    mse2: float | None = None
    fitness: float | None = None
    optimum: float | None = None
    evaluations: int = 0
    wall_time: float = 0.0
    curve: list[tuple[int, float, float, float]] = field(default_factory=list)
    generations: list[tuple[int, int, list, list]] = field(default_factory=list)
    error: str | None = None

    def to_dict(self) -> dict:
        """Plain-data form (for transport and comparison)."""
        return asdict(self)


def trial_seed(run_seed: int, label: str, target_id: str, repeat: int) -> tuple[int, ...]:
    """Entropy of a trial's SeedSequence: ``(run seed, crc32(label), crc32(target id), repeat)``."""
    return (int(run_seed), zlib.crc32(label.encode()), zlib.crc32(str(target_id).encode()), repeat)


def plan_trials(config: BenchmarkConfig) -> list[TrialSpec]:
    """All trials of a :class:`~contirob_gym.benchmark.config.BenchmarkConfig`, in a fixed order.

    Unbudgeted reference methods run once per target (repeat 0; they are multi-start already)
    with ``budget=None``, and so do deterministic methods (their repeats would be copies);
    amortised methods run once per trained model (:meth:`Optimizer.repeats`). A method whose
    settings fix its budget (:meth:`Optimizer.own_budget`) runs at that budget, every other one at
    the config's (the largest rung of the ladder, read off the best-so-far curve).
    """
    protocol = getattr(config, "protocol", 1)
    task = get_task(config.task, protocol)
    shapes = task.targets(config.split)
    indices = config.target_indices(len(shapes))
    specs = []
    for entry in config.methods:
        info = get_method(entry.method)
        own = info.cls.own_budget(entry.settings) if protocol >= 2 else None
        budget = (own or config.budget) if info.budgeted else None
        ident = {
            "method": entry.method,
            "settings": info.cls.identity_settings(entry.settings),
            "task": config.task,
            "split": config.split,
            "budget": budget,
            "seed": config.seed,
            "dataset": shapes.checksum,
        }
        if protocol != 1:  # protocol 1's hashes are those of the published raw results
            ident["protocol"] = protocol
        chash = canonical_hash(ident)
        n_repeats = info.cls.repeats(entry.settings, config.repeats) if info.budgeted else 1
        for index in indices:
            target_id = str(shapes.ids[index].item())
            for repeat in range(n_repeats):
                specs.append(
                    TrialSpec(
                        label=entry.label,
                        method=entry.method,
                        settings=dict(entry.settings),
                        task=config.task,
                        split=config.split,
                        target_index=int(index),
                        target_id=target_id,
                        repeat=repeat,
                        budget=budget,
                        entropy=trial_seed(config.seed, entry.label, target_id, repeat),
                        config_hash=chash,
                        protocol=protocol,
                    )
                )
    return specs


def _targets(task_name: str, split: str, protocol: int = 2) -> ShapeSet:
    """The task's targets (read-only; archives are cached by :mod:`contirob_gym.datasets`)."""
    return get_task(task_name, protocol).targets(split)


def make_problem(spec: TrialSpec) -> tuple[ShapeFitProblem, float, ShapeFitProblem | None]:
    """The trial's problem (what the method sees), its reference optimum (``MSE1 + MSE2``) and,
    on a noisy task, the noise-free problem the trial is scored against (else ``None``)."""
    task = get_task(spec.task, spec.protocol)
    shapes = _targets(spec.task, spec.split, spec.protocol)
    i = spec.target_index
    if str(shapes.ids[i].item()) != spec.target_id:
        raise ValueError(
            f"target {spec.target_id!r} is not at index {i} of {spec.task}/{spec.split}"
        )
    space = SearchSpace(*task.bounds())
    truth = ShapeFitProblem(shapes.division_points[i], shapes.tcp[i], shapes.length, space)
    optimum = float(shapes.optimum(task.K).fitness[i])
    if task.exact_sensing:
        return truth, optimum, None
    seen = ShapeFitProblem(
        task.reading(spec.split, i), shapes.tcp[i], shapes.length, space, mask=task.mask
    )
    return seen, optimum, truth


def _serve(
    opt: Optimizer, counted: CountedProblem, X: np.ndarray, jac: bool
) -> tuple[np.ndarray, Feedback] | None:
    """Evaluate one asked batch through the counted problem: the checked batch and the feedback
    of the method's information class, or ``None`` when the budget ended inside the batch (what
    fits is evaluated, rows whose Jacobian does not fit without it, and the trial ends)."""
    served = serve_batch(type(opt).__name__, opt.information, counted, X, jac)
    return None if served is None else (served[0], Feedback(served[1], opt.information))


def counted_problem(
    spec: TrialSpec, problem: ShapeFitProblem, truth: ShapeFitProblem | None
) -> CountedProblem:
    """The trial's counter over its problem, charging a Jacobian its protocol's cost: protocols
    1 and 2 :data:`~contirob_gym.kinematics.JACOBIAN_COST` (the fused kernel), protocol 3
    :func:`~contirob_gym.protocols.protocol3.costs.jacobian_cost` of ``K`` (its own kernel,
    :func:`~contirob_gym.kinematics.evaluate_tangent`). Shared by the in-process and the
    isolated drives, so a trial's numbers do not depend on which ran it."""
    cost = JACOBIAN_COST
    if spec.protocol >= 3:
        from contirob_gym.protocols.protocol3.costs import jacobian_cost

        problem.jacobian_kernel = "tangent"
        cost = jacobian_cost(problem.space.K)
    return CountedProblem(problem, spec.budget, truth=truth, jacobian_cost=cost)


def serve_batch(
    name: str, information: str, counted: CountedProblem, X: np.ndarray, jac: bool
) -> tuple[np.ndarray, Evaluation] | None:
    """Evaluate one batch ``X (n, 2K)`` asked by method ``name`` of class ``information``
    through the counted problem: the checked batch and its evaluation, or ``None`` when the
    budget ended inside the batch (what fits is evaluated, rows whose Jacobian does not fit
    without it, and the trial ends). Shared by the in-process drivers and the isolated worker's
    parent (:mod:`contirob_gym.protocols.protocol3.isolation`)."""
    if jac and information != "gradient":
        raise PermissionError(
            f"{name} (information class {information!r}) asked for a Jacobian; only "
            "class 'gradient' may"
        )
    X = counted.problem.space.check(X, name=f"{name}.ask()")
    cost = counted.jacobian_cost if jac else 1
    left = counted.remaining
    if left is not None and X.shape[0] * cost > left:
        fit = left // cost
        if fit:
            counted.evaluate(X[:fit], jacobian=jac)
        rest = counted.remaining
        if rest:
            counted.evaluate(X[fit : fit + rest])
        return None
    return X, counted.evaluate(X, jacobian=jac)


def _drive_ask_tell(opt: Optimizer, counted: CountedProblem) -> None:
    while not counted.exhausted:
        query = opt.ask()
        if query is None:
            return
        X, jac = (query.X, query.jacobian) if isinstance(query, Query) else (query, False)
        served = _serve(opt, counted, X, jac)
        if served is None:
            return
        opt.tell(*served)
        pop = opt.population()
        if pop is not None:
            counted.add_generation(*pop)


def _drive_direct(opt: RecastOptimizer, counted: CountedProblem) -> None:
    """A callback-style library (:class:`RecastOptimizer`) run in this thread: its objective is
    served inline, in the same order as through :meth:`~RecastOptimizer.ask` /
    :meth:`~RecastOptimizer.tell` and its worker thread, so the numbers are the same, without
    two thread hand-overs per evaluation."""

    def serve(X: np.ndarray, jac: bool) -> Feedback | None:
        if counted.exhausted:
            return None
        served = _serve(opt, counted, X, jac)
        return None if served is None else served[1]

    opt.run_direct(serve)


def _drive_policy(
    agent: _Policy, counted: CountedProblem, spec: TrialSpec, seed: np.random.SeedSequence
) -> None:
    """An RL agent in the env: after each step the runner evaluates the env's coefficients through
    the counted problem, so one env step is one counted evaluation; the budget ends the episode
    (a terminated episode ends the trial, a truncated one restarts)."""
    import gymnasium as gym

    from contirob_gym.envs import published_ids

    with published_ids():  # a published protocol's agent runs in its frozen env on purpose
        env = gym.make(agent.env_id, **agent.env_kwargs(spec.task, spec.split))
    try:
        ids = cast("ContinuumFitEnv", env.unwrapped).targets.ids
        if str(ids[spec.target_index].item()) != spec.target_id:
            raise ValueError(f"env target {spec.target_index} is not {spec.target_id!r}")
        options = {"target_index": spec.target_index}
        obs, _ = env.reset(seed=seed_int(seed), options=options)
        while not counted.exhausted:
            obs, _, terminated, truncated, info = env.step(agent.act(obs))
            counted.evaluate(np.asarray(info["coeffs"], dtype=np.float64)[None, :])
            if terminated:
                return
            if truncated:
                obs, _ = env.reset(options=options)
    finally:
        env.close()


def run_trial(spec: TrialSpec) -> TrialResult:
    """Run one trial; never raises (a failure is a ``failed`` result with its traceback).

    Protocols 1 and 2 run the method in this process; from protocol 3 on it runs isolated in a
    fresh worker process that sees only what its information class allows
    (:func:`contirob_gym.protocols.protocol3.isolation.run_isolated`).
    """
    if spec.protocol >= 3:
        from contirob_gym.protocols.protocol3.isolation import run_isolated

        return run_isolated(spec)
    return run_in_process(spec)


def run_in_process(spec: TrialSpec) -> TrialResult:
    """Run one trial with the method in this process (protocols 1 and 2); never raises."""
    try:
        problem, optimum, truth = make_problem(spec)
        info = get_method(spec.method)
        settings = info.settings_cls(**spec.settings)
        counted = counted_problem(spec, problem, truth)
        start = time.perf_counter()
        seed = np.random.SeedSequence(spec.entropy)
        opt = info.cls(problem.space, spec.budget, seed, settings, repeat=spec.repeat)
        opt.observe_target(problem.ideal_points, problem.ideal_tcp, problem.length)
        try:
            if info.cls.kind == "policy":
                _drive_policy(cast(_Policy, opt), counted, spec, seed)
            elif isinstance(opt, RecastOptimizer):
                _drive_direct(opt, counted)
            else:
                _drive_ask_tell(opt, counted)
        finally:
            opt.close()
        wall = time.perf_counter() - start
        if counted.best_x is None:
            raise RuntimeError(f"method {spec.method!r} finished without evaluating anything")
    except Exception:
        return TrialResult(key=spec.key, status="failed", error=traceback.format_exc())
    return trial_result(spec, counted, optimum, wall)


def trial_result(
    spec: TrialSpec, counted: CountedProblem, optimum: float, wall: float
) -> TrialResult:
    """The ``ok`` result of a finished trial, read off its counter (``counted.best_x`` set).

    From protocol 3 on, each curve point's fitness is the one the method saw
    (:attr:`CountedProblem.seen_curve`, see :class:`TrialResult`).
    """
    assert counted.best_x is not None
    curve = list(counted.curve)
    if spec.protocol >= 3:
        if len(counted.seen_curve) != len(curve):
            raise RuntimeError(
                f"trial {spec.key!r}: {len(counted.seen_curve)} seen values for "
                f"{len(curve)} curve points (the counter's record is inconsistent)"
            )
        curve = [
            (n, seen, m1, m2)
            for (n, _, m1, m2), seen in zip(curve, counted.seen_curve, strict=True)
        ]
    return TrialResult(
        key=spec.key,
        status="ok",
        coeffs=counted.best_x.tolist(),
        mse1=counted.best_mse[0],
        mse2=counted.best_mse[1],
        fitness=counted.best_fitness,
        optimum=optimum,
        evaluations=counted.used,
        wall_time=wall,
        curve=curve,
        generations=[
            (g.index, g.evaluations, g.X.tolist(), g.F.tolist()) for g in counted.generations
        ],
    )
