"""Protocol 3's trial isolation: the method runs in a fresh worker process behind one channel.

Protocols 1 and 2 run a trial's method in the runner's process, so their information classes and
their counter hold only for adapters that follow the rules (issue 22: an adapter can read
``Feedback._ev.residuals``, solve the target handed to ``observe_target`` off the counter, read
the stored optimum, reset ``CountedProblem.used`` found on the stack, or evaluate through
``counted.problem``). Under protocol 3 (:func:`run_isolated`, called by
:func:`contirob_gym.benchmark.runner.run_trial` for ``spec.protocol >= 3``):

- The **parent** builds the trial's problem, its counter (:class:`CountedProblem`), the target, its
  reference optimum and (noisy tasks) the truth, and keeps them. It starts one worker per trial
  and answers the worker's requests: it checks and counts every asked batch
  (:func:`~contirob_gym.benchmark.runner.serve_batch`: the same budget rule, Jacobian rows cost
  :data:`~contirob_gym.kinematics.JACOBIAN_COST`) and the result is read off its counter only.
- The **worker** receives, through one ``multiprocessing`` pipe of plain arrays and small dicts
  (:func:`encode` / :func:`decode`: a JSON header and raw ``float64``/``int64``/``bool`` buffers,
  never a pickle), exactly what the method's information class allows (:data:`SENT_FIELDS`):
  ``fitness`` (``scalar``), and ``mse1``, ``mse2`` (``objectives``), ``residuals``
  (``residual``), ``jacobian`` when asked (``gradient``). Only an amortised method
  (``Optimizer.amortised``) is sent the target's *reading* (division points, TCP vector, ``L``;
  never the truth) for ``observe_target``, and its task's ``train`` split (the data it learns
  from); nothing of ``val`` or ``test`` and no optimum ever reaches a worker.
- The worker is a fork of a ``forkserver`` that has imported the heavy modules and compiled the
  kernels (:mod:`._preload`) but read no dataset, so a fresh process per trial is cheap. Before
  the method is made, the worker installs an audit hook (:func:`install_guard`,
  :func:`sys.addaudithook`, which cannot be removed) that refuses opening the package's dataset
  archives, the ``leaderboards/`` files and run stores (any ``*.sqlite``), another process's
  ``/proc`` entries, ``ctypes`` loading, links and symlinks, and starting programs, and it sets
  :data:`contirob_gym.datasets.ISOLATED_READ` so the dataset loaders answer only from what the
  parent sent and refuse the rest with ``PermissionError``.
- A worker that dies, exceeds :data:`WALL_LIMIT_S`, or breaks the channel protocol gives a
  ``failed`` trial whose error says which; the parent's state is never at risk. Workers die with
  their parent (:func:`~contirob_gym.benchmark.executors.die_with_parent`: the forkserver exits
  when the parent does, and its workers get ``SIGKILL`` then).

The worker drives the method exactly as the in-process runner does (ask/tell with
populations after each tell, or a callback library through ``run_direct``), so an isolated
trial of a conforming method gives the same numbers as an in-process one (every shipped ask/tell
method was checked: coefficients, curve and populations identical). A method registered outside
the package is found by importing its adapter's module in the worker. As with any ``forkserver``
or ``spawn`` process, a script that runs trials needs the ``if __name__ == "__main__":`` guard.

Cost: about 0.1-0.17 s per trial on top of the trial itself (the fork of the preloaded server
and the channel round trips; measured on 100 budget-20 trials on 2 shared cores under a load
of 7-12), and 15-20 s once per process to start the server.

What isolation cannot hide: the synthetic task's targets are regenerated from a public seed
(anyone can recompute them), and an amortised method, which is given the reading, can evaluate
the model on it with its own code; its row says it is amortised.

Policy methods (``kind == "policy"``: PPO, SAC) act in an env, which in the worker is made from
the reading alone (:class:`~contirob_gym.envs.TargetReading`, the env's ``target=``): it loads no
dataset for its target, knows no optimum and draws no noise (on a noisy task it fits the one fixed
reading the parent sent, as every other method's trial does), and it only truncates at its step
limit. After each env step the worker sends the step's coefficients to the parent, which counts
them as one evaluation (:func:`~contirob_gym.benchmark.runner.serve_batch`, the budget rule
included) and answers with what the method's class may see and whether the trial ends: the budget
is spent, or the step succeeded by the task's rule on the parent's counted evaluation
(:class:`PolicyEnd`: protocol 3's ``fitness <= 2 reference + 1e-9``, the reference being the
reading's in-box optimum on a noisy task, else the dataset's optimum on the truth). A truncated
episode restarts from the env's reset, as in :func:`~contirob_gym.benchmark.runner._drive_policy`.
The policy acts on its observations only, so the worker runs up to :data:`POLICY_WINDOW` steps
ahead of the answers; the parent counts steps in order and drops those sent after the end.

So on a noise-free task a policy's isolated trial takes the same actions, counts the same
coefficients and ends at the same step as the in-process drive in an env made from the dataset
(tested for PPO and SAC, a truncation and a success included; every protocol-3 env has
``sensing="task"``, so both see the same reading). On a noisy task it ends when the reading's
optimum is reached, which the in-process env, scoring success on the truth, never did. A policy
trial costs about what it costs in process (a tiny PPO at budget 200: 0.40 s isolated, 0.39 s in
process, 20 trials on 2 shared cores under a load of 4-6; the worker loads the model each trial,
about 0.1 s).
"""

