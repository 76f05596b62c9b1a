"""Run a benchmark config into a run folder: plan, skip what is stored, execute, record.

``<out>/results.sqlite`` holds every trial (:mod:`contirob_gym.benchmark.store`);
``<out>/config.resolved.yaml`` is the resolved config of the last invocation (each invocation's
config, command and package versions are also rows of the database). Rerunning the same command
resumes: only trials without an ``ok`` row run.

One run at a time writes a folder: a run holds an exclusive lock (``fcntl.flock``) on
``<out>/run.lock`` (which records its pid) from start to end, and a second run into the same
folder fails at once with :class:`RunFolderBusyError`, naming the folder and the holder's pid, or
with ``wait=True`` waits for the lock and then resumes (running only what the first left
undone). The lock is the kernel's: a killed run releases it; the file itself stays. Where
``fcntl`` is missing (Windows) runs are not locked.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import yaml
from tqdm import tqdm

from contirob_gym._machine import package_versions
from contirob_gym.benchmark.config import BenchmarkConfig
from contirob_gym.benchmark.executors import EXECUTORS
from contirob_gym.benchmark.runner import canonical_hash, plan_trials
from contirob_gym.benchmark.store import RunStore


@dataclass
class RunOutcome:
    """Result of :func:`run_benchmark`: the plan's rows, and counts of this invocation."""

    rows: list[dict]
    ran: int
    skipped: int
    failed: int
    store_path: Path


#: The lock file of a run folder.
LOCK_NAME = "run.lock"


class RunFolderBusyError(RuntimeError):
    """Another run holds the lock of the run folder (see the module docstring).

    Attributes
    ----------
    folder : Path
        The run folder.
    pid : int or None
        Pid of the run holding the lock, as it recorded it (None if unreadable).
    """

    def __init__(self, folder: Path, pid: int | None) -> None:
        self.folder = folder
        self.pid = pid
        holder = "another run" if pid is None else f"another run (pid {pid})"
        super().__init__(
            f"run folder {str(folder)!r} is in use: {holder} is writing it. Wait for it to "
            "finish (or rerun with --wait to wait for it and then resume), or run into "
            "another folder with --out"
        )


def _holder(path: Path) -> int | None:
    try:
        return int(path.read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return None


@contextlib.contextmanager
def lock_run_folder(
    folder: Path, wait: bool = False, on_wait: Callable[[int | None], None] | None = None
) -> Iterator[None]:
    """Hold the exclusive lock of the run folder ``folder`` (an existing directory).

    Parameters
    ----------
    folder : Path
        The run folder.
    wait : bool
        Wait for a busy lock instead of raising.
    on_wait : callable, optional
        Called with the holder's pid before waiting.

    Raises
    ------
    RunFolderBusyError
        The lock is held by another process (or another open of it) and ``wait`` is False.
    """
    try:
        import fcntl
    except ImportError:  # no POSIX locks: runs are not serialised
        yield
        return
    path = folder / LOCK_NAME
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            pid = _holder(path)
            if not wait:
                raise RunFolderBusyError(folder, pid) from None
            if on_wait is not None:
                on_wait(pid)
            fcntl.flock(fd, fcntl.LOCK_EX)
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        yield
    finally:
        os.close(fd)  # releases the lock


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def run_benchmark(
    config: BenchmarkConfig,
    out: str | Path,
    executor: str = "process",
    workers: int = 2,
    command: str | None = None,
    progress: bool = True,
    wait: bool = False,
) -> RunOutcome:
    """Run (or resume) every trial of ``config`` into the folder ``out``.

    Parameters
    ----------
    config : BenchmarkConfig
        The validated config.
    out : str or Path
        Run folder (created).
    executor : {"serial", "process", "ray"}
        Where trials run; never changes a result.
    workers : int
        Parallel workers of the process pool or local Ray.
    command : str, optional
        The command line to record (default: ``sys.argv``).
    progress : bool
        Show a tqdm progress bar.
    wait : bool
        If another run holds the folder's lock, wait for it (then resume) instead of raising.

    Returns
    -------
    RunOutcome
        ``failed`` counts failed trials of the whole plan (stored earlier ones included).

    Raises
    ------
    RunFolderBusyError
        Another run is writing ``out`` (and ``wait`` is False).
    RunStoreError
        ``out/results.sqlite`` is not a SQLite database or is damaged (it is left unchanged).
    """
    if executor not in EXECUTORS:
        raise ValueError(f"executor must be one of {sorted(EXECUTORS)}, got {executor!r}")
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    resolved = config.resolved()
    text = yaml.safe_dump(resolved, sort_keys=False)
    specs = plan_trials(config)

    def waiting(pid: int | None) -> None:
        holder = "another run" if pid is None else f"the run with pid {pid}"
        print(f"waiting for {holder} to release {out}", file=sys.stderr, flush=True)

    with lock_run_folder(out, wait, waiting):
        with RunStore(out / "results.sqlite") as store:
            store.add_invocation(
                command if command is not None else " ".join(sys.argv),
                canonical_hash(resolved),
                text,
                package_versions(),
            )
            _write_atomic(out / "config.resolved.yaml", text)
            done = store.completed()
            todo = [s for s in specs if s.key not in done]
            bar = tqdm(total=len(specs), initial=len(specs) - len(todo), disable=not progress,
                       desc=config.name, unit="trial", dynamic_ncols=True)  # fmt: skip
            n_failed_now = 0
            try:
                for spec, result in EXECUTORS[executor](todo, workers):
                    store.write(spec, result)
                    n_failed_now += result.status != "ok"
                    bar.update(1)
                    bar.set_postfix(failed=n_failed_now, refresh=False)
            finally:
                bar.close()
            rows = store.trials(s.key for s in specs)
    failed = sum(r["status"] != "ok" for r in rows)
    return RunOutcome(rows, len(todo), len(specs) - len(todo), failed, out / "results.sqlite")
