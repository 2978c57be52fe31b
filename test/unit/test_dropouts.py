"""The simulated camera's dropouts: seeded, within their durations, at their rate."""
import pytest

from cambada_motion.core.dropouts import DropoutConfig, DropoutSchedule


def frames(cfg, seconds=200.0, rate=25.0, t0=10.0):
    s = DropoutSchedule(cfg, t0)
    return s, [s.lost(t0 + k / rate) for k in range(int(seconds * rate))]


def test_no_rate_loses_nothing():
    s, lost = frames(DropoutConfig(rate=0.0))
    assert not any(lost) and s.count == 0


def test_dropouts_last_their_durations_and_come_at_their_rate():
    cfg = DropoutConfig(rate=0.5, min_duration=0.1, max_duration=0.4, seed=3)
    s, lost = frames(cfg)
    runs, n = [], 0
    for x in lost + [False]:
        if x:
            n += 1
        elif n:
            runs.append(n)
            n = 0
    # two dropouts closer than a frame apart lose one run of frames
    merged = s.count - len(runs)
    assert 0 <= merged <= 3
    # at 25 fps a dropout of 0.1-0.4 s loses 2-10 frames
    assert all(r >= 2 for r in runs) and sum(r > 10 for r in runs) <= merged, runs
    # 0.5 per second over 200 s, each followed by its own length: about 88 (Poisson)
    assert 60 <= len(runs) <= 120


def test_the_schedule_is_the_seed():
    cfg = DropoutConfig(rate=1.0, seed=7)
    assert frames(cfg)[1] == frames(cfg)[1]
    assert frames(cfg)[1] != frames(DropoutConfig(rate=1.0, seed=8))[1]


def test_min_above_max_is_refused():
    with pytest.raises(ValueError):
        DropoutSchedule(DropoutConfig(rate=1.0, min_duration=0.5, max_duration=0.1), 0.0)