from __future__ import annotations

import importlib
import json
import multiprocessing
import os
import struct
import sys
import time
import traceback
from multiprocessing.connection import Connection
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from contirob_gym.benchmark.observer import CountedProblem
    from contirob_gym.benchmark.protocol import MethodInfo, Optimizer
    from contirob_gym.benchmark.runner import TrialResult, TrialSpec

__all__ = [
    "SENT_FIELDS",
    "WALL_LIMIT_S",
    "ChannelError",
    "IsolationError",
    "PolicyEnd",
    "decode",
    "encode",
    "install_guard",
    "run_isolated",
    "worker_context",
]

#: Wall-time limit of one isolated trial [s]; a worker still running then is killed.
WALL_LIMIT_S = 1800.0
#: Seconds the parent waits for a worker that closed its channel to exit (for its exit code).
JOIN_S = 5.0
#: Largest message on the channel [bytes] (a 1000 x 27 x 10 Jacobian batch is 2.2 MB).
MAX_MESSAGE_BYTES = 64 * 2**20
#: Array dtypes the channel carries.
CHANNEL_DTYPES = ("float64", "int64", "bool")
#: What a worker is told of an evaluation, per information class (docs/design.md §5).
SENT_FIELDS: dict[str, tuple[str, ...]] = {
    "scalar": ("fitness",),
    "objectives": ("fitness", "mse1", "mse2"),
    "residual": ("fitness", "mse1", "mse2", "residuals"),
    "gradient": ("fitness", "mse1", "mse2", "residuals", "jacobian"),
}
#: Env steps a policy's worker runs ahead of the parent's answers (each answer is about 0.5 kB,
#: so the answers in flight stay well inside a pipe's buffer).
POLICY_WINDOW = 16
#: Modules the forkserver imports (and whose kernels it compiles) before forking workers.
PRELOAD = (
    "contirob_gym.protocols.protocol3._preload",
    "contirob_gym.protocols.protocol3._preload_policy",
)


class IsolationError(RuntimeError):
    """An isolated trial's worker failed: it died, timed out, or its method raised."""


class ChannelError(IsolationError):
    """A message on the worker channel is not one the protocol allows."""


# -- the channel: plain arrays and small dicts ------------------------------------------------


def encode(message: dict[str, Any]) -> bytes:
    """Frame a message: ``<u8 header length>``, a JSON header, then the raw array buffers.

    Values may be ``None``, ``bool``, ``int``, ``float`` (``repr``-exact through JSON), ``str``,
    lists, tuples (sent as lists), ``str``-keyed dicts and numpy arrays of
    :data:`CHANNEL_DTYPES` (sent as their bytes, so every bit arrives); anything else raises
    :class:`ChannelError`.
    """
    buffers: list[bytes] = []

    def walk(v: Any) -> Any:
        if isinstance(v, np.ndarray):
            if v.dtype.name not in CHANNEL_DTYPES:
                raise ChannelError(f"the channel carries {CHANNEL_DTYPES} arrays, not {v.dtype}")
            a = v if v.flags.c_contiguous else v.copy(order="C")  # (ascontiguousarray: ndim >= 1)
            buffers.append(a.tobytes())
            return {"__array__": len(buffers) - 1, "dtype": a.dtype.name, "shape": list(a.shape)}
        if isinstance(v, dict):
            if not all(isinstance(k, str) for k in v) or "__array__" in v:
                raise ChannelError("channel dicts need str keys other than '__array__'")
            return {k: walk(x) for k, x in v.items()}
        if isinstance(v, list | tuple):
            return [walk(x) for x in v]
        if v is None or isinstance(v, bool | str):
            return v
        if isinstance(v, int | np.integer):
            return int(v)
        if isinstance(v, float | np.floating):
            return float(v)
        raise ChannelError(f"the channel carries plain data and arrays, not {type(v).__name__}")

    head = json.dumps(walk(message), separators=(",", ":")).encode()
    return struct.pack("<Q", len(head)) + head + b"".join(buffers)


