"""Camera dropouts: the moments a simulated camera (or localisation) loses its frames.

A real pose source drops frames now and then (a vision hiccup, a busy computer). The
simulated one (fake_odometry) loses every frame inside intervals that begin at random
moments, a Poisson process of ``rate`` per second, and last a uniform random time in
``[min_duration, max_duration]``. The schedule is drawn from its own seeded generator, so
a run is repeatable and independent of the noise's draws.
"""
from __future__ import annotations

import random
from dataclasses import dataclass


@dataclass(frozen=True)
class DropoutConfig:
    rate: float = 0.0            # dropouts per second (0 = none)
    min_duration: float = 0.1    # s
    max_duration: float = 0.4    # s
    seed: int = 0


class DropoutSchedule:
    """``lost(t)``: whether a frame taken at ``t`` is lost. Ask with times that do not go
    back by more than one dropout (the schedule is drawn forward, once)."""

    def __init__(self, config: DropoutConfig, t0: float):
        if config.min_duration > config.max_duration:
            raise ValueError(f'dropout min_duration {config.min_duration} > max_duration '
                             f'{config.max_duration}')
        self.config = config
        self._rng = random.Random(f'dropouts-{config.seed}')
        self._start = self._end = t0
        self.count = 0           # dropouts that lost a frame so far
        self._counted: float | None = None
        self._draw()

    def _draw(self) -> None:
        """The next dropout after the current one's end."""
        c = self.config
        if c.rate <= 0.0:
            self._start = self._end = float('inf')
            return
        self._start = self._end + self._rng.expovariate(c.rate)
        self._end = self._start + self._rng.uniform(c.min_duration, c.max_duration)

    def lost(self, t: float) -> bool:
        while t >= self._end:
            self._draw()
        inside = self._start <= t < self._end
        if inside and self._counted != self._start:
            self._counted = self._start
            self.count += 1
        return inside
