"""Early stopping of the refinements' optimisation loops on convergence.

The loops are Adam steps on a loss that stops falling long before their iteration caps. Every
``window`` iterations :class:`Convergence` compares the mean loss of the last window with the
previous window's and says stop when it fell by less than ``tolerance`` of it: the window
mean smooths Adam's step-to-step noise. A window whose mean rose is not convergence but an
overshoot, and the loop goes on (the MNet refinement stopped in one, with an arm that the
support term had thrown clear of a table and the path term not yet brought back: the arm then
swept back in one frame, 27 m/s). The losses are summed on their device and read
once per window, so a GPU loop syncs with the host only every ``window`` steps. The caller's
iteration cap still holds; ``tolerance`` 0 never stops early.
"""

from __future__ import annotations

import torch

__all__ = ["Convergence"]


class Convergence:
    """Windowed relative-decrease test (module docstring).

    Args:
        window: iterations per window (>= 1).
        tolerance: smallest relative decrease of the window mean that goes on (0: never stop).
        min_iterations: never stop before this many iterations.
    """

    def __init__(self, window: int = 10, tolerance: float = 0.0, min_iterations: int = 0
                 ) -> None:
        if window < 1:
            raise ValueError(f"window must be at least 1, got {window}; pass 10, say.")
        if tolerance < 0:
            raise ValueError(f"tolerance must be >= 0, got {tolerance}; pass 0 to turn it off.")
        self.window, self.tolerance, self.min_iterations = window, tolerance, min_iterations
        self.iterations = 0
        self._sum: torch.Tensor | None = None
        self._previous: float | None = None

    def update(self, loss: torch.Tensor) -> bool:
        """Record one iteration's scalar loss; True when the loop should stop now."""
        value = loss.detach()
        self._sum = value if self._sum is None else self._sum + value
        self.iterations += 1
        if self.tolerance <= 0 or self.iterations % self.window:
            return False
        mean = float(self._sum) / self.window
        self._sum = None
        previous, self._previous = self._previous, mean
        if previous is None or self.iterations < self.min_iterations:
            return False
        return 0.0 <= previous - mean <= self.tolerance * abs(previous)
