"""Torch intra-op threads for the splat stage's small tensors."""

from __future__ import annotations

from contextlib import contextmanager

import torch


@contextmanager
def torch_threads(n: int | None):
    """Run the block with `n` torch intra-op threads (None: leave the setting alone), then restore.

    Args:
        n: threads (>= 1) for the block, or None.

    Why one thread by default: lift_nb/fitting/design.md#threads.
    """
    before = torch.get_num_threads()
    if n is not None and n != before:
        torch.set_num_threads(n)
    try:
        yield
    finally:
        if torch.get_num_threads() != before:
            torch.set_num_threads(before)