def decode(frame: bytes) -> dict[str, Any]:
    """Inverse of :func:`encode`; :class:`ChannelError` for a frame it did not make."""
    if len(frame) < 8:
        raise ChannelError(f"a frame holds at least 8 bytes, got {len(frame)}")
    (n,) = struct.unpack("<Q", frame[:8])
    if 8 + n > len(frame):
        raise ChannelError(f"header of {n} bytes in a frame of {len(frame)}")
    try:
        head = json.loads(frame[8 : 8 + n])
    except ValueError as exc:
        raise ChannelError(f"unreadable header: {exc}") from None
    body = memoryview(frame)[8 + n :]
    offset = 0

    def walk(v: Any) -> Any:
        nonlocal offset
        if isinstance(v, dict):
            if "__array__" in v:
                dtype, shape = v.get("dtype"), v.get("shape")
                if dtype not in CHANNEL_DTYPES or not (
                    isinstance(shape, list) and all(isinstance(s, int) and s >= 0 for s in shape)
                ):
                    raise ChannelError(f"bad array descriptor {v!r}")
                size = int(np.prod(shape, dtype=np.int64)) * np.dtype(dtype).itemsize
                if offset + size > len(body):
                    raise ChannelError("array data runs past the end of the frame")
                arr = np.frombuffer(body[offset : offset + size], dtype=dtype).reshape(tuple(shape))
                offset += size
                return arr.copy()
            return {k: walk(x) for k, x in v.items()}
        if isinstance(v, list):
            return [walk(x) for x in v]
        return v

    out = walk(head)
    if offset != len(body):
        raise ChannelError(f"{len(body) - offset} bytes after the last array")
    if not isinstance(out, dict):
        raise ChannelError(f"a message is a dict, got {type(out).__name__}")
    return out


def _send(conn: Connection, message: dict[str, Any]) -> None:
    conn.send_bytes(encode(message))


def _recv(conn: Connection) -> dict[str, Any]:
    return decode(conn.recv_bytes(MAX_MESSAGE_BYTES))


# -- the worker's guard ------------------------------------------------------------------------


def guarded_paths() -> tuple[Path, ...]:
    """Folders an isolated worker may not open files in: the package's data folder, the data
    folder in use (:func:`contirob_gym.datasets.data_dir`) and the checkout's ``leaderboards/``."""
    import contirob_gym
    from contirob_gym import datasets

    root = Path(contirob_gym.__file__).resolve().parent
    folders = {root / "data", datasets.data_dir().resolve(), root.parent / "leaderboards"}
    return tuple(sorted(folders))


#: Audit events refused outright in an isolated worker (loading native code, starting programs,
#: making links that could alias a guarded file, opening a database).
REFUSED_EVENTS = frozenset(
    (
        "ctypes.dlopen",
        "ctypes.dlsym",
        "ctypes.dlsym/handle",
        "os.system",
        "os.exec",
        "os.posix_spawn",
        "os.spawn",
        "subprocess.Popen",
        "pty.spawn",
        "os.symlink",
        "os.link",
        "sqlite3.connect",
        "sqlite3.connect/handle",
    )
)


def _guarded_names(folders: tuple[str, ...]) -> frozenset[str]:
    """Names of the files in the guarded folders (recursively)."""
    names = set()
    for folder in folders:
        for _, _, files in os.walk(folder):
            names.update(files)
    return frozenset(names)


def _refused_path(
    path: str, folders: tuple[str, ...], own: str, names: frozenset[str] = frozenset()
) -> str | None:
    """Why opening ``path`` is refused (``None``: allowed). A relative path whose name is that
    of a guarded file is refused wherever it resolves (``os.open(name, dir_fd=...)`` resolves
    against a directory the audit event does not show)."""
    if not os.path.isabs(path) and os.path.basename(path) in names:
        return "it has the name of a guarded file"
    real = os.path.realpath(path)
    for folder in folders:
        if real == folder or real.startswith(folder + os.sep):
            return f"it lies in {folder}"
    if real.endswith((".sqlite", ".sqlite-wal", ".sqlite-shm", ".sqlite-journal")):
        return "it is a run store"
    parts = real.split(os.sep)
    if len(parts) > 2 and parts[1] == "proc" and parts[2].isdigit() and parts[2] != own:
        return "it belongs to another process"
    return None


