"""The ask/tell protocol every black-box method implements, and the method registry.

The runner (:mod:`contirob_gym.benchmark.runner`) owns the loop::

    opt = MethodClass(space, budget, seed, settings)
    while budget left:
        X = opt.ask()              # (n, 2K) candidates inside space, a Query, or None when done
        ev = counted.evaluate(X)   # the only evaluation path; counts, times, records
        opt.tell(X, Feedback(ev, opt.information))   # only what the method's class may see
        opt.population()           # (X, F) of the current generation, for population methods

so a method never holds the problem and cannot evaluate past its budget or around the counter
(COCO's suite / observer / solver split, pymoo's ask-and-tell interface). A method of information
class ``gradient`` may ask with ``Query(X, jacobian=True)``; the evaluation then carries the
residual Jacobian, and each row is charged :data:`~contirob_gym.kinematics.JACOBIAN_COST`
evaluations (docs/design.md §5).

Methods register under a name with :func:`register`: the registry maps names to adapter classes,
so the runner looks a method up by its config's name and never branches on it.
"""

from __future__ import annotations

import dataclasses
from abc import ABC, abstractmethod
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, TypeVar

import numpy as np

from contirob_gym.benchmark.problem import SearchSpace

if TYPE_CHECKING:
    import optuna

    from contirob_gym.kinematics import Evaluation

#: What a method sees of an evaluation (docs/design.md §5): the fitness, the two objectives, the
#: 27-vector residual, or the residual and its Jacobian. Each class sees what the ones before it do.
INFORMATION_CLASSES = ("scalar", "objectives", "residual", "gradient")


class Feedback:
    """What a method is told of an evaluation: only what its information class allows.

    The runner wraps every :class:`~contirob_gym.kinematics.Evaluation` in a ``Feedback`` of the
    method's class before :meth:`Optimizer.tell`; reading a field above the class raises
    ``PermissionError`` naming the class (docs/design.md §5).

    Attributes
    ----------
    fitness : ndarray, shape (n,)
        ``MSE1 + MSE2`` (every class).
    F : ndarray, shape (n, 2)
        ``[MSE1, MSE2]`` (``objectives`` and above); also ``mse1``, ``mse2``, shape ``(n,)``.
    residuals : ndarray, shape (n, 27)
        The residual vector (``residual`` and above).
    jacobian : ndarray, shape (n, 27, 2K)
        ``dr/dc`` (``gradient``, when asked for with ``Query(X, jacobian=True)``).
    """

    __slots__ = ("_ev", "_level", "information")

    def __init__(self, evaluation: Evaluation, information: str) -> None:
        if information not in INFORMATION_CLASSES:
            raise ValueError(
                f"information must be one of {INFORMATION_CLASSES}, got {information!r}"
            )
        self._ev = evaluation
        self._level = INFORMATION_CLASSES.index(information)
        self.information = information

    def _need(self, what: str, level: int) -> Any:
        if self._level < level:
            raise PermissionError(
                f"a method of information class {self.information!r} may not read {what!r} "
                f"(needs class {INFORMATION_CLASSES[level]!r} or above)"
            )
        return getattr(self._ev, what)

    def __len__(self) -> int:
        return int(self._ev.fitness.shape[0])

    @property
    def fitness(self) -> np.ndarray:
        return self._ev.fitness

    @property
    def F(self) -> np.ndarray:
        return self._need("F", 1)

    @property
    def mse1(self) -> np.ndarray:
        return self._need("mse1", 1)

    @property
    def mse2(self) -> np.ndarray:
        return self._need("mse2", 1)

    @property
    def residuals(self) -> np.ndarray:
        return self._need("residuals", 2)

    @property
    def jacobian(self) -> np.ndarray:
        J = self._need("jacobian", 3)
        if J is None:
            raise ValueError("no Jacobian: ask with Query(X, jacobian=True)")
        return J


@dataclasses.dataclass(frozen=True)
class Param:
    """One tunable hyperparameter of a method (its Optuna search space, docs/design.md §5).

    Attributes
    ----------
    kind : str
        ``"float"``, ``"int"`` or ``"categorical"``.
    low, high : float
        Range of ``float`` / ``int`` parameters.
    log : bool
        Sample on a log scale.
    choices : tuple
        Values of a ``categorical`` parameter.
    """

    kind: str
    low: float = 0.0
    high: float = 1.0
    log: bool = False
    choices: tuple = ()

    def suggest(self, trial: optuna.Trial, name: str) -> Any:
        """Draw the parameter from an ``optuna.Trial``."""
        if self.kind == "float":
            return trial.suggest_float(name, self.low, self.high, log=self.log)
        if self.kind == "int":
            return trial.suggest_int(name, int(self.low), int(self.high), log=self.log)
        if self.kind == "categorical":
            return trial.suggest_categorical(name, list(self.choices))
        raise ValueError(f"unknown parameter kind {self.kind!r}")


