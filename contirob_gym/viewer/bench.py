"""Update latency of the viewer: round trips of ``/api/shape`` against one direct kinematics call.

``contirob bench viewer`` (or ``python -m contirob_gym.viewer.bench``) serves the viewer
on a free loopback port in a thread, sends ``--requests`` slider positions (random coefficients
inside the task's bounds, from a seeded Generator) over one keep-alive HTTP connection, as the
page does, and prints the round-trip percentiles next to the time of the computation alone
(``ViewerApp.shape``) and of one ``evaluate_coefficients`` call, measured in the same process.
"""

from __future__ import annotations

import argparse
import http.client
import json
import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from contirob_gym._cli_text import doc_summary
from contirob_gym.viewer._defaults import BENCH_TASK, HOST

if TYPE_CHECKING:
    from contirob_gym.viewer.app import ViewerApp


def _timed(fn: Callable[[int], object], n: int) -> np.ndarray:
    out = np.empty(n)
    for i in range(n):
        t0 = time.perf_counter()
        fn(i)
        out[i] = time.perf_counter() - t0
    return out * 1e3


def measure(task: str = BENCH_TASK, requests: int = 2000, seed: int = 0) -> dict[str, dict]:
    """Latencies in milliseconds: ``{"round trip", "ViewerApp.shape", "evaluate_coefficients"}``.

    Each value is a dict of ``median``, ``p95``, ``p99`` and ``max``.
    """
    from contirob_gym.metrics import evaluate_coefficients
    from contirob_gym.viewer.app import build_app
    from contirob_gym.viewer.server import make_server

    if requests < 10:
        raise ValueError(f"requests must be >= 10, got {requests}")
    app: ViewerApp = build_app(task)
    lo, hi = app.task.bounds()
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    C = rng.uniform(lo, hi, (requests, lo.size))
    server = make_server(app, HOST, 0)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    conn = http.client.HTTPConnection(HOST, server.port, timeout=10)
    target = app.target_id

    def round_trip(i: int) -> None:
        query = ",".join(repr(float(v)) for v in C[i])
        conn.request("GET", f"/api/shape?coeffs={query}&target={target}")
        response = conn.getresponse()
        body = response.read()
        if response.status != 200:
            raise RuntimeError(f"/api/shape answered {response.status}: {body[:200]!r}")
        json.loads(body)

    i_target = app.index_of(target)
    s = app.shapes
    try:
        _timed(round_trip, 20)  # connection set-up, first numba call
        rows = {
            "round trip": _timed(round_trip, requests),
            "ViewerApp.shape": _timed(lambda i: app.shape(C[i], target), requests),
            "evaluate_coefficients": _timed(
                lambda i: evaluate_coefficients(
                    C[i], s.division_points[i_target], s.tcp[i_target], s.length, K=app.task.K
                ),
                requests,
            ),
        }
    finally:
        conn.close()
        server.shutdown()
        server.server_close()
    return {
        name: {q: float(np.percentile(v, p)) for q, p in
               (("median", 50), ("p95", 95), ("p99", 99), ("max", 100))}
        for name, v in rows.items()
    }  # fmt: skip


def main(argv: list[str] | None = None, prog: str = "contirob bench viewer") -> int:
    """Print the viewer's update latency table (milliseconds)."""
    p = argparse.ArgumentParser(prog=prog, description=doc_summary(__doc__))
    p.add_argument("--task", default=BENCH_TASK, help=f"task (default: {BENCH_TASK})")
    p.add_argument("--requests", type=int, default=2000, help="slider positions (default: 2000)")
    p.add_argument("--seed", type=int, default=0, help="seed of the coefficients (default: 0)")
    args = p.parse_args(argv)
    try:
        rows = measure(args.task, args.requests, args.seed)
    except ValueError as exc:
        print(f"{prog}: {exc}")
        return 2
    print(f"viewer update latency, {args.requests} requests, task {args.task} (ms)")
    print()
    print("| path | median | p95 | p99 | max |")
    print("|---|---|---|---|---|")
    for name, r in rows.items():
        print(f"| {name} | {r['median']:.3f} | {r['p95']:.3f} | {r['p99']:.3f} | {r['max']:.3f} |")
    ratio = rows["round trip"]["median"] / rows["evaluate_coefficients"]["median"]
    print()
    print(f"round trip / one evaluate_coefficients call (medians): {ratio:.0f}x; "
          f"target: round trip well under 100 ms")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main(prog="python -m contirob_gym.viewer.bench"))