def install_guard() -> None:
    """Install the isolated worker's audit hook (irrevocable for the life of the process).

    It raises ``PermissionError`` for the events of :data:`REFUSED_EVENTS` and for ``open`` (or
    ``os.rename``) of a path in :func:`guarded_paths` (symlinks resolved), of a relative path
    named like a file there, of any run store (``*.sqlite``) or of another process's ``/proc``
    entry (file descriptors, already open, are let through: the worker inherits none of the
    parent's files but its channel).
    """
    folders = tuple(str(p) for p in guarded_paths())
    own = str(os.getpid())
    names = _guarded_names(folders)

    def hook(event: str, args: tuple) -> None:
        if event in REFUSED_EVENTS:
            raise PermissionError(f"isolated benchmark worker: {event} is refused")
        paths: tuple[Any, ...] = ()
        if event == "open" and args:
            paths = args[:1]
        elif event == "os.rename":  # moving a guarded file out of its folder
            paths = args[:2]
        for arg in paths:
            if not isinstance(arg, str | bytes | os.PathLike):
                continue  # an open file descriptor (opened, so checked, before)
            path = os.fsdecode(arg)
            why = _refused_path(path, folders, own, names)
            if why is not None:
                raise PermissionError(
                    f"isolated benchmark worker: opening {path!r} is refused ({why})"
                )

    sys.addaudithook(hook)


def _supplied_reader(supply: dict[str, Any]) -> Any:
    """The worker's :data:`contirob_gym.datasets.ISOLATED_READ`: the split the parent sent."""

    def read(version: str, split: str, robot: str) -> tuple[dict[str, np.ndarray], dict]:
        if supply and (version, split, robot) == (supply["version"], "train", supply["robot"]):
            narrowed = set(supply.get("float32", ()))  # sent widened (exactly) as float64
            arrays = {k: v.astype(np.float32) if k in narrowed else v
                      for k, v in supply["arrays"].items()}  # fmt: skip
            for arr in arrays.values():
                arr.flags.writeable = False
            return arrays, supply["meta"]
        raise PermissionError(
            f"isolated benchmark worker: dataset {version!r} {robot}/{split} is refused (a "
            "worker reads no dataset; an amortised method is sent its task's train split only)"
        )

    return read


# -- the worker ---------------------------------------------------------------------------------


class _Received:
    """The worker's view of one evaluation: only the fields the parent sent.

    Reading any other field of an :class:`~contirob_gym.kinematics.Evaluation` raises
    ``PermissionError`` (the parent withheld it), so even ``Feedback._ev`` holds nothing above
    the method's class.
    """

    _FIELDS = ("fitness", "mse1", "mse2", "residuals", "jacobian", "points", "tcp")

    def __init__(self, fields: dict[str, Any], information: str) -> None:
        self._fields = fields
        self._information = information

    def __getattr__(self, name: str) -> Any:
        if name.startswith("_"):
            raise AttributeError(name)
        fields = self.__dict__["_fields"]
        if name in fields:
            return fields[name]
        if name == "F" and "mse1" in fields:
            return np.stack([fields["mse1"], fields["mse2"]], axis=-1)
        if name in self._FIELDS or name == "F":
            raise PermissionError(
                f"isolated benchmark worker: {name!r} was withheld by the parent (information "
                f"class {self.__dict__['_information']!r} is sent {sorted(fields)})"
            )
        raise AttributeError(name)


class _Stopped(Exception):
    """The parent ended the trial (budget spent)."""


