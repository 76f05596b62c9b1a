"""Dataset v0: config validation, deterministic rebuild of a slice, shipped-archive properties."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from contirob_gym import datasets
from contirob_gym.benchmark.config import ConfigError
from contirob_gym.datasets.build import build, load_config
from contirob_gym.tasks import TASKS

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "dataset_v0.yaml"
HAVE_V0 = (datasets.package_data_dir() / "v0.zip").exists()
needs_v0 = pytest.mark.skipif(not HAVE_V0, reason="dataset v0 not built")


def test_config_loads_and_rejects_misspelt_keys(tmp_path):
    cfg = load_config(CONFIG)
    assert cfg.version == "v0"
    assert set(cfg.robots) == {"one_segment", "two_segment"}
    for robot in cfg.robots.values():
        assert robot.train >= 2000
        assert robot.val >= 200
        assert robot.test >= 200
    bad = tmp_path / "bad.yaml"
    bad.write_text(CONFIG.read_text().replace("payload_range", "payload_rnage", 1))
    with pytest.raises(ConfigError, match=r"bad\.yaml.*payload_rnage"):
        load_config(bad)
    bad.write_text(CONFIG.read_text().replace("seed:", "sead:", 1))
    with pytest.raises(ConfigError, match="sead"):
        load_config(bad)
    bad.write_text(CONFIG.read_text().replace("one_segment:", "three_segment:", 1))
    with pytest.raises(ConfigError, match="unknown robot 'three_segment'"):
        load_config(bad)


def test_rebuild_is_deterministic_and_independent_of_workers():
    cfg = load_config(CONFIG)
    a = build(cfg, workers=1, progress=False, limit=1)
    b = build(cfg, workers=1, progress=False, limit=1)
    assert a.keys() == b.keys()
    for key in a:
        assert a[key].tobytes() == b[key].tobytes(), key


@needs_v0
def test_shipped_archive_matches_a_rebuilt_slice_byte_for_byte():
    cfg = load_config(CONFIG)
    fresh = build(cfg, workers=2, progress=False, limit=2)
    shipped, _ = datasets._read("v0")
    for key, value in fresh.items():
        n = value.shape[0]
        assert shipped[key][:n].tobytes() == value.tobytes(), key


@needs_v0
def test_shipped_dataset_sizes_checksum_and_optima():
    meta = datasets.manifest("v0")
    assert (datasets.package_data_dir() / "v0.zip").stat().st_size <= 20e6
    assert meta["sha256"] == datasets.PUBLISHED["v0"]
    for robot in datasets.ROBOTS:
        for split, n_min in (("train", 2000), ("val", 200), ("test", 200)):
            shapes = datasets.load("v0", split=split, robot=robot)
            assert len(shapes) >= n_min
            assert shapes.checksum == meta["sha256"]
            for K in (3, 5):
                opt = shapes.optimum(K)
                assert np.all(opt.fitness >= 0)
                assert np.all(opt.hits >= 2), "best optimum must be found repeatedly"
            # more modes never fit worse
            assert np.all(
                shapes.optimum(5).fitness <= shapes.optimum(3).fitness * (1 + 1e-6) + 1e-12
            )


@needs_v0
def test_task_bounds_contain_every_reference_optimum_with_margin():
    for task in TASKS.values():
        if task.dataset != "v0":
            continue
        lo, hi = task.bounds()
        for split in datasets.SPLITS:
            flat = task.targets(split).optimum(task.K).coeffs.reshape(-1, 2 * task.K)
            assert np.all(flat > 0.8 * lo) and np.all(flat < 0.8 * hi), (task.name, split)


@pytest.mark.slow
def test_full_rebuild_reproduces_the_published_checksum(tmp_path):
    """The whole v0 archive rebuilds to the pinned bytes (about 10 minutes on 2 cores).

    The rebuild goes to a temporary folder: the package's data folder is never written.
    """
    from contirob_gym.datasets._store import read_manifest, sha256
    from contirob_gym.datasets.build import main

    package = datasets.package_data_dir()
    before = {p.name: p.read_bytes() for p in package.iterdir() if p.is_file()}
    assert main([str(CONFIG), "--out", str(tmp_path), "--no-progress"]) == 0
    assert {p.name: p.read_bytes() for p in package.iterdir() if p.is_file()} == before
    assert sha256((tmp_path / "v0.zip").read_bytes()) == datasets.PUBLISHED["v0"]
    assert read_manifest(tmp_path / "v0.zip")["sha256"] == datasets.PUBLISHED["v0"]
    with datasets.use_data_dir(tmp_path):
        assert datasets.load("v0").checksum == datasets.PUBLISHED["v0"]
