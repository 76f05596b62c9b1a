"""The ask/tell protocol every black-box method implements, and the method registry.

The runner (:mod:`contirob_gym.benchmark.runner`) owns the loop::

    opt = MethodClass(space, budget, seed, settings)
    while budget left:
        X = opt.ask()              # (n, 2K) candidates inside space, a Query, or None when done
        ev = counted.evaluate(X)   # the only evaluation path; counts, times, records
        opt.tell(X, ev)
        opt.population()           # (X, F) of the current generation, for population methods

A method of information class ``gradient`` may ask with ``Query(X, jacobian=True)``; the
evaluation then carries the residual Jacobian, and each row is charged
:data:`~contirob_gym.kinematics.JACOBIAN_COST` evaluations (DESIGN.md section 5).

so a method never holds the problem and cannot evaluate past its budget or around the counter
(COCO's suite / observer / solver split, pymoo's ask-and-tell interface). Methods register under a
name with :func:`register`; the registry maps names to adapter classes (STYLE item 3).
"""

from __future__ import annotations

import dataclasses
from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import ClassVar

import numpy as np

from contirob_gym.benchmark.problem import Evaluation, SearchSpace

#: What a method sees of an evaluation (DESIGN.md section 5): the fitness, the two objectives, the
#: 27-vector residual, or the residual and its Jacobian.
INFORMATION_CLASSES = ("scalar", "objectives", "residual", "gradient")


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
    #: False for reference methods run without a budget limit (reported, not ranked).
    budgeted: ClassVar[bool] = True
    #: The method's information class, one of :data:`INFORMATION_CLASSES`; only ``gradient``
    #: methods may ask for Jacobians.
    information: ClassVar[str] = "objectives"
    #: True when the result does not depend on the seed: the runner then runs one repeat per
    #: target instead of copies (DESIGN.md section 5).
    deterministic: ClassVar[bool] = False
    #: "ask-tell" for black-box methods; "policy" for RL agents acting in ContinuumFit-v0.
    kind: ClassVar[str] = "ask-tell"

    def __init__(
        self, space: SearchSpace, budget: int | None, seed: np.random.SeedSequence, settings
    ) -> None:
        self.space = space
        self.budget = budget
        self.seed = seed
        self.settings = settings

    @abstractmethod
    def ask(self) -> np.ndarray | Query | None:
        """Next batch of candidates, shape ``(n, 2K)`` inside the bounds (or a :class:`Query`);
        ``None`` when done."""

    @abstractmethod
    def tell(self, X: np.ndarray, evaluation: Evaluation) -> None:
        """Receive the evaluation of the batch last asked for."""

    def population(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The current generation ``(X (m, 2K), F (m, 2))`` for population methods, else None."""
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
    cls: type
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


#: Name -> method. Filled by :func:`register` when :mod:`contirob_gym.benchmark.methods` imports.
REGISTRY: dict[str, MethodInfo] = {}


def register(name: str, summary: str) -> Callable[[type], type]:
    """Class decorator adding an adapter to :data:`REGISTRY` under ``name``."""

    def deco(cls: type) -> type:
        if name in REGISTRY and REGISTRY[name].cls is not cls:
            raise ValueError(f"method name {name!r} is already registered")
        if not dataclasses.is_dataclass(cls.Settings):
            raise TypeError(f"{cls.__name__}.Settings must be a dataclass")
        if getattr(cls, "information", None) not in INFORMATION_CLASSES:
            raise TypeError(
                f"{cls.__name__}.information must be one of {INFORMATION_CLASSES}, "
                f"got {getattr(cls, 'information', None)!r}"
            )
        REGISTRY[name] = MethodInfo(name, cls, summary)
        return cls

    return deco


def get_method(name: str) -> MethodInfo:
    """Registry look-up; ``ValueError`` listing the registered names."""
    import contirob_gym.benchmark.methods  # noqa: F401  (fills the registry)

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