class _Worker:
    """The worker's side of one trial: makes the method and drives it over the channel."""

    def __init__(self, conn: Connection, init: dict[str, Any]) -> None:
        from contirob_gym.benchmark.problem import SearchSpace
        from contirob_gym.benchmark.protocol import REGISTRY, get_method

        self.conn = conn
        if init["method"] not in REGISTRY:  # registered outside the package (a plug-in, a test)
            importlib.import_module(init["module"])
        info = get_method(init["method"])
        self.information = info.information
        space = SearchSpace(init["lower"], init["upper"])
        seed = np.random.SeedSequence(tuple(init["entropy"]))
        settings = info.settings_cls(**init["settings"])
        self.opt: Optimizer = info.cls(space, init["budget"], seed, settings, repeat=init["repeat"])
        self.seed = seed
        self.budget: int | None = init["budget"]
        self.policy = info.cls.kind == "policy"
        self.task, self.split = str(init["task"]), str(init["split"])
        self.exhausted = False
        self.reading: tuple[np.ndarray, np.ndarray, float] | None = None
        if init.get("target") is not None:
            t = init["target"]
            self.reading = (t["points"], t["tcp"], float(t["length"]))
            self.opt.observe_target(*self.reading)

    def serve(self, X: np.ndarray, jac: bool) -> Any:
        """Ask the parent to evaluate ``X (n, 2K)``: the method's feedback, or ``None`` once the
        trial has ended."""
        from contirob_gym.benchmark.protocol import Feedback

        if self.exhausted:
            return None
        batch = np.array(X, dtype=np.float64, ndmin=2)
        _send(self.conn, {"op": "ask", "X": batch, "jacobian": bool(jac)})
        reply = _recv(self.conn)
        if reply.get("op") == "stop":
            self.exhausted = True
            return None
        if reply.get("op") != "feedback":
            raise ChannelError(f"expected feedback or stop, got {reply.get('op')!r}")
        self.exhausted = bool(reply["exhausted"])
        return Feedback(_Received(reply["fields"], self.information), self.information)  # type: ignore[arg-type]

    def run(self) -> None:
        from contirob_gym.benchmark.methods._recast import RecastOptimizer
        from contirob_gym.benchmark.protocol import Query

        opt = self.opt
        try:
            if self.policy:
                self.run_policy()
            elif isinstance(opt, RecastOptimizer):
                opt.run_direct(self.serve)
            else:
                while not self.exhausted:
                    query = opt.ask()
                    if query is None:
                        break
                    X, jac = (
                        (query.X, query.jacobian) if isinstance(query, Query) else (query, False)
                    )
                    feedback = self.serve(X, jac)
                    if feedback is None:
                        break
                    opt.tell(np.array(X, dtype=np.float64, ndmin=2), feedback)
                    pop = opt.population()
                    if pop is not None:
                        PX, PF = pop
                        F = None if PF is None else np.asarray(PF, np.float64)
                        _send(
                            self.conn, {"op": "population", "X": np.asarray(PX, np.float64), "F": F}
                        )
        finally:
            opt.close()

    def run_policy(self) -> None:
        """Drive a policy method in its env made from the reading (``target=``), as
        :func:`~contirob_gym.benchmark.runner._drive_policy` does in an env made from the
        dataset: reset with the trial's seed, one ``step`` message per env step (its
        coefficients, counted by the parent), until the parent ends the trial; a truncated
        episode restarts from the env's reset.

        The policy acts on its observations only, so the worker does not wait for each answer:
        it runs up to :data:`POLICY_WINDOW` steps ahead of the parent's answers (never past the
        budget), reading them as they come. The parent counts the steps in order until it ends
        the trial and drops the ones sent after, uncounted, so the counted steps are those of a
        worker that waits for every answer, without a round trip per step.
        """
        import gymnasium as gym

        from contirob_gym.benchmark.protocol import seed_int
        from contirob_gym.envs import TargetReading, published_ids

        agent: Any = self.opt  # a runner._Policy: env_id, env_kwargs(task, split), act(obs)
        if self.reading is None:
            raise IsolationError(
                f"{type(agent).__name__} is a policy method but was sent no reading: a policy "
                "acts on the target's reading, which only amortised methods are sent"
            )
        points, tcp, length = self.reading
        kwargs = dict(agent.env_kwargs(self.task, self.split))
        kwargs["target"] = TargetReading(points, tcp, length)  # never the dataset's targets
        with published_ids():  # a published protocol's agent runs in its frozen env on purpose
            env = gym.make(agent.env_id, **kwargs)
        try:
            options = {"target_index": 0}  # the env's one target (no draw: as _drive_policy)
            obs, _ = env.reset(seed=seed_int(self.seed), options=options)
            sent = unanswered = 0
            while True:
                obs, _, terminated, truncated, info = env.step(agent.act(obs))
                coeffs = np.asarray(info["coeffs"], dtype=np.float64).reshape(-1)
                _send(self.conn, {"op": "step", "coeffs": coeffs})
                sent += 1
                unanswered += 1
                while unanswered:
                    last = self.budget is not None and sent >= self.budget
                    if unanswered < POLICY_WINDOW and not last and not self.conn.poll(0):
                        break
                    reply = _recv(self.conn)
                    unanswered -= 1
                    if reply.get("op") != "feedback":
                        raise ChannelError(f"expected feedback, got {reply.get('op')!r}")
                    if reply["exhausted"] or reply["terminated"]:
                        return
                if self.budget is not None and sent >= self.budget:
                    raise ChannelError(f"{sent} steps counted and the trial did not end")
                if terminated or truncated:  # (an env made from a reading never terminates)
                    obs, _ = env.reset(options=options)
        finally:
            env.close()


