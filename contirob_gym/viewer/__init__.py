"""Interactive backbone viewer: ``contirob view`` serves a page on 127.0.0.1.

A slider per Chebyshev coefficient moves the model backbone in 3D and updates MSE1 and MSE2
(docs/design.md §2) against the chosen ideal shape while dragging; with ``--run RUN_DIR`` a
generation slider replays a population method's trial over the ideal shape. The kinematics and
objectives are computed by the package itself (:mod:`contirob_gym.kinematics`,
:mod:`contirob_gym.metrics`) behind a small JSON API; the page (``static/``, package data) only
projects and draws the points it receives, with no external scripts.

- :mod:`contirob_gym.viewer.app`: the model (:class:`ViewerApp`, :func:`build_app`),
- :mod:`contirob_gym.viewer.runs`: reading a run folder (:class:`RunReplay`),
- :mod:`contirob_gym.viewer.server`: the HTTP server (:func:`make_server`),
- :mod:`contirob_gym.viewer.bench`: the API's update latency.
"""

from __future__ import annotations

import importlib as _importlib
from typing import TYPE_CHECKING, Any

#: Public name -> its module, imported on first use (PEP 562), so that ``contirob view --help``
#: does not import the model.
_NAMES = {
    "RunError": "contirob_gym.viewer.runs",
    "RunReplay": "contirob_gym.viewer.runs",
    "ViewerApp": "contirob_gym.viewer.app",
    "ViewerError": "contirob_gym.viewer.app",
    "build_app": "contirob_gym.viewer.app",
    "main": "contirob_gym.viewer.cli",
    "make_server": "contirob_gym.viewer.server",
}

if TYPE_CHECKING:
    from contirob_gym.viewer.app import ViewerApp, ViewerError, build_app
    from contirob_gym.viewer.cli import main
    from contirob_gym.viewer.runs import RunError, RunReplay
    from contirob_gym.viewer.server import make_server

__all__ = ["RunError", "RunReplay", "ViewerApp", "ViewerError", "build_app", "main", "make_server"]


def __getattr__(name: str) -> Any:
    if name in _NAMES:
        value = getattr(_importlib.import_module(_NAMES[name]), name)
        globals()[name] = value  # looked up once
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_NAMES))
