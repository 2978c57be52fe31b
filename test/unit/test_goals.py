"""The tools' random goals (cambada_motion/tools/harness/goals.py)."""


def test_a_random_goal_is_one_to_three_metres_away_inside_the_arena():
    import math
    import random

    from cambada_motion.tools.harness.goals import random_goal
    rng = random.Random(0)
    for x, y in ((0.0, 0.0), (2.9, -2.9), (10.0, 10.0)):
        gx, gy, yaw = random_goal(rng, x, y, centre=(9.0, 9.0), half=3.0)
        assert 1.0 <= math.hypot(gx - x, gy - y) <= 3.0 and -math.pi <= yaw <= math.pi
        if (x, y) == (10.0, 10.0):          # reachable: inside 3 m of the centre
            assert abs(gx - 9.0) <= 3.0 and abs(gy - 9.0) <= 3.0
