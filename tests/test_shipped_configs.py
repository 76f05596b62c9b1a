"""Shipped configs resolvable by name (``contirob run quick``), ``contirob configs``, working
copies of packaged configs, and model files checked against their training records."""

from __future__ import annotations

import ast
import json
import subprocess
from pathlib import Path

import pytest

import contirob_gym._config_io as cio
from contirob_gym._config_io import (
    ConfigError,
    configs_main,
    resolve_config,
    shipped_configs,
    working_copy,
)
from contirob_gym.benchmark.cli import run_main
from contirob_gym.benchmark.methods._models import checked_sha256, file_sha256, record_path

REPO = Path(__file__).resolve().parents[1]


def test_the_repository_configs_are_the_shipped_ones_in_a_checkout():
    assert cio.configs_root() == REPO / "configs"


@pytest.mark.parametrize(
    "kind, name, rel",
    [
        ("benchmark", "quick", "benchmark/quick.yaml"),
        ("benchmark", "paper", "benchmark/paper.yaml"),
        ("benchmark", "v2/s-shape", "benchmark/v2/s-shape.yaml"),
        ("benchmark", "v2/s-shape.yaml", "benchmark/v2/s-shape.yaml"),
        ("method", "ppo", "methods/ppo.yaml"),
        ("method", "tuned/paper/cmaes", "methods/tuned/paper/cmaes.yaml"),
        ("dataset", "v1", "dataset_v1.yaml"),
        ("dataset", "dataset_v0", "dataset_v0.yaml"),
        ("tracking", "v1", "tracking/v1.yaml"),
    ],
)
def test_names_resolve_to_the_shipped_files(kind, name, rel):
    assert resolve_config(name, kind) == (REPO / "configs" / rel).resolve()


def test_a_path_is_used_as_given_even_where_a_name_would_match(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "quick").write_text("name: mine\n")
    assert resolve_config("quick", "benchmark") == Path("quick")


def test_an_unknown_name_lists_the_shipped_names():
    with pytest.raises(ConfigError, match=r"nope: config file not found.*shipped benchmark "
                       r"configs: paper, paper-synthetic, protocol3/tiny, .*quick"):  # fmt: skip
        resolve_config("nope", "benchmark")
    with pytest.raises(ValueError, match="unknown config kind 'model'"):
        shipped_configs("model")


def test_every_shipped_name_resolves_to_a_yaml_of_its_kind():
    for kind in cio.CONFIG_KINDS:
        names = shipped_configs(kind)
        assert names, kind
        for name, path in names.items():
            assert path.suffix == ".yaml" and path.is_file()
            assert resolve_config(name, kind) == path


def test_run_with_an_unknown_name_exits_2_naming_it(capsys):
    assert run_main(["no-such-benchmark"]) == 2
    assert "no-such-benchmark: config file not found" in capsys.readouterr().err


def test_contirob_configs_lists_every_kind_with_descriptions(capsys):
    assert configs_main([]) == 0
    out = capsys.readouterr().out
    for kind in cio.CONFIG_KINDS:
        assert f"\n{kind} (" in out
    assert "  quick " in out and "  v2/paper " in out and "  tuned/paper/cmaes " in out
    assert configs_main(["tracking", "--paths"]) == 0
    assert str(REPO / "configs" / "tracking" / "v1.yaml") in capsys.readouterr().out


def test_every_file_of_configs_is_shipped_in_the_wheel():
    """The wheel's build hook copies only known suffixes: a new kind of file would silently be
    left out of the wheel without this check."""
    tree = ast.parse((REPO / "setup.py").read_text())
    assigns = [n for n in tree.body if isinstance(n, ast.Assign)]
    (suffixes,) = [ast.literal_eval(n.value) for n in assigns
                   if getattr(n.targets[0], "id", "") == "SHIPPED_SUFFIXES"]  # fmt: skip
    tracked = subprocess.run(
        ["git", "ls-files", "configs"], cwd=REPO, capture_output=True, text=True, check=False
    )
    files = tracked.stdout.split() if tracked.returncode == 0 else []
    if not files:
        pytest.skip("not a git checkout")
    left_out = [f for f in files if Path(f).suffix not in suffixes]
    assert left_out == []


# --- working copies of packaged configs ----------------------------------------------------------


@pytest.fixture
def packaged(tmp_path, monkeypatch):
    """A fake installed package whose shipped configs live in ``tmp_path/pkg/_configs``."""
    root = tmp_path / "pkg" / "_configs"
    (root / "methods").mkdir(parents=True)
    (root / "benchmark").mkdir()
    (root / "methods" / "ppo.yaml").write_text("method: ppo\n")
    monkeypatch.setattr(cio, "PACKAGED_CONFIGS", root)
    return root


def test_a_packaged_config_is_copied_before_anything_is_written_beside_it(packaged, tmp_path,
                                                                          monkeypatch):  # fmt: skip
    assert cio.configs_root() == packaged
    src = resolve_config("ppo", "method")
    assert cio.is_packaged(src)
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    copy = working_copy(src)
    assert copy == work / "ppo.yaml" and copy.read_text() == "method: ppo\n"
    assert working_copy(src) == copy  # the same content again: fine
    copy.write_text("method: ppo\nsettings: {}\n")
    with pytest.raises(ConfigError, match="exists and differs"):
        working_copy(src)
    out = tmp_path / "elsewhere"
    assert working_copy(src, out) == out / "ppo.yaml"


def test_a_user_config_is_used_in_place_unless_out_is_given(tmp_path):
    mine = tmp_path / "mine.yaml"
    mine.write_text("method: cmaes\n")
    assert working_copy(mine) == mine
    assert working_copy(mine, tmp_path / "o") == tmp_path / "o" / "mine.yaml"


# --- model files against their training records --------------------------------------------------


def _model(tmp_path: Path, content: bytes, record: dict | None) -> Path:
    model = tmp_path / "m.seed0.zip"
    model.write_bytes(content)
    if record is not None:
        record_path(model).write_text(json.dumps(record))
    return model


def test_a_model_matching_its_record_passes(tmp_path):
    model = _model(tmp_path, b"weights", None)
    sha = file_sha256(model)
    record_path(model).write_text(json.dumps({"model_sha256": sha, "task": "paper"}))
    assert record_path(model).name == "m.seed0.training.json"
    assert checked_sha256(model, "paper", "retrain") == sha
    assert checked_sha256(tmp_path / "absent.zip", "paper", "retrain") is None


def test_a_replaced_model_is_refused_naming_the_record(tmp_path):
    model = _model(tmp_path, b"new weights", {"model_sha256": "0" * 64, "task": "paper"})
    with pytest.raises(ValueError, match=r"is not the model its training record .* describes"):
        checked_sha256(model, "paper", "contirob train ppo X")


def test_a_model_of_another_task_is_refused(tmp_path):
    model = _model(tmp_path, b"w", None)
    record_path(model).write_text(json.dumps({"model_sha256": file_sha256(model),
                                              "task": "s-shape"}))  # fmt: skip
    with pytest.raises(ValueError, match=r"trained on task 's-shape'.*config says task 'paper'"):
        checked_sha256(model, "paper", "retrain")


def test_every_committed_model_matches_its_training_record():
    models = [p for ext in ("*.zip", "*.pt") for p in (REPO / "configs").rglob(ext)]
    assert len(models) >= 40
    for model in models:
        record = json.loads(record_path(model).read_text())
        assert checked_sha256(model, record.get("task"), "retrain") == record["model_sha256"]
