"""Torch intra-op threads for the splat stage's small tensors."""

from __future__ import annotations

from contextlib import contextmanager

import torch


@contextmanager
def torch_threads(n: int | None):
    """Run the block with `n` torch intra-op threads (None: leave the setting alone), then restore.

    The splat stage's tensors are small (thousands of Gaussians, tens of views): on the shared
    2-core machines, torch's thread pool made steps 8-15× slower under load, and one thread loses
    little when the machine is idle.
    """
    before = torch.get_num_threads()
    if n is not None and n != before:
        torch.set_num_threads(n)
    try:
        yield
    finally:
        if torch.get_num_threads() != before:
            torch.set_num_threads(before)
