"""YAML configs validated on load: unknown keys and wrong types are errors that name the key and
the file, so a misspelt setting never silently falls back to its default. Shared by the benchmark
configs and the dataset configs.
"""

from __future__ import annotations

import argparse
import dataclasses
import shutil
import sys
import types
import typing
from pathlib import Path

import yaml


class ConfigError(ValueError):
    """A config file is invalid; the message names the file and the key."""


def read_yaml(path: Path) -> dict:
    if not path.is_file():
        raise ConfigError(f"{path}: config file not found")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML: {exc}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping at the top level")
    return data


def check_keys(data: dict, allowed: set[str], where: str, path: Path) -> None:
    for key in data:
        if key not in allowed:
            raise ConfigError(
                f"{path}: unknown key '{where}{key}'; valid keys: {', '.join(sorted(allowed))}"
            )


def type_ok(value: object, annotation: typing.Any) -> bool:
    origin = typing.get_origin(annotation)
    if origin in (typing.Union, types.UnionType):
        return any(type_ok(value, a) for a in typing.get_args(annotation))
    if annotation is type(None):
        return value is None
    if annotation is bool:
        return isinstance(value, bool)
    if annotation is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if annotation is float:
        return isinstance(value, int | float) and not isinstance(value, bool)
    if origin in (list, tuple):
        (inner, *_) = typing.get_args(annotation) or (typing.Any,)
        return isinstance(value, list) and all(type_ok(v, inner) for v in value)
    if origin is dict or annotation is dict:
        return isinstance(value, dict)
    if annotation is typing.Any:
        return True
    return isinstance(value, annotation)


def validate_settings(cls: type, data: dict | None, where: str, path: Path) -> dict:
    """Check ``data`` against the fields of dataclass ``cls``; returns the full resolved dict.

    Raises
    ------
    ConfigError
        Unknown key, wrong type, or a value the dataclass rejects.
    """
    data = {} if data is None else data
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: {where} must be a mapping, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    fields = {f.name for f in dataclasses.fields(cls)}
    check_keys(data, fields, where + ".", path)
    for key, value in data.items():
        if not type_ok(value, hints[key]):
            raise ConfigError(
                f"{path}: {where}.{key} must be {hints[key]}, "
                f"got {value!r} ({type(value).__name__})"
            )
    try:
        obj = cls(**data)
    except ValueError as exc:
        raise ConfigError(f"{path}: {where}: {exc}") from None
    return dataclasses.asdict(obj)


# --- shipped configs, resolvable by name --------------------------------------------------------

#: Kinds of shipped config -> (folder under the configs root, file-name pattern with ``{name}``).
CONFIG_KINDS: dict[str, tuple[str, str]] = {
    "benchmark": ("benchmark", "{name}.yaml"),
    "method": ("methods", "{name}.yaml"),
    "dataset": (".", "dataset_{name}.yaml"),
    "tracking": ("tracking", "{name}.yaml"),
}

#: Where a wheel keeps the shipped configs and models (copied there from the repository's
#: ``configs/`` when the wheel is built; see ``setup.py``).
PACKAGED_CONFIGS = Path(__file__).resolve().parent / "_configs"
#: The repository's ``configs/`` (the one source), used in a source checkout.
REPOSITORY_CONFIGS = Path(__file__).resolve().parents[1] / "configs"


def configs_root() -> Path | None:
    """The folder of the shipped configs: inside the installed package for a wheel, else the
    repository's ``configs/`` of a source checkout; ``None`` when neither exists."""
    for root in (PACKAGED_CONFIGS, REPOSITORY_CONFIGS):
        if (root / "benchmark").is_dir() and (root / "methods").is_dir():
            return root
    return None


def is_packaged(path: str | Path) -> bool:
    """Whether ``path`` lies inside the installed package's shipped configs (read-only: commands
    that write beside a config write elsewhere for these)."""
    try:
        Path(path).resolve().relative_to(PACKAGED_CONFIGS)
    except ValueError:
        return False
    return True


def shipped_configs(kind: str) -> dict[str, Path]:
    """Name -> path of every shipped config of ``kind`` (``benchmark``, ``method``, ``dataset``,
    ``tracking``), sorted by name; names are paths relative to the kind's folder without
    ``.yaml`` (``quick``, ``v2/paper``, ``tuned/paper/cmaes``, ``v1``)."""
    if kind not in CONFIG_KINDS:
        raise ValueError(f"unknown config kind {kind!r}; valid kinds: {', '.join(CONFIG_KINDS)}")
    root = configs_root()
    if root is None:
        return {}
    folder, pattern = CONFIG_KINDS[kind]
    prefix, suffix = pattern.split("{name}")
    base = (root / folder).resolve()
    files = base.glob(pattern.replace("{name}", "*")) if folder == "." else base.rglob("*.yaml")
    out = {}
    for path in files:
        rel = path.relative_to(base).as_posix()
        if rel.startswith(prefix) and rel.endswith(suffix):
            out[rel[len(prefix) : len(rel) - len(suffix)]] = path
    return dict(sorted(out.items()))


