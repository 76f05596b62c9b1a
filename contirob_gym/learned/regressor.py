"""The regressor's trained model, evaluated in numpy (float64).

A model file (``.pt``, format :data:`MODEL_FORMAT`, written by
:func:`contirob_gym.learned.regressor_training.fit`) holds an MLP ``Linear, ReLU, ..., Linear``
from the standardised 27-feature (:func:`~contirob_gym.learned.features.shape_features`) to the
standardised ``2K`` optimum coefficients. :func:`load_model` reads it once per path and hash into
a :class:`RegressorModel` whose :meth:`~RegressorModel.predict` is plain numpy, so a trial touches
no torch state.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from contirob_gym.tasks import Sensing

#: Format tag stored in every regressor model file.
MODEL_FORMAT = "contirob-regressor/1"


@dataclass(frozen=True)
class RegressorModel:
    """A trained regressor, evaluated in numpy (float64; no torch state is touched per trial).

    Attributes
    ----------
    task, dataset, robot : str
        What it was trained on.
    K : int
        Modes per axis of its outputs.
    length : float
        ``L`` of its dataset.
    layers : tuple of (ndarray (out, in), ndarray (out,))
        Weights and biases; ReLU between layers.
    x_mean, x_std : ndarray, shape (27,)
        Input standardisation.
    y_mean, y_std : ndarray, shape (2K,)
        Output standardisation.
    """

    task: str
    dataset: str
    robot: str
    K: int
    length: float
    layers: tuple
    x_mean: np.ndarray
    x_std: np.ndarray
    y_mean: np.ndarray
    y_std: np.ndarray

    def predict(self, features: np.ndarray) -> np.ndarray:
        """Coefficients ``(n, 2K)`` for features ``(n, 27)`` (or ``(2K,)`` for ``(27,)``):
        ``y = y_std * MLP((x - x_mean) / x_std) + y_mean``."""
        h = (np.asarray(features, dtype=np.float64) - self.x_mean) / self.x_std
        for i, (W, b) in enumerate(self.layers):
            h = h @ W.T + b
            if i < len(self.layers) - 1:
                h = np.maximum(h, 0.0)
        return h * self.y_std + self.y_mean


def to_model(payload: dict) -> RegressorModel:
    """The :class:`RegressorModel` of a loaded model file's payload (``ValueError`` for another
    format)."""
    if payload.get("format") != MODEL_FORMAT:
        raise ValueError(f"not a regressor model (format {payload.get('format')!r})")
    state = payload["state_dict"]
    n_layers = len(payload["hidden"]) + 1
    layers = []
    for i in range(n_layers):
        W = state[f"net.{2 * i}.weight"].double().numpy()
        b = state[f"net.{2 * i}.bias"].double().numpy()
        layers.append((W, b))
    stats = {k: payload[k].double().numpy() for k in ("x_mean", "x_std", "y_mean", "y_std")}
    return RegressorModel(payload["task"], payload["dataset"], payload["robot"], int(payload["K"]),
                          float(payload["length"]), tuple(layers), **stats)  # fmt: skip


def _read_only_copy(a: np.ndarray) -> np.ndarray:
    out = np.array(a, dtype=np.float64, copy=True)
    out.flags.writeable = False
    return out


def _model_copy(m: RegressorModel) -> RegressorModel:
    """``m`` with fresh read-only copies of every array (nothing shared with ``m``)."""
    layers = tuple((_read_only_copy(W), _read_only_copy(b)) for W, b in m.layers)
    return dataclasses.replace(
        m,
        layers=layers,
        x_mean=_read_only_copy(m.x_mean),
        x_std=_read_only_copy(m.x_std),
        y_mean=_read_only_copy(m.y_mean),
        y_std=_read_only_copy(m.y_std),
    )


@functools.lru_cache(maxsize=16)
def _load_model_cached(path: str, sha256: str) -> RegressorModel:
    import torch

    data = Path(path).read_bytes()
    if hashlib.sha256(data).hexdigest() != sha256:
        raise ValueError(f"model file {path} changed since the config was loaded")
    with open(path, "rb") as fh:
        payload = torch.load(fh, map_location="cpu", weights_only=True)
    return _model_copy(to_model(payload))


def load_model(path: str, sha256: str) -> RegressorModel:
    """The model at ``path`` (read and checked once per path and hash; refuses a file that
    changed).

    Every call returns its own read-only copies of the weights and standardisation arrays, so
    no caller can change the model another caller (or a later call) gets, even by setting an
    array writeable again. :func:`load_model.cache_clear` empties the cache.
    """
    return _model_copy(_load_model_cached(path, sha256))


load_model.cache_clear = _load_model_cached.cache_clear  # type: ignore[attr-defined]


def model_sensing(model: RegressorModel, path: str) -> Sensing:
    """The sensing contract a regressor model was trained on: that of its recorded task
    (``ValueError`` when the task is not a protocol-2 task)."""
    from contirob_gym.tasks import TASKS

    if model.task not in TASKS:
        raise ValueError(
            f"model {path} records task {model.task!r}, which is not a protocol-2 task: its "
            f"sensing is unknown; valid tasks: {sorted(TASKS)}"
        )
    return TASKS[model.task].sensing
