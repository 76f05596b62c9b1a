"""Torch's process-wide settings, changed only for the length of a block.

Loading or evaluating a learned model changes no process-wide state. Torch's intra-op thread
count is set only while a model is trained or measured (:func:`torch_threads`), and deterministic
algorithms only while the regressor trains (:func:`deterministic_torch`); both are restored
afterwards, also when the block raises.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator


@contextlib.contextmanager
def torch_threads(n: int) -> Iterator[None]:
    """Run the block with ``torch.set_num_threads(n)``, restoring the previous count after it
    (also when it raises)."""
    import torch

    if isinstance(n, bool) or int(n) < 1:
        raise ValueError(f"torch threads must be a positive integer, got {n!r}")
    previous = torch.get_num_threads()
    torch.set_num_threads(int(n))
    try:
        yield
    finally:
        torch.set_num_threads(previous)


@contextlib.contextmanager
def deterministic_torch(threads: int) -> Iterator[None]:
    """Run the block with deterministic torch algorithms on ``threads`` intra-op threads,
    restoring both process-wide settings afterwards (also when it raises)."""
    import torch

    previous = torch.are_deterministic_algorithms_enabled()
    torch.use_deterministic_algorithms(True)
    try:
        with torch_threads(threads):
            yield
    finally:
        torch.use_deterministic_algorithms(previous)
