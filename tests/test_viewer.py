"""The viewer's server and model: JSON API against the package, bad input, run replay, CLI."""

from __future__ import annotations

import dataclasses
import http.client
import json
import re
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest
import yaml

from contirob_gym.benchmark import (
    RunStore,
    TrialResult,
    load_benchmark_config,
    plan_trials,
    run_benchmark,
)
from contirob_gym.kinematics import division_points, forward_kinematics
from contirob_gym.metrics import evaluate_coefficients
from contirob_gym.viewer import ViewerError, build_app, main, make_server
from contirob_gym.viewer import app as viewer_app
from contirob_gym.viewer.server import static_files

ROOT = Path(__file__).resolve().parent.parent
METHODS = ROOT / "configs" / "methods"
#: The failed trial written into the test run (never produced by a real method).
FAILED_LABEL = "broken-method"
FAILED_ERROR = "Traceback (most recent call last):\n  ...\nRuntimeError: the optimiser diverged"
POP_SIZE, N_GEN = 8, 4


def make_run(folder: Path) -> Path:
    """A tiny real run (nsga2-paper and random on 2 synthetic targets) plus one failed trial."""
    config = folder.parent / f"{folder.name}.yaml"
    config.write_text(yaml.safe_dump({
        "name": "viewer-test", "task": "synthetic", "split": "test", "targets": 2,
        "repeats": 1, "seed": 0, "budget": POP_SIZE * N_GEN,
        "methods": [
            {"config": str(METHODS / "nsga2-paper.yaml"),
             "settings": {"pop_size": POP_SIZE, "n_gen": N_GEN}},
            {"config": str(METHODS / "random.yaml")},
        ],
    }))  # fmt: skip
    cfg = load_benchmark_config(config)
    outcome = run_benchmark(cfg, folder, "serial", 1, "test", progress=False)
    assert outcome.failed == 0
    spec = dataclasses.replace(plan_trials(cfg)[0], label=FAILED_LABEL)
    with RunStore(folder / "results.sqlite") as store:
        store.write(spec, TrialResult(key=spec.key, status="failed", error=FAILED_ERROR))
    return folder


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    return make_run(tmp_path_factory.mktemp("viewer") / "run")


@pytest.fixture(scope="module")
def app():
    return build_app("synthetic", "test", "3")


@pytest.fixture(scope="module")
def server(app):
    srv = make_server(app, port=0)
    thread = threading.Thread(target=srv.serve_forever, daemon=True)
    thread.start()
    yield srv
    srv.shutdown()
    srv.server_close()


def get(srv, path: str, host: str | None = None) -> tuple[int, dict, bytes]:
    conn = http.client.HTTPConnection("127.0.0.1", srv.port, timeout=10)
    headers = {} if host is None else {"Host": host}
    conn.request("GET", path, headers=headers)
    r = conn.getresponse()
    body = r.read()
    conn.close()
    return r.status, dict(r.getheaders()), body


def get_json(srv, path: str) -> tuple[int, dict]:
    status, headers, body = get(srv, path)
    assert headers["Content-Type"] == "application/json"
    return status, json.loads(body)


# ------------------------------------------------------------------ shapes from the package


def test_shape_is_the_packages_kinematics(app):
    c = np.array([1.3, -0.4, 0.2, -0.8, 0.5, -0.1])
    out = app.shape(c, "3")
    res = forward_kinematics(c, app.shapes.length, K=3)
    np.testing.assert_allclose(out["backbone"], res.positions, atol=1e-6)
    np.testing.assert_allclose(out["division_points"], division_points(res), atol=1e-6)
    np.testing.assert_allclose(out["tcp"], res.tangents[-1], atol=1e-6)
    i = app.index_of("3")
    m1, m2 = evaluate_coefficients(c, app.shapes.division_points[i], app.shapes.tcp[i], K=3)
    assert (out["mse1"], out["mse2"]) == (float(m1), float(m2))
    assert out["fitness"] == float(m1) + float(m2)
    # synthetic targets are model shapes: their true coefficients reach MSE = 0
    true = app.shapes.inputs["coeffs"][i].reshape(-1)
    exact = app.shape(true, "3")
    assert exact["mse1"] < 1e-20 and exact["mse2"] < 1e-20
    np.testing.assert_allclose(exact["backbone"][-1], app.shapes.backbone[i][-1], atol=1e-6)


def test_target_and_info(app):
    t = app.target("3")
    i = app.index_of("3")
    np.testing.assert_allclose(t["backbone"], app.shapes.backbone[i], atol=1e-6)
    np.testing.assert_allclose(t["division_points"], app.shapes.division_points[i], atol=1e-6)
    assert t["optimum"]["fitness"] == 0.0
    info = app.info()
    assert info["K"] == 3 and len(info["names"]) == 6 and info["names"][0] == "c_x0"
    assert info["lower"] == list(app.task.bounds()[0]) and info["target"] == "3"
    assert info["run"] is None and len(info["ids"]) == len(app.shapes)