@dataclasses.dataclass(frozen=True)
class NoSettings:
    """A method without settings."""


@dataclasses.dataclass(frozen=True)
class Query:
    """A batch of candidates to evaluate, optionally with the residual Jacobian.

    Attributes
    ----------
    X : ndarray, shape (n, 2K)
        Candidates inside the search space.
    jacobian : bool
        Ask for ``dr/dc`` as well (information class ``gradient`` only); each row then costs
        :data:`~contirob_gym.kinematics.JACOBIAN_COST` evaluations.
    """

    X: np.ndarray
    jacobian: bool = False


class Optimizer(ABC):
    """An ask/tell black-box optimiser over a :class:`SearchSpace`.

    Subclasses set ``Settings`` (a frozen dataclass validated from YAML) and may set
    ``budgeted = False`` for reference methods that run to convergence without a budget.

    Parameters
    ----------
    space : SearchSpace
        Dimension and bounds; the only facts about the problem a method gets.
    budget : int or None
        Evaluations the runner will allow (``None`` for unbudgeted reference methods). The runner
        enforces it; a method may use it to size itself (e.g. NSGA-II's generations).
    seed : numpy.random.SeedSequence
        The trial's seed; every random choice of the method derives from it.
    settings : Settings
        The method's validated settings.
    """

    Settings: ClassVar[type] = NoSettings
    #: Training settings of a trainable method (a dataclass validated from a config's ``train``).
    TrainSettings: ClassVar[type | None] = None
    #: False for reference methods run without a budget limit (reported, not ranked).
    budgeted: ClassVar[bool] = True
    #: The method's information class, one of :data:`INFORMATION_CLASSES`; only ``gradient``
    #: methods may ask for Jacobians.
    information: ClassVar[str] = "objectives"
    #: True when the result does not depend on the seed: the runner then runs one repeat per
    #: target instead of copies (docs/design.md §5).
    deterministic: ClassVar[bool] = False
    #: "ask-tell" for black-box methods; "policy" for RL agents acting in an env.
    kind: ClassVar[str] = "ask-tell"
    #: True for methods that learn from the ``train`` split (PPO, regressors, look-ups): ranked
    #: with the others, with their training cost beside them.
    amortised: ClassVar[bool] = False
    #: Tunable settings and their ranges, for ``contirob tune`` (empty: nothing to tune).
    search_space: ClassVar[dict[str, Param]] = {}
    #: The setting whose sensitivity ``contirob report`` plots (``None``: the first tunable one).
    main_knob: ClassVar[str | None] = None

    def __init__(
        self,
        space: SearchSpace,
        budget: int | None,
        seed: np.random.SeedSequence,
        settings: Any,
        repeat: int = 0,
    ) -> None:
        self.space = space
        self.budget = budget
        self.seed = seed
        self.settings = settings
        self.repeat = repeat

    # -- class-level hooks (defaults; a method overrides what applies to it) ---------------------

    @classmethod
    def resolve_settings(cls, settings: dict, config_dir: Path) -> dict:
        """Settings as loaded from a config in ``config_dir`` (e.g. model paths made absolute)."""
        return settings

    @classmethod
    def identity_settings(cls, settings: dict) -> dict:
        """Settings as they enter a trial's config hash (e.g. a model by content, not path)."""
        return settings

    @classmethod
    def repeats(cls, settings: dict, config_repeats: int) -> int:
        """Trials per target: one for deterministic methods (repeats would be copies), else the
        config's ``repeats``; amortised methods with several trained models run one per model."""
        return 1 if cls.deterministic else int(config_repeats)

    @classmethod
    def own_budget(cls, settings: dict) -> int | None:
        """The budget the settings fix (the paper's 20 x 10 NSGA-II: 200), else ``None``: the
        method then runs at the largest budget and is read off its best-so-far curve."""
        return None

    @classmethod
    def training_cost(cls, settings: dict) -> dict | None:
        """Training cost of an amortised method: ``{"evaluations": int, "seconds": float}``."""
        return None

    # -- per-trial hooks ---------------------------------------------------------------------

    def observe_target(self, points: np.ndarray, tcp: np.ndarray, length: float) -> None:  # noqa: B027
        """What an amortised method sees of the target before its first ask: the sensed division
        points ``(8, 3)``, the TCP vector ``(3,)`` and ``L``. Black-box methods ignore it."""

    @abstractmethod
    def ask(self) -> np.ndarray | Query | None:
        """Next batch of candidates, shape ``(n, 2K)`` inside the bounds (or a :class:`Query`);
        ``None`` when done."""

    @abstractmethod
    def tell(self, X: np.ndarray, evaluation: Feedback) -> None:
        """Receive the evaluation of the batch last asked for, restricted to the method's
        information class (:class:`Feedback`)."""

    def population(self) -> tuple[np.ndarray, np.ndarray | None] | None:
        """The current generation ``(X (m, 2K), F (m, 2) or None)`` for population methods, else
        None (``F = None``: the observer evaluates it, uncounted)."""
        return None

    def close(self) -> None:  # noqa: B027 - optional hook
        """Release resources (threads, envs); called once at the end of every trial."""