def _release_forkserver() -> None:
    """Close this worker's copy of the forkserver's "alive" pipe.

    The forkserver exits when every holder of that pipe's write end is gone, and it hands a copy
    to each process it forks. A worker holding it would keep the server alive after the trial's
    parent died, and the server's death is what kills the worker (its parent-death signal).
    """
    from multiprocessing import forkserver

    server = forkserver._forkserver
    fd = getattr(server, "_forkserver_alive_fd", None)
    if fd is not None:
        os.close(fd)
        setattr(server, "_forkserver_alive_fd", None)  # noqa: B010  (private, untyped)


def _worker_main(conn: Connection) -> None:
    """Entry point of an isolated worker (a fork of the forkserver)."""
    from contirob_gym import datasets
    from contirob_gym.benchmark.executors import die_with_parent

    _release_forkserver()
    die_with_parent(os.getppid())  # the forkserver, which exits when the trial's parent does
    try:
        init = _recv(conn)
        if datasets._cache:
            raise IsolationError("the worker started with dataset arrays in its cache")
        datasets.ISOLATED_READ = _supplied_reader(init.pop("train", None) or {})
        install_guard()
        worker = _Worker(conn, init)
        worker.run()
        _send(conn, {"op": "done"})
    except (EOFError, BrokenPipeError, ConnectionResetError):
        os._exit(1)  # the parent is gone
    except BaseException:
        try:
            _send(conn, {"op": "error", "traceback": traceback.format_exc()})
        except (EOFError, BrokenPipeError, ConnectionResetError):
            os._exit(1)
    conn.close()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)  # all is sent: skip the interpreter's teardown (about 50 ms with torch loaded)


# -- the parent ---------------------------------------------------------------------------------

_CONTEXT: Any = None


def worker_context() -> Any:
    """The ``forkserver`` context (``spawn`` where there is none) whose server preloads
    :data:`PRELOAD`: the methods and compiled kernels, no dataset."""
    global _CONTEXT
    if _CONTEXT is None:
        methods = multiprocessing.get_all_start_methods()
        ctx = multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")
        if ctx.get_start_method() == "forkserver":
            ctx.set_forkserver_preload(list(PRELOAD))
        _CONTEXT = ctx
    return _CONTEXT


def _train_supply(spec: TrialSpec, info: MethodInfo) -> dict[str, Any] | None:
    """The train split an amortised method learns from, as plain arrays (else ``None``)."""
    if not info.amortised:
        return None
    from contirob_gym import datasets
    from contirob_gym.tasks import get_task

    task = get_task(spec.task, spec.protocol)
    if task.dataset == "synthetic":  # regenerated from its public seed, no archive to read
        return None
    arrays, meta = datasets._read(task.dataset)
    prefix = f"{task.robot}/train/"
    sent = {k: np.asarray(v) for k, v in arrays.items() if k.startswith(prefix)}
    # float32 arrays (dataset v1's backbones and inputs) travel as float64, an exact widening
    # that the worker's reader undoes, so the channel keeps its three dtypes
    narrowed = sorted(k for k, v in sent.items() if v.dtype == np.float32)
    sent.update({k: sent[k].astype(np.float64) for k in narrowed})
    small_meta = {"sha256": meta["sha256"], "robots": meta["robots"]}
    return {"version": task.dataset, "robot": task.robot, "arrays": sent, "meta": small_meta,
            "float32": narrowed}  # fmt: skip