def resolve_config(arg: str | Path, kind: str) -> Path:
    """The config file that a command-line argument names: an existing file path as given, else
    the shipped config of that name (``contirob run quick`` = ``configs/benchmark/quick.yaml``).

    Raises
    ------
    ConfigError
        Neither a file nor a shipped name; the message lists the shipped names of ``kind``.
    """
    path = Path(arg)
    if path.is_file():
        return path
    names = shipped_configs(kind)
    key = str(arg).removesuffix(".yaml").replace("\\", "/")
    if kind == "dataset":
        key = key.removeprefix("dataset_")
    if key in names:
        return names[key]
    listing = ", ".join(names) if names else "none (no shipped configs in this installation)"
    raise ConfigError(
        f"{arg}: config file not found, and not the name of a shipped {kind} config; "
        f"shipped {kind} configs: {listing} (`contirob configs` lists them all)"
    )


def working_copy(path: Path, out: str | Path | None = None) -> Path:
    """The config that a command writing beside its config (training, tuning) should use.

    A config in the repository or the user's folder is used in place unless ``out`` is given; a
    config shipped inside an installed package is never written beside, so it is copied into
    ``out`` (default: the current folder) and the copy is returned: the new models, curves and
    studies go beside the copy, and the copy refers to them.

    Raises
    ------
    ConfigError
        The copy's place holds a different file of the same name.
    """
    path = Path(path)
    if out is None and not is_packaged(path):
        return path
    folder = Path.cwd() if out is None else Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    target = folder / path.name
    if target.resolve() == path.resolve():
        return path
    if target.exists() and target.read_bytes() != path.read_bytes():
        raise ConfigError(
            f"{target} exists and differs from the config {path}; remove it or choose another "
            "--out folder"
        )
    shutil.copyfile(path, target)
    return target


def add_config_arguments(parser: argparse.ArgumentParser, example: str, verb: str) -> None:
    """The ``config`` and ``--out`` arguments of a command that writes beside its method config
    (``verb``: what it does with the copy, e.g. ``train``); see :func:`working_copy`."""
    parser.add_argument("config", help=f"method YAML file or shipped name, e.g. {example}")
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        help=f"{verb} a copy of the config in this folder (default: in place; the current folder "
        "for a config shipped in an installed package)",
    )


def _description(path: Path) -> str:
    """A config's one-line description: its ``description`` key, else its first comment."""
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError:
        data = None
    if isinstance(data, dict) and isinstance(data.get("description"), str):
        return data["description"]
    for line in path.read_text().splitlines():
        if line.startswith("#"):
            return line.lstrip("# ").strip()
    return ""


def configs_main(argv: list[str] | None = None, prog: str = "contirob configs") -> int:
    """``contirob configs [KIND]``: list the shipped configs by name, with their descriptions."""
    parser = argparse.ArgumentParser(
        prog=prog,
        description="List the shipped configs: every command that takes a config accepts a "
        "path to a YAML file or one of these names (e.g. `contirob run quick`, `contirob run "
        "v2/paper`, `contirob train ppo ppo`, `contirob generate-dataset v1`).",
    )
    parser.add_argument("kind", nargs="?", choices=sorted(CONFIG_KINDS), help="only this kind")
    parser.add_argument("--paths", action="store_true", help="print each config's file path")
    args = parser.parse_args(argv)
    root = configs_root()
    if root is None:
        print(f"{prog}: no shipped configs in this installation", file=sys.stderr)
        return 2
    print(f"shipped configs in {root}")
    commands = {
        "benchmark": "contirob run NAME",
        "method": "contirob train ppo|regressor NAME, contirob tune NAME --task T",
        "dataset": "contirob generate-dataset NAME --out DIR",
        "tracking": "contirob track NAME",
    }
    for kind in [args.kind] if args.kind else list(CONFIG_KINDS):
        names = shipped_configs(kind)
        print(f"\n{kind} ({commands[kind]}): {len(names)}")
        width = max((len(n) for n in names), default=0)
        for name, path in names.items():
            extra = str(path) if args.paths else _description(path)
            room = max(100 - width - 4, 20)
            if len(extra) > room and not args.paths:
                extra = extra[: room - 3].rstrip() + "..."
            print(f"  {name:<{width}}  {extra}")
    return 0
