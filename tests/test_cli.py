"""The ``contirob`` dispatcher's own help and version, and the dataclass-to-argparse helper."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import pytest

import contirob_gym
from contirob_gym.benchmark.cli import parse_dataclass_args
from contirob_gym.cli import COMMANDS, main

# --- contirob --help / group --help / --version --------------------------------------------------


def _subcommands(group: str) -> list[str]:
    return [" ".join(k) for k in COMMANDS if len(k) > 1 and k[0] == group]


@pytest.mark.parametrize("group", ["bench", "train"])
@pytest.mark.parametrize("flag", ["--help", "-h"])
def test_group_help_lists_its_subcommands(group, flag, capsys):
    assert main([group, flag]) == 0
    out, err = capsys.readouterr()
    assert "unknown command" not in out + err
    subs = _subcommands(group)
    assert subs  # the group exists in the command table
    for sub in subs:
        line = next(ln for ln in out.splitlines() if ln.strip().startswith(sub + " "))
        assert COMMANDS[tuple(sub.split())][1] in line  # each with its one-line help
    others = [" ".join(k) for k in COMMANDS if k[0] != group]
    assert not any(f"  {o} " in out for o in others)  # only the group's own commands


def test_group_without_subcommand_or_with_an_unknown_one_fails_listing_the_group(capsys):
    assert main(["bench"]) == 2
    err = capsys.readouterr().err
    assert "needs a sub-command" in err and "bench kinematics" in err
    assert main(["bench", "nope"]) == 2
    err = capsys.readouterr().err
    assert "unknown command 'bench nope'" in err and "bench env" in err


@pytest.mark.parametrize("flag", ["--version", "-V"])
def test_version_prints_the_package_version(flag, capsys):
    assert main([flag]) == 0
    assert capsys.readouterr().out.strip() == f"contirob-gym {contirob_gym.__version__}"


def test_top_level_help_and_unknown_command(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    assert "--version" in out and all(" ".join(k) in out for k in COMMANDS)
    assert main(["nope"]) == 2
    assert "unknown command 'nope'" in capsys.readouterr().err


def test_console_script_answers_group_help_and_version():
    """The installed ``contirob`` entry point, in a fresh process."""
    code = "import sys; from contirob_gym.cli import main; raise SystemExit(main())"

    def run(*args):
        return subprocess.run([sys.executable, "-c", code, *args], capture_output=True,
                              text=True, timeout=120)  # fmt: skip

    res = run("bench", "--help")
    assert res.returncode == 0, res.stderr
    assert "bench kinematics" in res.stdout and "unknown command" not in res.stderr
    res = run("--version")
    assert res.returncode == 0 and res.stdout.strip() == f"contirob-gym {contirob_gym.__version__}"


# --- parse_dataclass_args ------------------------------------------------------------------------


@dataclass
class Args:
    verbose: bool = True
    quiet: bool = False
    n: int = 3
    x: float = 0.5
    name: str = "run"
    out: Path = Path("runs")
    limit: int | None = None
    tol: float | None = 1e-3
    label: str | None = None
    sizes_seed: int = field(default=7, metadata={"help": "a seed, 100% documented"})


def parse(*argv: str) -> Args:
    return parse_dataclass_args(Args, "Doc.", list(argv))


def test_defaults_are_kept():
    assert parse() == Args()


@pytest.mark.parametrize(
    ("text", "value"),
    [("true", True), ("True", True), ("TRUE", True), ("1", True), ("yes", True), ("YES", True),
     ("false", False), ("False", False), ("FALSE", False), ("0", False), ("no", False),
     ("No", False)],
)  # fmt: skip
def test_bool_accepts_true_false_1_0_yes_no_in_any_case(text, value):
    assert parse("--verbose", text).verbose is value
    assert parse("--quiet", text).quiet is value


def test_bool_flag_alone_is_true():
    assert parse("--quiet").quiet is True


@pytest.mark.parametrize("text", ["maybe", "", "2", "t", "on", "nope"])
def test_bool_refuses_anything_else_naming_the_option(text, capsys):
    with pytest.raises(SystemExit) as exc:
        parse("--verbose", text)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "--verbose" in err and repr(text) in err


def test_int_float_str_path():
    a = parse("--n", "-4", "--x", "2.5e-3", "--name", "none", "--out", "a/b")
    assert (a.n, a.x, a.name, a.out) == (-4, 2.5e-3, "none", Path("a/b"))
    assert type(a.n) is int and type(a.x) is float


@pytest.mark.parametrize(("argv", "option"), [(["--n", "1.5"], "--n"), (["--x", "abc"], "--x"),
                                              (["--limit", "ten"], "--limit")])  # fmt: skip
def test_bad_numbers_exit_naming_the_option(argv, option, capsys):
    with pytest.raises(SystemExit) as exc:
        parse(*argv)
    assert exc.value.code == 2 and option in capsys.readouterr().err


@pytest.mark.parametrize("none", ["none", "None", "NULL", "null"])
def test_optional_fields_accept_a_value_or_none(none):
    a = parse("--limit", "12", "--tol", "0.25", "--label", "best")
    assert (a.limit, a.tol, a.label) == (12, 0.25, "best")
    assert type(a.limit) is int and type(a.tol) is float
    b = parse("--limit", none, "--tol", none, "--label", none)
    assert (b.limit, b.tol, b.label) == (None, None, None)


def test_required_fields_default_factories_and_help(capsys):
    @dataclass
    class Req:
        target: int
        items: str = field(default_factory=lambda: "abc")

    assert parse_dataclass_args(Req, None, ["--target", "5"]) == Req(5, "abc")
    with pytest.raises(SystemExit):
        parse_dataclass_args(Req, None, [])
    assert "--target" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        parse_dataclass_args(Args, "One line.\n\nMore.", ["--help"])
    assert exc.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "100% documented (default: 7)" in text and "One line." in text and "More." not in text


def test_unsupported_field_types_are_named():
    @dataclass
    class Bad:
        sizes: list[int] = field(default_factory=list)

    with pytest.raises(TypeError, match=r"Bad\.sizes"):
        parse_dataclass_args(Bad, None, [])


@pytest.mark.parametrize("script", ["compare", "paper_ea", "tune_nsga2"])
def test_the_baseline_scripts_args_parse(script, monkeypatch):
    path = Path(__file__).resolve().parent.parent / "baselines" / f"{script}.py"
    spec = importlib.util.spec_from_file_location(f"_baseline_{script}", path)
    module = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, spec.name, module)
    spec.loader.exec_module(module)
    args = parse_dataclass_args(module.Args, module.__doc__, ["--workers", "3"])
    assert args == module.Args(workers=3)
