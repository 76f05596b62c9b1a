"""Shared fixtures."""

from __future__ import annotations

from pathlib import Path

import pytest

import contirob_gym.datasets as datasets
from contirob_gym.envs._testing import write_fake_dataset


@pytest.fixture
def fake_v0(tmp_path):
    """Point the dataset loader at a small fake v0 archive (never the package's data folder)."""
    write_fake_dataset(tmp_path)
    with datasets.use_data_dir(tmp_path):
        yield tmp_path


@pytest.fixture
def board(run_dir, tmp_path) -> Path:
    """A leaderboards folder holding the export of the requesting module's ``run_dir`` (the
    leaderboard tests of each protocol define theirs)."""
    from contirob_gym.leaderboard import export_run

    root = tmp_path / "leaderboards"
    export_run(run_dir, root)
    return root