# ------------------------------------------------------------------ HTTP API


def test_api_over_http(server, app):
    status, headers, body = get(server, "/")
    assert status == 200 and headers["Content-Type"].startswith("text/html")
    assert "default-src 'self'" in headers["Content-Security-Policy"]
    assert b'id="model-path"' in body
    status, headers, body = get(server, "/static/viewer.js")
    assert status == 200 and headers["Content-Type"].startswith("text/javascript")
    status, info = get_json(server, "/api/info")
    assert status == 200 and info["task"] == "synthetic" and info["target"] == "3"
    status, target = get_json(server, "/api/target?id=5")
    assert status == 200 and target["id"] == "5" and len(target["division_points"]) == 8
    status, shape = get_json(server, "/api/shape?coeffs=0.5,0,0,0,-1,0&target=5")
    assert status == 200
    assert shape["mse1"] == app.shape(np.array([0.5, 0, 0, 0, -1, 0]), "5")["mse1"]
    assert len(shape["backbone"]) == 49 and shape["target"] == "5"


@pytest.mark.parametrize(
    ("query", "needle"),
    [
        ("", "coeffs: missing"),
        ("coeffs=1,2,3", "6 comma-separated numbers, got 3"),
        ("coeffs=1,2,3,4,5,x", "6 comma-separated numbers"),
        ("coeffs=1,2,3,4,5,nan", "finite"),
        ("coeffs=0,0,0,0,0,7", "coeffs[5] = 7.0 is outside the task's bounds"),
        ("coeffs=0,0,0,0,0,0&target=nope", "no shape with id 'nope'"),
    ],
)
def test_bad_shape_requests(server, query, needle):
    status, body = get_json(server, f"/api/shape?{query}")
    assert status == 400
    assert needle in body["error"]


def test_routes_and_refusals(server):
    assert get_json(server, "/api/nothing")[0] == 404
    assert get_json(server, "/static/app.py")[0] == 404
    assert get_json(server, "/static/../app.py")[0] == 404
    assert get_json(server, "/api/target?id=999999")[0] == 400
    status, body = get_json(server, "/api/run")
    assert status == 400 and "without --run" in body["error"]
    status, _, body = get(server, "/api/info", host="attacker.example:80")
    assert status == 403 and b"Host header" in body


@pytest.mark.parametrize("host", ["0.0.0.0", "192.168.1.10", "::", "example.com"])
def test_only_loopback(app, host, capsys):
    with pytest.raises(ValueError, match=re.escape("host must be 127.0.0.1")):
        make_server(app, host=host)
    assert main(["--task", "synthetic", "--host", host, "--no-browser"]) == 2
    assert "host must be 127.0.0.1" in capsys.readouterr().err


def test_page_loads_nothing_from_outside():
    files = static_files()
    assert {"index.html", "viewer.js", "viewer.css"} <= set(files)
    html = files["index.html"].decode()
    refs = re.findall(r'(?:src|href)="([^"]*)"', html)
    assert refs and all(r.startswith("/static/") for r in refs)
    for name, body in files.items():
        urls = set(re.findall(r"[a-z]+://[^\s\"'`)]*", body.decode()))
        assert urls <= {"http://www.w3.org/2000/svg"}, (name, urls)
        assert "@import" not in body.decode() and 'fetch("http' not in body.decode()


# ------------------------------------------------------------------ run replay and bad runs


def test_run_replay(run_dir):
    app = build_app(run=run_dir)
    assert app.task.name == "synthetic" and app.split == "test" and app.target_id == "0"
    view = app.run_view("0")
    labels = [t["label"] for t in view["trials"]]
    assert labels == ["nsga2-paper", "random", FAILED_LABEL]  # replayable first, failed last
    selected = view["trials"][0]
    assert view["selected"] == selected["key"] and selected["status"] == "ok"
    gens = view["generations"]
    assert len(gens) == N_GEN == selected["n_generations"]
    assert [g["evaluations"] for g in gens] == [POP_SIZE * (k + 1) for k in range(N_GEN)]
    i = app.index_of("0")
    for g in gens:
        X, F = np.array(g["X"]), np.array(g["F"])
        assert X.shape == (POP_SIZE, 6) and np.array(g["backbones"]).shape == (POP_SIZE, 25, 3)
        m1, m2 = evaluate_coefficients(X, app.shapes.division_points[i], app.shapes.tcp[i], K=3)
        np.testing.assert_allclose(F, np.stack([m1, m2], axis=1), rtol=1e-12, atol=1e-15)
        assert g["best"] == int(np.argmin(F.sum(axis=1)))
    assert "1 of 3 trials of this target FAILED" in view["message"]
    failed = app.info()["run"]["failed"]
    assert [(f["label"], f["error_summary"]) for f in failed] == [
        (FAILED_LABEL, "RuntimeError: the optimiser diverged")
    ]