@dataclasses.dataclass(frozen=True)
class MethodInfo:
    """A registry entry.

    Attributes
    ----------
    name : str
        Registry name used in configs (``"nsga2-paper"``).
    cls : type
        The adapter class (an :class:`Optimizer` or a policy adapter).
    summary : str
        One line for tables and ``--help``.
    """

    name: str
    cls: type[Optimizer]
    summary: str

    @property
    def settings_cls(self) -> type:
        """Frozen dataclass of the method's settings."""
        return self.cls.Settings

    @property
    def information(self) -> str:
        """The method's information class (:data:`INFORMATION_CLASSES`)."""
        return str(self.cls.information)

    @property
    def budgeted(self) -> bool:
        """Whether the method runs at the benchmark budget (False: unbudgeted reference)."""
        return bool(self.cls.budgeted)

    @property
    def amortised(self) -> bool:
        """Whether the method learns from the train split."""
        return bool(self.cls.amortised)

    @property
    def deterministic(self) -> bool:
        """Whether the result does not depend on the trial's seed."""
        return bool(self.cls.deterministic)


#: Name -> method. Filled by :func:`register` when :mod:`contirob_gym.benchmark.methods` imports.
REGISTRY: dict[str, MethodInfo] = {}


_OptimizerT = TypeVar("_OptimizerT", bound="type[Optimizer]")


def register(name: str, summary: str) -> Callable[[_OptimizerT], _OptimizerT]:
    """Class decorator adding an adapter to :data:`REGISTRY` under ``name``."""

    def deco(cls: _OptimizerT) -> _OptimizerT:
        if name in REGISTRY and REGISTRY[name].cls is not cls:
            raise ValueError(f"method name {name!r} is already registered")
        if not (isinstance(cls, type) and issubclass(cls, Optimizer)):
            raise TypeError(f"{cls!r} must subclass Optimizer")
        if not dataclasses.is_dataclass(cls.Settings):
            raise TypeError(f"{cls.__name__}.Settings must be a dataclass")
        if cls.information not in INFORMATION_CLASSES:
            raise TypeError(
                f"{cls.__name__}.information must be one of {INFORMATION_CLASSES}, "
                f"got {cls.information!r}"
            )
        fields = {f.name for f in dataclasses.fields(cls.Settings)}
        unknown = sorted(set(cls.search_space) - fields)
        if unknown:
            raise TypeError(f"{cls.__name__}.search_space names unknown settings {unknown}")
        REGISTRY[name] = MethodInfo(name, cls, summary)
        return cls

    return deco


def get_method(name: str) -> MethodInfo:
    """Registry look-up; ``ValueError`` listing the registered names.

    The registry is filled when :mod:`contirob_gym.benchmark` is imported (it imports
    :mod:`contirob_gym.benchmark.methods`), not on first look-up.
    """
    try:
        return REGISTRY[name]
    except KeyError:
        raise ValueError(
            f"unknown method {name!r}; registered methods: {sorted(REGISTRY)}"
        ) from None


def seed_int(seed: np.random.SeedSequence, low: int = 1) -> int:
    """A 31-bit integer seed in ``[low, 2**31 - 1]`` from a SeedSequence (never 0 by default).

    For libraries that take an ``int`` seed (``cma`` treats 0 as "seed from the clock").
    """
    value = int(seed.generate_state(1, np.uint32)[0]) % (2**31 - 1 - low)
    return value + low
