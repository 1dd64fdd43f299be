"""Convergence stops a loop whose loss has flattened and never one that still falls."""

import pytest
import torch

from goalgrasp.refine.convergence import Convergence


def _stopped_at(losses, **kwargs):
    stop = Convergence(**kwargs)
    for i, value in enumerate(losses):
        if stop.update(torch.tensor(value)):
            return i + 1
    return None


def test_stops_once_the_window_mean_stops_falling():
    losses = [100.0 * 0.8 ** i for i in range(30)] + [0.1] * 70
    assert _stopped_at(losses, window=10, tolerance=0.01) == 50


def test_a_window_that_rises_is_an_overshoot_and_the_loop_goes_on():
    losses = [1.0] * 10 + [3.0] * 10 + [1.0 * 0.9 ** i for i in range(40)] + [0.015] * 40
    assert _stopped_at(losses, window=10, tolerance=0.01) == 80


def test_a_steadily_falling_loss_runs_to_the_end():
    losses = [0.97 ** i for i in range(200)]
    assert _stopped_at(losses, window=10, tolerance=0.01) is None


def test_tolerance_zero_never_stops_and_min_iterations_holds():
    flat = [1.0] * 100
    assert _stopped_at(flat, window=10, tolerance=0.0) is None
    assert _stopped_at(flat, window=10, tolerance=0.01, min_iterations=60) == 60


def test_bad_settings_are_refused():
    with pytest.raises(ValueError, match="window"):
        Convergence(window=0)
    with pytest.raises(ValueError, match="tolerance"):
        Convergence(tolerance=-1.0)
