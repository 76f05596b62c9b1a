"""Defaults of the viewer's commands, in a module that imports nothing, so that ``contirob view
--help`` and ``contirob bench viewer --help`` answer without the model."""

#: The only address the viewer binds (loopback).
HOST = "127.0.0.1"
#: Task shown when neither ``--task`` nor ``--run`` names one.
DEFAULT_TASK = "paper"
#: Task of ``contirob bench viewer`` (model-made shapes: no dataset is read).
BENCH_TASK = "synthetic"