def test_failed_trial_is_shown_not_dropped(run_dir):
    app = build_app(run=run_dir)
    key = next(t["key"] for t in app.run.trials if t["label"] == FAILED_LABEL)
    view = app.run_view("0", key)
    assert view["selected"] == key and view["generations"] == []
    assert "FAILED: RuntimeError: the optimiser diverged" in view["message"]
    trial = next(t for t in view["trials"] if t["key"] == key)
    assert trial["status"] == "failed" and trial["error"] == FAILED_ERROR
    # a target without a failed trial says nothing about failures; random has no populations
    key = next(t["key"] for t in app.run.trials if (t["label"], t["target_id"]) == ("random", "1"))
    other = app.run_view("1", key)
    assert other["generations"] == [] and "records no populations" in other["message"]
    assert "FAILED" not in other["message"]
    with pytest.raises(ValueError, match="no trial with key 'nope'"):
        app.run_view("0", "nope")
    assert app.run_view("7")["message"].startswith("the run has no trial for target '7'")


def test_bad_run_folders(tmp_path, capsys):
    missing = tmp_path / "nope"
    assert main(["--run", str(missing), "--no-browser"]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert not missing.exists()  # nothing is created
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["--run", str(empty), "--no-browser"]) == 2
    assert "has no results.sqlite" in capsys.readouterr().err
    assert not (empty / "results.sqlite").exists()
    junk = tmp_path / "junk"
    junk.mkdir()
    (junk / "results.sqlite").write_bytes(b"this is not sqlite" * 100)
    assert main(["--run", str(junk), "--no-browser"]) == 2
    assert "not a readable run database" in capsys.readouterr().err
    afile = tmp_path / "file.txt"
    afile.write_text("x")
    with pytest.raises(ViewerError, match="is not a folder"):
        build_app(run=afile)


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({"task": "paper"}, "--task paper: the run"),
        ({"split": "val"}, "--split val: the run"),
        ({"target": "7"}, "--target 7: the run"),
        ({"target": "nope"}, "--target nope: no such shape"),
        ({"method": "cmaes"}, "has no trial of 'cmaes'"),
    ],
)
def test_run_option_conflicts(run_dir, kwargs, needle):
    with pytest.raises(ViewerError, match=re.escape(needle)):
        build_app(run=run_dir, **kwargs)


def test_option_errors_without_run(capsys):
    with pytest.raises(ViewerError, match="--method needs --run"):
        build_app("synthetic", method="nsga2-paper")
    with pytest.raises(ViewerError, match="unknown task 'nope'"):
        build_app("nope")
    assert main(["--task", "synthetic", "--target", "abc", "--no-browser"]) == 2
    assert "--target abc: no such shape in synthetic/test" in capsys.readouterr().err


def test_a_missing_dataset_is_an_error_naming_the_task(monkeypatch):
    # v0 ships with the package; only a $CONTIROB_DATA_DIR without it gets here
    monkeypatch.setattr(viewer_app.datasets, "available", lambda: [])
    for task in (None, "paper"):
        with pytest.raises(ViewerError, match="--task paper: dataset 'v0' is not built yet"):
            build_app(task)
    assert build_app("synthetic").notice == ""  # model-made shapes need no dataset


# ------------------------------------------------------------------ the command itself


def test_command_serves_and_prints_url(run_dir):
    cmd = [sys.executable, "-m", "contirob_gym.viewer", "--run", str(run_dir), "--port", "0",
           "--no-browser"]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        first = proc.stdout.readline()
        assert "5 trials, 1 failed" in first, first + proc.stderr.read()
        url = proc.stdout.readline().split()[1]
        m = re.fullmatch(r"http://127\.0\.0\.1:(\d+)/", url)
        assert m, url
        conn = http.client.HTTPConnection("127.0.0.1", int(m.group(1)), timeout=10)
        conn.request("GET", "/api/info")
        info = json.loads(conn.getresponse().read())
        assert info["run"]["n_trials"] == 5 and info["task"] == "synthetic"
    finally:
        proc.terminate()
        proc.wait(timeout=10)


def test_busy_port_is_a_clear_error(server, capsys):
    assert main(["--task", "synthetic", "--port", str(server.port), "--no-browser"]) == 2
    assert f"--port {server.port}: cannot listen on 127.0.0.1" in capsys.readouterr().err
