"""Label costs of the reference optima (contirob_gym.protocols.protocol3.labels)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from contirob_gym.datasets import load
from contirob_gym.optimum import batch_optimum, reference_optimum
from contirob_gym.protocols.protocol3 import labels


def test_reference_optimum_counts_every_residual_vector(monkeypatch):
    shapes = load("v0", split="test", robot="one_segment")
    calls = []
    import contirob_gym.optimum as optimum

    real = optimum.evaluate

    def counting(c, *args, **kwargs):
        calls.append(np.asarray(c).shape[0])
        return real(c, *args, **kwargs)

    monkeypatch.setattr("contirob_gym.optimum.evaluate", counting)
    rng = np.random.default_rng(0)
    opt = reference_optimum(shapes.division_points[0], shapes.tcp[0], shapes.length, 3, rng,
                            min_starts=2, max_starts=2, required_hits=1)  # fmt: skip
    # every batched call is counted, minus the final bookkeeping re-evaluation of the best point
    assert opt.evaluations == sum(calls) - 1
    assert opt.evaluations > 2 * 12  # at least one central-difference Jacobian per start


def test_batch_optimum_splits_forward_and_jacobians():
    from contirob_gym.kinematics import JACOBIAN_COST

    shapes = load("v1", split="test", robot="one_segment")
    starts = np.zeros((2, 2, 3))
    out = batch_optimum(shapes.division_points[:3], shapes.tcp[:3], shapes.length, 3, starts,
                        counts=True)  # fmt: skip
    plain = batch_optimum(shapes.division_points[:3], shapes.tcp[:3], shapes.length, 3, starts)
    for key, value in plain.items():  # counting changes nothing else
        np.testing.assert_array_equal(out[key], value)
    assert np.all(out["forward"] > 0) and np.all(out["jacobians"] > 0)
    # each LM step is one forward evaluation and each accepted step one Jacobian at most,
    # plus one Jacobian at every start
    assert np.all(out["jacobians"] <= out["forward"] + out["starts"])
    assert JACOBIAN_COST >= 1


@pytest.mark.parametrize(
    ("dataset", "robot", "K", "jacobians"),
    [("v0", "one_segment", 3, False), ("v1", "one_segment", 3, True)],
)
def test_a_refit_lands_on_the_stored_optimum(dataset, robot, K, jacobians):
    cost = labels.measure_label_cost(dataset, robot, K, indices=[0, 7], progress=False)
    assert cost.ids.tolist() == [0, 7]
    assert cost.coeff_deviation <= 1e-6 and cost.fitness_deviation <= 1e-9
    assert np.all(cost.forward > 0)
    assert np.all(cost.jacobians > 0) == jacobians and np.all(cost.jacobians >= 0)
    assert cost.evaluations(3.0) == cost.forward.sum() + 3.0 * cost.jacobians.sum()
    assert cost.per_target(3.0) == pytest.approx(cost.evaluations(3.0) / 2)


def test_a_procedure_that_is_not_the_builds_is_refused(monkeypatch):
    # other seeds give other starts: if they land elsewhere the labels' cost is not theirs
    from contirob_gym.datasets import build

    real = build.shape_optima

    def shifted(config, points, tcp, length, key, **kw):
        out = real(config, points, tcp, length, key, **kw)
        out["optimum_k3/coeffs"] = out["optimum_k3/coeffs"] + 1e-3
        return out

    monkeypatch.setattr(build, "shape_optima", shifted)
    with pytest.raises(RuntimeError, match="not the one that made the labels"):
        labels.measure_label_cost("v0", "one_segment", 3, indices=[1], progress=False)


def test_bad_requests_name_the_problem():
    with pytest.raises(ValueError, match="no fitted labels"):
        labels.measure_label_cost("synthetic", "model", 3, progress=False)
    with pytest.raises(ValueError, match="not 4"):
        labels.measure_label_cost("v0", "one_segment", 4, progress=False)


def test_an_edited_file_is_refused(tmp_path):
    entries = {"v0/one_segment/K3/train": {
        "dataset": "v0", "robot": "one_segment", "split": "train", "K": 3, "ids": [0],
        "forward": [10], "jacobians": [0], "coeff_deviation": 0.0, "fitness_deviation": 0.0,
        "seconds": 1.0}}  # fmt: skip
    body = json.dumps(entries, sort_keys=True, separators=(",", ":"))
    import hashlib

    data = {"sha256": hashlib.sha256(body.encode()).hexdigest(), "entries": entries}
    path = tmp_path / "costs.json"
    path.write_text(json.dumps(data))
    assert labels.load_label_costs(path)["v0/one_segment/K3/train"].forward.tolist() == [10]
    data["entries"]["v0/one_segment/K3/train"]["forward"] = [1]
    path.write_text(json.dumps(data))
    with pytest.raises(ValueError, match="checksum"):
        labels.load_label_costs(path)


@pytest.mark.skipif(not labels.LABEL_COSTS.exists(), reason="label costs not built yet")
def test_the_shipped_costs_remeasure():
    costs = labels.load_label_costs()
    assert {c.dataset for c in costs.values()} == {"v0", "v1"}
    assert labels.check_label_costs(sample=2, seed=1) == []
