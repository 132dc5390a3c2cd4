"""Shared test fixtures: locations of the real light fields, a seeded rng, and the torch device and
dtype a test runs on. Scene builders (rig poses, K, Gaussians, poses, light fields) are in
lift_nb/testing.py."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
import torch

REPO = Path(__file__).resolve().parents[1]
# ../shared/data/real beside the checkout (present in CI and on the project's machines);
# LIFT_REAL_DATA overrides it.
REAL_DATA = Path(os.environ.get("LIFT_REAL_DATA", REPO.parent / "shared" / "data" / "real"))


def real_path(*parts: str) -> Path:
    """Path inside the real-data folder, or skip the test with a reason when it is absent."""
    p = REAL_DATA.joinpath(*parts)
    if not p.exists():
        pytest.skip(f"real light-field data not found at {p} (set LIFT_REAL_DATA)")
    return p


@pytest.fixture
def cotton_path() -> Path:
    return real_path("hci_4d_lf_benchmark", "cotton")


@pytest.fixture
def backgammon_path() -> Path:
    return real_path("hci_4d_lf_benchmark", "backgammon")


@pytest.fixture
def lytro_path() -> Path:
    return real_path("epinet_lytro", "2067")


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(0)


# "cuda" joins only where a CUDA device is visible, so CPU machines run exactly the "cpu" cases.
DEVICES = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])


@pytest.fixture(params=DEVICES)
def device(request) -> torch.device:
    """The torch device of the test: "cpu", and "cuda" too when available."""
    return torch.device(request.param)


@pytest.fixture(params=[torch.float32, torch.float64], ids=["float32", "float64"])
def dtype(request) -> torch.dtype:
    """The floating-point dtype of the test: float32 and float64."""
    return request.param
