"""Benchmark and method configs: YAML validated on load (a misspelt key is an error naming it).

A benchmark config (``configs/benchmark/*.yaml``)::

    name: quick            # run name (default output folder runs/<name>)
    task: synthetic        # contirob_gym.tasks name
    split: test            # leaderboards use test only
    targets: 10            # first n targets, "all", or a list of indices
    repeats: 2             # seeds per (method, target)
    seed: 0                # run seed
    protocol: 2            # benchmark protocol (docs/design.md §5; default 2)
    budgets: [20, 50, 200, 1000]   # protocol 2: the budget ladder; trials run at the largest
    budget: 200            # protocol 1: evaluations per trial (protocol 2: max of budgets)
    methods:               # method configs, by name (../methods/<name>.yaml) or mapping
      - random
      - {config: ../methods/cmaes.yaml, label: cmaes-wide, settings: {sigma0: 0.3}}

A method config (``configs/methods/*.yaml``)::

    method: cmaes          # registry name
    description: ...       # optional
    settings: {...}        # the adapter's Settings fields
    train: {...}           # only for trainable methods (PPO): training settings

Any unknown or misspelt key raises :class:`ConfigError` naming the key and the file.
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from contirob_gym._config_io import (
    ConfigError,
    check_keys,
    read_yaml,
    resolve_config,
    type_ok,
    validate_settings,
    working_copy,
)
from contirob_gym.benchmark.protocol import get_method

BENCHMARK_KEYS = {"name", "description", "task", "split", "targets", "repeats", "seed", "budget",
                  "budgets", "protocol", "methods"}  # fmt: skip
#: Protocol 2's budget ladder (docs/design.md §5).
BUDGET_LADDER = (20, 50, 200, 1000)
METHOD_KEYS = {"method", "description", "settings", "train"}
ENTRY_KEYS = {"config", "label", "settings"}


@dataclass(frozen=True)
class MethodEntry:
    """A method of a run: label, registry name, resolved settings, source file."""

    label: str
    method: str
    settings: dict
    source: str
    train: dict | None = None


def load_method_config(
    path: str | Path,
    overrides: dict | None = None,
    label: str | None = None,
    overrides_from: tuple[Path, str] | None = None,
) -> MethodEntry:
    """Load and validate a method config, applying ``overrides`` to its settings.

    ``overrides_from`` is ``(file, where)`` of the overrides, named in their errors.
    """
    path = Path(path)
    data = read_yaml(path)
    check_keys(data, METHOD_KEYS, "", path)
    if "method" not in data:
        raise ConfigError(f"{path}: missing key 'method' (a registered method name)")
    try:
        info = get_method(data["method"])
    except ValueError as exc:
        raise ConfigError(f"{path}: method: {exc}") from None
    settings = dict(data.get("settings") or {})
    validate_settings(info.settings_cls, settings, "settings", path)
    if overrides:
        src, where = overrides_from or (path, "settings")
        if not isinstance(overrides, dict):
            raise ConfigError(f"{src}: {where} must be a mapping")
        check_keys(overrides, {f.name for f in dataclasses.fields(info.settings_cls)},
                    where + ".", src)  # fmt: skip
        settings.update(overrides)
        resolved = validate_settings(info.settings_cls, settings, where, src)
    else:
        resolved = validate_settings(info.settings_cls, settings, "settings", path)
    try:
        resolved = info.cls.resolve_settings(resolved, path.parent)
    except ValueError as exc:  # e.g. a model file that is not the one its training record names
        raise ConfigError(f"{path}: {exc}") from None
    train = None
    train_cls = info.cls.TrainSettings
    if "train" in data:
        if train_cls is None:
            raise ConfigError(f"{path}: unknown key 'train': method {info.name!r} is not trained")
        train = validate_settings(train_cls, data["train"], "train", path)
    elif train_cls is not None:
        train = validate_settings(train_cls, {}, "train", path)
    return MethodEntry(label or info.name, info.name, resolved, str(path), train)


def load_method_config_or_report(path: str | Path, prog: str) -> MethodEntry | None:
    """:func:`load_method_config` for a command-line entry point: the entry, or ``None`` after
    printing the :class:`ConfigError` as ``<prog>: <message>`` on stderr (the command then
    exits with status 2).

    Parameters
    ----------
    path : str or Path
        The method config.
    prog : str
        The command's name, prefixed to the message.

    Returns
    -------
    MethodEntry or None
        The validated config, ``None`` when it is invalid.
    """
    try:
        return load_method_config(path)
    except ConfigError as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return None


def method_config_for_command(
    arg: str | Path, prog: str, out: str | Path | None = None, copy: bool = True
) -> tuple[Path, MethodEntry] | None:
    """The method config a command-line argument names (a YAML path or a shipped name such as
    ``ppo``), loaded; for commands that write beside it (``copy``), a packaged config is first
    copied into ``out`` (:func:`contirob_gym._config_io.working_copy`).

    Returns
    -------
    (Path, MethodEntry) or None
        The config file used and its validated entry; ``None`` after printing the
        :class:`ConfigError` as ``<prog>: <message>`` on stderr (exit status 2).
    """
    try:
        path = resolve_config(arg, "method")
        if copy:
            path = working_copy(path, out)
    except ConfigError as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return None
    entry = load_method_config_or_report(path, prog)
    return None if entry is None else (path, entry)


@dataclass(frozen=True)
class BenchmarkConfig:
    """A validated benchmark run config (see the module docstring)."""

    name: str
    task: str
    split: str
    targets: int | Literal["all"] | tuple[int, ...]
    repeats: int
    seed: int
    budget: int
    methods: tuple[MethodEntry, ...]
    source: str
    description: str = ""
    protocol: int = 2
    budgets: tuple[int, ...] = ()

    def target_indices(self, n_available: int) -> list[int]:
        """Indices of the targets in the split (``n_available`` shapes)."""
        if self.targets == "all":
            return list(range(n_available))
        if isinstance(self.targets, int):
            if self.targets > n_available:
                raise ConfigError(
                    f"{self.source}: targets={self.targets} but the split has {n_available} shapes"
                )
            return list(range(self.targets))
        bad = [i for i in self.targets if not 0 <= i < n_available]
        if bad:
            raise ConfigError(f"{self.source}: targets {bad} out of range [0, {n_available})")
        return list(self.targets)

    def resolved(self) -> dict:
        """Plain-data resolved config (stored with the run)."""
        out = dataclasses.asdict(self)
        out["targets"] = list(self.targets) if isinstance(self.targets, tuple) else self.targets
        out["methods"] = [dataclasses.asdict(m) for m in self.methods]
        return out


def _require(
    data: dict,
    key: str,
    kind: object,
    path: Path,
    check: Callable[[Any], bool] | None = None,
    what: str = "",
) -> Any:
    if key not in data:
        raise ConfigError(f"{path}: missing key {key!r}")
    value = data[key]
    if not type_ok(value, kind) or (check is not None and not check(value)):
        raise ConfigError(f"{path}: {key} must be {what or kind}, got {value!r}")
    return value


def load_benchmark_config(path: str | Path) -> BenchmarkConfig:
    """Load and validate a benchmark config and every method config it names."""
    path = Path(path)
    data = read_yaml(path)
    check_keys(data, BENCHMARK_KEYS, "", path)
    from contirob_gym.datasets import SPLITS
    from contirob_gym.tasks import PROTOCOLS, tasks

    protocol = data.get("protocol", 2)
    if not type_ok(protocol, int) or protocol not in PROTOCOLS:
        raise ConfigError(f"{path}: protocol must be one of {list(PROTOCOLS)}, got {protocol!r}")
    registry = tasks(protocol)
    task = _require(data, "task", str, path, lambda v: v in registry, f"one of {sorted(registry)}")
    split = data.get("split", "test")
    if split not in SPLITS:
        raise ConfigError(f"{path}: split must be one of {list(SPLITS)}, got {split!r}")
    targets = data.get("targets", "all")
    if not (targets == "all" or (type_ok(targets, int) and targets >= 1)
            or (type_ok(targets, list[int]) and targets)):  # fmt: skip
        raise ConfigError(f"{path}: targets must be 'all', an int >= 1 or a list of indices")
    repeats = _require(data, "repeats", int, path, lambda v: v >= 1, "an integer >= 1")
    seed = _require(data, "seed", int, path, lambda v: v >= 0, "an integer >= 0")
    if protocol == 1:
        if "budgets" in data:
            raise ConfigError(f"{path}: budgets is a protocol-2 key; protocol 1 has one budget")
        budget = _require(data, "budget", int, path, lambda v: v >= 1, "an integer >= 1")
        budgets: tuple[int, ...] = (budget,)
    else:
        if "budgets" in data:
            raw = data["budgets"]
            if not (type_ok(raw, list[int]) and raw and all(b >= 1 for b in raw)
                    and raw == sorted(set(raw))):  # fmt: skip
                raise ConfigError(
                    f"{path}: budgets must be increasing positive integers, got {raw!r}"
                )
            budgets = tuple(raw)
            budget = data.get("budget", budgets[-1])
            if budget != budgets[-1]:
                raise ConfigError(
                    f"{path}: budget ({budget!r}) must equal the largest of budgets "
                    f"({budgets[-1]}): protocol-2 trials run at the largest budget"
                )
        elif "budget" in data:  # one budget: the ladder's rungs below it, then the budget
            budget = _require(data, "budget", int, path, lambda v: v >= 1, "an integer >= 1")
            budgets = (*(b for b in BUDGET_LADDER if b < budget), budget)
        else:
            budgets = BUDGET_LADDER
            budget = budgets[-1]
    raw_methods = _require(data, "methods", list, path, bool, "a non-empty list")
    methods = []
    for i, item in enumerate(raw_methods):
        if isinstance(item, str):
            entry = load_method_config(path.parent.parent / "methods" / f"{item}.yaml")
        elif isinstance(item, dict):
            check_keys(item, ENTRY_KEYS, f"methods[{i}].", path)
            if "config" not in item:
                raise ConfigError(f"{path}: methods[{i}] needs a 'config' (a method YAML path)")
            entry = load_method_config(
                path.parent / item["config"],
                item.get("settings"),
                item.get("label"),
                (path, f"methods[{i}].settings"),
            )
        else:
            raise ConfigError(f"{path}: methods[{i}] must be a name or a mapping")
        methods.append(entry)
    labels = [m.label for m in methods]
    dupes = sorted({x for x in labels if labels.count(x) > 1})
    if dupes:
        raise ConfigError(f"{path}: duplicate method labels {dupes}; give entries a 'label'")
    name = data.get("name", path.stem)
    return BenchmarkConfig(
        name=str(name),
        task=task,
        split=split,
        targets=tuple(targets) if isinstance(targets, list) else targets,
        repeats=repeats,
        seed=seed,
        budget=budget,
        methods=tuple(methods),
        source=str(path),
        description=str(data.get("description", "")),
        protocol=protocol,
        budgets=budgets,
    )
