"""Shared fixtures. The Anny model is built once per test session (its first build on a fresh
machine takes about a minute; later loads take well under a second)."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest
import torch

SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


@pytest.fixture(scope="session")
def anny_body():
    from goalgrasp.body.anny_body import AnnyBody

    return AnnyBody()


@pytest.fixture(scope="session")
def anny_body64():
    from goalgrasp.body.anny_body import AnnyBody

    return AnnyBody(dtype=torch.float64)


@pytest.fixture(scope="session")
def gso_dir() -> Path:
    path = SHARED_DATA / "objects" / "gso"
    if not path.is_dir():
        pytest.skip(f"shared data not found at {path} (lay ../shared beside the checkout)")
    return path


@pytest.fixture(scope="session")
def cmu_dir() -> Path:
    path = SHARED_DATA / "mocap" / "cmu"
    if not path.is_dir():
        pytest.skip(f"shared data not found at {path} (lay ../shared beside the checkout)")
    return path


def assert_close(actual: torch.Tensor, expected: torch.Tensor, atol: float, what: str = ""):
    """Assert closeness, reporting the largest difference and where it is."""
    diff = (actual - expected).abs()
    worst = float(diff.max())
    if worst > atol:
        where = tuple(int(i) for i in torch.nonzero(diff == diff.max())[0])
        raise AssertionError(f"{what} differs by {worst:.3g} (> {atol:g}) at index {where}")


@pytest.fixture(scope="module")
def one_thread():
    """One torch thread for a module (``pytestmark = pytest.mark.usefixtures("one_thread")``):
    on a shared machine threads only contend."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def find_chromium() -> str | None:
    """The Chromium the browser tests drive: $GOALGRASP_CHROMIUM or one on the PATH."""
    for name in (os.environ.get("GOALGRASP_CHROMIUM"), "chromium", "chromium-browser",
                 "google-chrome"):
        if name and shutil.which(name):
            return shutil.which(name)
    return None
