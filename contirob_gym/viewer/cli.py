"""``contirob view``: serve the interactive backbone viewer on 127.0.0.1.

The model and the server are imported after the command line is parsed, so ``--help`` is
immediate.
"""

from __future__ import annotations

import argparse
import sys
import threading
import webbrowser

from contirob_gym.viewer._defaults import DEFAULT_TASK, HOST


def _parser(prog: str) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=prog,
        description="Serve a page on 127.0.0.1: one slider per Chebyshev coefficient moves the "
        "model backbone and updates MSE1/MSE2 against the chosen ideal shape; with --run, a "
        "generation slider replays a population method's trial over the ideal shape.",
    )
    p.add_argument(
        "--task",
        default=None,
        help=f"task name (default: the run's task, else {DEFAULT_TASK})",
    )
    p.add_argument(
        "--split",
        default=None,
        choices=("train", "val", "test"),
        help="split of the targets (default: the run's split, else test)",
    )
    p.add_argument(
        "--target",
        default=None,
        metavar="ID",
        help="id of the ideal shape shown first (default: the first)",
    )
    p.add_argument(
        "--run",
        default=None,
        metavar="RUN_DIR",
        help="a folder written by 'contirob run' (holding results.sqlite) to replay",
    )
    p.add_argument(
        "--method",
        default=None,
        metavar="LABEL",
        help="method label of the trial to replay (default: a population method, "
        "nsga2-paper first)",
    )
    p.add_argument(
        "--host", default=HOST, help=f"address to bind; only {HOST} (or localhost) is accepted"
    )
    p.add_argument("--port", type=int, default=0, help="port (default: 0, a free port)")
    p.add_argument("--no-browser", action="store_true", help="do not open a web browser")
    p.add_argument("--verbose", action="store_true", help="log every request to stderr")
    return p


def main(argv: list[str] | None = None, prog: str = "contirob view") -> int:
    """Entry point of ``contirob view``; returns 2 on bad options (with a message), 0 on Ctrl-C.

    Parameters
    ----------
    argv : list of str, optional
        Arguments after the command words (default: ``sys.argv[1:]``).
    prog : str
        Program name for usage and messages.
    """
    args = _parser(prog).parse_args(sys.argv[1:] if argv is None else argv)
    from contirob_gym.viewer.app import ViewerError, build_app
    from contirob_gym.viewer.server import make_server

    try:
        app = build_app(args.task, args.split, args.target, args.run, args.method)
        server = make_server(app, args.host, args.port, args.verbose)
    except (ViewerError, ValueError) as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"{prog}: --port {args.port}: cannot listen on {HOST}: {exc}", file=sys.stderr)
        return 2
    if app.notice:
        print(f"{prog}: note: {app.notice}", file=sys.stderr)
    what = f"{app.task.name}/{app.split}, {len(app.ids)} shapes, target {app.target_id}"
    if app.run is not None:
        n_failed = len(app.run.failed)
        what += f"; run {app.run.folder} ({len(app.run.trials)} trials, {n_failed} failed)"
    print(f"contirob viewer: {what}")
    print(f"serving {server.url}  (Ctrl-C to stop)", flush=True)
    if not args.no_browser:
        threading.Timer(0.3, webbrowser.open, args=(server.url,)).start()
    try:
        server.serve_forever(poll_interval=0.2)
    except KeyboardInterrupt:
        print("stopped")
    finally:
        server.server_close()
    return 0
