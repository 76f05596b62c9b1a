"""Shared fixtures."""

from __future__ import annotations

import pytest

import contirob_gym.datasets as datasets
from contirob_gym.envs._testing import write_fake_dataset


@pytest.fixture
def fake_v0(tmp_path):
    """Point the dataset loader at a small fake v0 archive (never the package's data folder)."""
    write_fake_dataset(tmp_path)
    with datasets.use_data_dir(tmp_path):
        yield tmp_path
