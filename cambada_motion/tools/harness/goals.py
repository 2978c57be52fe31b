"""Random goals for the tools' ordinary driving (the lag and adaptation experiments, the
robustness warm-up)."""
from __future__ import annotations

import math
import random


def random_goal(rng: random.Random, x: float, y: float, centre=(0.0, 0.0),
                half: float = 3.0) -> tuple[float, float, float]:
    """A goal 1-3 m from (x, y), at most ``half`` m from ``centre`` on each axis (the
    last draw after 50 tries), with a random heading."""
    for _ in range(50):
        r, a = rng.uniform(1.0, 3.0), rng.uniform(-math.pi, math.pi)
        g = (x + r * math.cos(a), y + r * math.sin(a), rng.uniform(-math.pi, math.pi))
        if abs(g[0] - centre[0]) <= half and abs(g[1] - centre[1]) <= half:
            break
    return g