class PolicyEnd:
    """The parent's termination rule of a policy trial: whether a counted env step succeeded.

    The env in the worker knows no optimum, so the parent, which holds it, decides on its own
    counted evaluation of the step's coefficients, with the task's success rule
    (:meth:`~contirob_gym.tasks.Task.success_rule`, protocol 3's
    ``fitness <= 2 reference + 1e-9``, :mod:`contirob_gym.protocols.protocol3.scoring`) on what
    the trial is scored on: from protocol 3 on, a noisy task's fitness on the reading against the
    reading's in-box optimum (:mod:`contirob_gym.protocols.protocol3.references`); otherwise the
    truth's fitness against the dataset's optimum (the rule the in-process env applies).

    Parameters
    ----------
    spec : TrialSpec
        The trial.
    counted : CountedProblem
        Its counter (``problem`` what the method sees, ``truth`` the noise-free problem or
        ``None``).
    optimum : float
        The dataset's reference optimum of the target (``MSE1 + MSE2`` at ``K``).
    """

    def __init__(self, spec: TrialSpec, counted: CountedProblem, optimum: float) -> None:
        from contirob_gym.protocols.protocol3.scoring import scores_estimation
        from contirob_gym.tasks import get_task

        task = get_task(spec.task, spec.protocol)
        self.factor, self.atol = task.success_rule()
        self.truth = counted.truth
        if spec.protocol >= 3 and scores_estimation(task):
            from contirob_gym.protocols.protocol3.references import load

            refs = load(task, spec.split)
            self.reference = float(refs.fitness[refs.index([spec.target_id])[0]])
            self.truth = None  # scored on what the method sees
        else:
            self.reference = float(optimum)

    def __call__(self, X: np.ndarray, ev: Any) -> bool:
        """Whether the step ``X (1, 2K)``, evaluated as ``ev`` by the counter, succeeded."""
        fit = ev.fitness if self.truth is None else self.truth.evaluate_batch(X).fitness
        return bool(fit[0] <= self.factor * self.reference + self.atol)


def _feedback_fields(ev: Any, information: str, jac: bool) -> dict[str, Any]:
    fields: dict[str, Any] = {}
    for name in SENT_FIELDS[information]:
        if name == "jacobian":
            fields[name] = ev.jacobian if jac else None
        else:
            fields[name] = getattr(ev, name)
    return fields


def _receive(conn: Connection, proc: Any, deadline: float, limit: float) -> dict[str, Any]:
    """The worker's next message; :class:`IsolationError` when it times out or dies."""
    while True:
        left = deadline - time.monotonic()
        if left <= 0:
            raise IsolationError(
                f"isolated worker exceeded the wall-time limit of {limit:g} s and was killed"
            )
        if conn.poll(min(left, 1.0)):
            try:
                return _recv(conn)
            except (EOFError, ConnectionResetError):
                proc.join(JOIN_S)
                raise IsolationError(
                    f"isolated worker died (exit code {proc.exitcode}) before it finished"
                ) from None
            except (OSError, ChannelError) as exc:  # not a frame, or one over MAX_MESSAGE_BYTES
                raise ChannelError(f"isolated worker broke the channel protocol: {exc}") from None
        if not proc.is_alive():
            proc.join(JOIN_S)
            raise IsolationError(
                f"isolated worker died (exit code {proc.exitcode}) before it finished"
            )


def _checked_array(msg: dict, key: str, ndim: int, allow_none: bool = False) -> np.ndarray | None:
    v = msg.get(key)
    if v is None and allow_none:
        return None
    if not isinstance(v, np.ndarray) or v.dtype != np.float64 or v.ndim != ndim:
        raise ChannelError(
            f"message {msg.get('op')!r}: {key} must be a float64 array of {ndim} dims"
        )
    return v


