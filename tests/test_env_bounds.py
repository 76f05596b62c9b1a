"""The task box contains every reference optimum of the shipped v0 dataset, with margin.

Computed from the real archive (``contirob_gym/data/v0.zip``), never from a stand-in: a fake
dataset whose optima are drawn inside the box cannot show that the box is wide enough.
"""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

import contirob_gym.datasets as datasets
from contirob_gym.envs import VARIANTS
from contirob_gym.metrics import evaluate_coefficients
from contirob_gym.tasks import TASKS, get_task

#: Free fraction of the half-width required between an optimum and the box's faces.
MARGIN = 0.1
V0_TASKS = sorted(name for name, task in TASKS.items() if task.dataset == "v0")


@pytest.fixture
def shipped_v0():
    """The package's own v0 archive (caches cleared, so no earlier stand-in is served)."""
    datasets.clear_cache()
    path = datasets.data_dir() / "v0.zip"
    assert path.is_file(), f"{path}: the shipped dataset is missing"
    manifest = datasets.manifest("v0")
    assert not manifest.get("fake")
    assert manifest["sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()
    yield manifest
    datasets.clear_cache()


def test_every_dataset_task_is_covered():
    assert {"paper", "s-shape"} <= set(V0_TASKS)
    env_tasks = {kw["task"] if isinstance(kw["task"], str) else kw["task"].name
                 for kw in VARIANTS.values() if "task" in kw}  # fmt: skip
    # the envs' tasks, whose box these are (a -wide variant shares its task's shapes)
    assert {name.removesuffix("-wide") for name in V0_TASKS} <= env_tasks


@pytest.mark.parametrize("split", ["val", "test"])
@pytest.mark.parametrize("name", V0_TASKS)
def test_every_shipped_optimum_lies_inside_the_task_box_with_margin(name, split, shipped_v0):
    task = get_task(name)
    lo, hi = task.bounds()
    shapes = task.targets(split)
    assert shapes.checksum == shipped_v0["sha256"]  # the real archive, not a stand-in
    opt = shapes.optimum(task.K)
    n = len(shapes.ids)
    assert n > 0
    coeffs = np.asarray(opt.coeffs, dtype=np.float64).reshape(n, 2 * task.K)
    # the stored coefficients are the optima of these targets: they re-evaluate to the stored
    # fitness against the stored ideal shapes
    m1, m2 = evaluate_coefficients(
        coeffs, shapes.division_points, shapes.tcp, shapes.length, K=task.K
    )
    np.testing.assert_allclose(m1 + m2, opt.fitness, rtol=1e-9, atol=0)
    assert np.all(np.isfinite(coeffs))
    # every coefficient of every optimum keeps MARGIN of the half-width to both faces
    half = (hi - lo) / 2
    free = np.minimum(coeffs - lo, hi - coeffs) / half  # (n, 2K), 1 at the centre, 0 on a face
    worst = np.unravel_index(np.argmin(free), free.shape)
    assert free.min() >= MARGIN, (
        f"{name}/{split}: target {shapes.ids[worst[0]].item()} coefficient {worst[1]} = "
        f"{coeffs[worst]:.4g} leaves {free.min():.1%} of the half-width {half[worst[1]]:.4g}"
    )
