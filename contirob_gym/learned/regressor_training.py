"""Training the regressor in torch: full-batch Adam with early stopping on ``val``.

The regressor maps :func:`~contirob_gym.learned.features.shape_features` (standardised) to the
``train`` shapes' reference-optimum coefficients (standardised); it is fitted on the ``train``
split, and the weights of the epoch with the lowest ``val`` loss are kept (never ``test``).
Deterministic for a seed on CPU: the initial weights come from a seeded ``torch.Generator`` (the
global torch RNG is never used), with deterministic algorithms on a fixed thread count
(:func:`~contirob_gym.learned.torch_state.deterministic_torch`).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from contirob_gym.learned.features import FEATURE_DIM, task_of, training_pairs
from contirob_gym.learned.regressor import MODEL_FORMAT
from contirob_gym.learned.torch_state import deterministic_torch

if TYPE_CHECKING:
    import torch


@dataclass(frozen=True)
class RegressorTrainSettings:
    """Training settings of the regressor (``train`` of its method config).

    Attributes
    ----------
    seeds : list of int
        Training seed of each model (``seeds[i]`` trains ``models[i]``).
    hidden : list of int
        Widths of the hidden layers (ReLU).
    epochs : int
        Maximum full-batch Adam epochs.
    lr : float
        Adam learning rate.
    weight_decay : float
        Adam's L2 weight decay.
    patience : int
        Stop when the ``val`` loss has not improved for this many epochs (the best epoch's
        weights are kept).
    torch_threads : int
        Torch intra-op threads while training (fixed, for reproducible sums).
    """

    seeds: list[int] = field(default_factory=lambda: [0, 1, 2])
    hidden: list[int] = field(default_factory=lambda: [128, 128])
    epochs: int = 300
    lr: float = 1e-2
    weight_decay: float = 0.0
    patience: int = 50
    torch_threads: int = 1

    def __post_init__(self) -> None:
        if not self.seeds or len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"seeds must be distinct and non-empty, got {self.seeds}")
        if not self.hidden or min(self.hidden) < 1:
            raise ValueError(f"hidden widths must be >= 1, got {self.hidden}")
        for name in ("epochs", "patience", "torch_threads"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if not self.lr > 0 or self.weight_decay < 0:
            raise ValueError(f"lr must be > 0 and weight_decay >= 0, got {self.lr}, "
                             f"{self.weight_decay}")  # fmt: skip


def mlp(n_in: int, hidden: list[int], n_out: int, generator: torch.Generator) -> torch.nn.Module:
    """``Sequential(Linear, ReLU, ..., Linear)`` in float32, initialised like ``nn.Linear`` but
    from ``generator`` (the global torch RNG is never used)."""
    import math

    import torch
    from torch import nn

    widths = [n_in, *hidden, n_out]
    mods: list[nn.Module] = []
    for i, (a, b) in enumerate(itertools.pairwise(widths)):
        lin = nn.Linear(a, b)
        with torch.no_grad():
            nn.init.kaiming_uniform_(lin.weight, a=math.sqrt(5), generator=generator)
            nn.init.uniform_(lin.bias, -1 / math.sqrt(a), 1 / math.sqrt(a), generator=generator)
        mods.append(lin)
        if i < len(widths) - 2:
            mods.append(nn.ReLU())

    class MLP(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.net = nn.Sequential(*mods)

        def forward(self, x: torch.Tensor) -> torch.Tensor:
            return self.net(x)

    return MLP()


def fit(task_name: str, seed: int, t: RegressorTrainSettings) -> tuple[dict, dict]:
    """Train one regressor on ``task_name``'s ``train`` split, early stopping on ``val``.

    Full-batch Adam on the MSE of the standardised outputs; the weights of the epoch with the
    lowest ``val`` loss are kept. Deterministic for a seed on CPU (seeded torch generator,
    deterministic algorithms, ``t.torch_threads`` threads).

    Parameters
    ----------
    task_name : str
        Protocol-2 task.
    seed : int
        Training seed (initial weights).
    t : RegressorTrainSettings
        Size and optimiser settings (``t.seeds`` is not used here).

    Returns
    -------
    payload : dict
        What :func:`torch.save` writes (weights, standardisation, task facts).
    info : dict
        ``epochs``, ``best_epoch``, ``train_loss``, ``val_loss`` (standardised MSE at the best
        epoch), ``n_train``, ``n_val``.
    """
    import torch

    task = task_of(task_name)
    Xtr, Ytr = training_pairs(task_name, "train")
    Xva, Yva = training_pairs(task_name, "val")
    x_mean, x_std = Xtr.mean(axis=0), np.maximum(Xtr.std(axis=0), 1e-8)
    y_mean, y_std = Ytr.mean(axis=0), np.maximum(Ytr.std(axis=0), 1e-8)

    def tensor(a: np.ndarray) -> torch.Tensor:
        return torch.as_tensor(np.asarray(a, dtype=np.float32))

    xtr, ytr = tensor((Xtr - x_mean) / x_std), tensor((Ytr - y_mean) / y_std)
    xva, yva = tensor((Xva - x_mean) / x_std), tensor((Yva - y_mean) / y_std)
    with deterministic_torch(t.torch_threads):
        gen = torch.Generator().manual_seed(int(seed))
        net = mlp(FEATURE_DIM, list(t.hidden), Ytr.shape[1], gen)
        opt = torch.optim.Adam(net.parameters(), lr=t.lr, weight_decay=t.weight_decay)
        best = (np.inf, 0, np.inf, {k: v.clone() for k, v in net.state_dict().items()})
        epoch = 0
        for epoch in range(1, t.epochs + 1):
            opt.zero_grad()
            loss = torch.mean((net(xtr) - ytr) ** 2)
            loss.backward()
            opt.step()
            with torch.no_grad():
                val = float(torch.mean((net(xva) - yva) ** 2))
            if val < best[0]:
                with torch.no_grad():
                    train_loss = float(torch.mean((net(xtr) - ytr) ** 2))
                best = (val, epoch, train_loss, {k: v.clone() for k, v in net.state_dict().items()})
            elif epoch - best[1] >= t.patience:
                break
    val_loss, best_epoch, train_loss, state = best
    payload = {
        "format": MODEL_FORMAT, "task": task.name, "dataset": task.dataset, "robot": task.robot,
        "K": int(task.K), "length": float(task.targets("train").length),
        "hidden": [int(h) for h in t.hidden], "seed": int(seed), "state_dict": state,
        "x_mean": tensor(x_mean), "x_std": tensor(x_std),
        "y_mean": tensor(y_mean), "y_std": tensor(y_std),
    }  # fmt: skip
    info = {"epochs": epoch, "best_epoch": best_epoch, "train_loss": train_loss,
            "val_loss": val_loss, "n_train": len(Xtr), "n_val": len(Xva)}  # fmt: skip
    return payload, info