def _drive(
    spec: TrialSpec, info: MethodInfo, counted: CountedProblem, optimum: float, limit: float
) -> None:
    """Run the worker of one trial, answering its requests through ``counted`` (``optimum``:
    the target's reference optimum, for a policy trial's :class:`PolicyEnd`)."""
    from contirob_gym.benchmark.runner import serve_batch

    policy_end = PolicyEnd(spec, counted, optimum) if info.cls.kind == "policy" else None
    ended = False  # (a policy trial) the parent ended it: later steps are not counted
    problem = counted.problem
    init: dict[str, Any] = {
        "op": "init",
        "method": spec.method,
        "module": info.cls.__module__,
        "settings": dict(spec.settings),
        "lower": problem.space.lower,
        "upper": problem.space.upper,
        "budget": spec.budget,
        "entropy": list(spec.entropy),
        "repeat": spec.repeat,
        "task": spec.task,
        "split": spec.split,
        "target": None,
        "train": _train_supply(spec, info),
    }
    if info.amortised:  # the reading, never the truth (on a noisy task, problem is the reading)
        init["target"] = {
            "points": problem.ideal_points,
            "tcp": problem.ideal_tcp,
            "length": problem.length,
        }
    name = info.cls.__name__
    ctx = worker_context()
    parent_conn, child_conn = ctx.Pipe(duplex=True)
    proc = ctx.Process(
        target=_worker_main, args=(child_conn,), daemon=True, name=f"contirob-trial-{spec.method}"
    )
    proc.start()
    child_conn.close()
    deadline = time.monotonic() + limit
    try:
        _send(parent_conn, init)
        while True:
            msg = _receive(parent_conn, proc, deadline, limit)
            op = msg.get("op")
            if op in ("ask", "population", "step") and (op == "step") != (policy_end is not None):
                why = ("a policy method's worker only steps its env" if policy_end is not None
                       else "only a policy method's worker steps an env")  # fmt: skip
                raise ChannelError(f"isolated worker broke the channel protocol: op {op!r} ({why})")
            if op == "step":
                assert policy_end is not None
                x = _checked_array(msg, "coeffs", 1)
                assert x is not None
                if ended:  # sent ahead before the worker read the end: dropped, uncounted
                    continue
                served = serve_batch(name, info.information, counted, x[None, :], False)
                assert served is not None  # one row, with at least one evaluation left
                fields = _feedback_fields(served[1], info.information, False)
                terminated = policy_end(served[0], served[1])
                ended = terminated or counted.exhausted
                reply = {
                    "op": "feedback",
                    "fields": fields,
                    "exhausted": counted.exhausted,
                    "terminated": terminated,
                }
                _send(parent_conn, reply)
            elif op == "ask":
                X = _checked_array(msg, "X", 2)
                jac = msg.get("jacobian")
                if not isinstance(jac, bool):
                    raise ChannelError("message 'ask': jacobian must be true or false")
                served = None
                if not counted.exhausted:
                    served = serve_batch(name, info.information, counted, X, jac)  # type: ignore[arg-type]
                if served is None:
                    _send(parent_conn, {"op": "stop"})
                else:
                    fields = _feedback_fields(served[1], info.information, jac)
                    _send(
                        parent_conn,
                        {"op": "feedback", "fields": fields, "exhausted": counted.exhausted},
                    )
            elif op == "population":
                PX = _checked_array(msg, "X", 2)
                PF = _checked_array(msg, "F", 2, allow_none=True)
                counted.add_generation(PX, PF)  # type: ignore[arg-type]
            elif op == "done":
                break
            elif op == "error":
                raise IsolationError(
                    f"the method failed in its isolated worker:\n{msg.get('traceback')}"
                )
            else:
                raise ChannelError(f"isolated worker broke the channel protocol: op {op!r}")
    except BaseException:
        parent_conn.close()
        proc.kill()
        proc.join()
        raise
    # Done: everything the trial needs is here. The worker exits by itself; it is killed anyway
    # (a worker that reported done and kept running gets nothing more) and reaped on the next
    # start, not waited for (its exit, unmapping torch's pages, took 50 ms per trial).
    parent_conn.close()
    proc.kill()


def run_isolated(spec: TrialSpec, wall_limit: float | None = None) -> TrialResult:
    """Run one trial with its method in an isolated worker process; never raises.

    Parameters
    ----------
    spec : TrialSpec
        The trial (any protocol; the runner calls this for protocol 3 and above).
    wall_limit : float, optional
        Wall-time limit [s] of the worker (default :data:`WALL_LIMIT_S`).

    Returns
    -------
    TrialResult
        Read off the parent's counter only (``failed`` with the reason when the worker's method
        raised, the worker died, timed out or broke the channel protocol).
    """
    from contirob_gym.benchmark.protocol import get_method
    from contirob_gym.benchmark.runner import (
        TrialResult,
        counted_problem,
        make_problem,
        trial_result,
    )

    limit = WALL_LIMIT_S if wall_limit is None else float(wall_limit)
    try:
        problem, optimum, truth = make_problem(spec)
        info = get_method(spec.method)
        if info.cls.kind == "policy" and not info.amortised:
            raise IsolationError(
                f"{spec.method!r} is a policy method that is not amortised: a policy acts on "
                "the target's reading, which an isolated worker sends amortised methods only"
            )
        info.settings_cls(**spec.settings)  # a bad setting fails here, in the parent
        counted = counted_problem(spec, problem, truth)  # protocol 3's Jacobian kernel and cost
        start = time.perf_counter()
        _drive(spec, info, counted, optimum, limit)
        wall = time.perf_counter() - start
        if counted.best_x is None:
            raise RuntimeError(f"method {spec.method!r} finished without evaluating anything")
    except Exception:
        return TrialResult(key=spec.key, status="failed", error=traceback.format_exc())
    return trial_result(spec, counted, optimum, wall)
