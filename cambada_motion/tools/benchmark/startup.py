"""How long the three nodes take to come up on the simulated clock (``benchmark --startup K``).

Each sample is one graph in a process of its own (Fast DDS reads its profile file once per
process): the three node processes are spawned, a lockstep probe is made, and the time
until the clock driver is ready (every node answered, every publisher matched, nothing
busy) is taken, then the graph is stopped. Samples alternate between the package's
discovery profile (:data:`cambada_motion.dds_env.PROFILE`) and Fast DDS's defaults (a
profile file that sets nothing).
"""
from __future__ import annotations

import multiprocessing
import os
import statistics
import tempfile
import time

from ... import dds_env

#: A profile file that changes nothing (a participant profile that is not the default).
EMPTY_PROFILE = ('<?xml version="1.0" encoding="UTF-8" ?>\n<profiles xmlns='
                 '"http://www.eprosima.com/XMLSchemas/fastRTPS_Profile">\n'
                 '  <participant profile_name="unused"><rtps/></participant>\n</profiles>\n')


def _sample(domain: int, log_dir: str, queue) -> None:
    """One graph's start, in this (child) process; puts (seconds to ready, stop seconds)."""
    from ..harness.clock import LockstepDriver
    from ..experiment.run import LOCKSTEP_OVERRIDES
    from ..harness.launcher import NODES, RobotGraph
    from ..harness.probe import Probe
    t0 = time.monotonic()
    graph = RobotGraph(log_dir, domain_id=domain,
                       overrides={n: dict(LOCKSTEP_OVERRIDES) for n in NODES}).start()
    probe = Probe('startup', domain_id=domain, lockstep=True, topics=())
    try:
        LockstepDriver(probe.node, [f'/{n}' for n in NODES]).start()
        ready = time.monotonic() - t0
    finally:
        probe.close()
        t1 = time.monotonic()
        graph.stop(together=True)
    queue.put((ready, time.monotonic() - t1))


def measure(samples: int, domain: int = 60) -> dict:
    """``samples`` starts with the package's profile and as many with Fast DDS's defaults."""
    base = tempfile.mkdtemp(prefix='startup_')
    empty = os.path.join(base, 'empty_profile.xml')
    with open(empty, 'w') as f:
        f.write(EMPTY_PROFILE)
    ctx = multiprocessing.get_context('spawn')
    res: dict[str, list] = {'profile': [], 'defaults': []}
    saved = {k: os.environ.get(k) for k in dds_env.PROFILE_VARIABLES}
    try:
        for i in range(samples):
            for kind in res:
                for k in dds_env.PROFILE_VARIABLES:
                    os.environ.pop(k, None)
                if kind == 'defaults':
                    os.environ[dds_env.PROFILE_VARIABLES[0]] = empty
                dds_env.apply()
                q = ctx.Queue()
                p = ctx.Process(target=_sample, args=(domain + len(res[kind]) * 2
                                                      + (kind == 'defaults'),
                                                      os.path.join(base, f'{kind}_{i}'), q))
                p.start()
                res[kind].append(q.get(timeout=120))
                p.join()
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    return {kind: {'ready_s': [r for r, _ in rows], 'stop_s': [s for _, s in rows],
                   'median_ready_s': statistics.median(r for r, _ in rows),
                   'median_stop_s': statistics.median(s for _, s in rows)}
            for kind, rows in res.items()} | {'logs': base, 'samples': samples}


def report(res: dict) -> str:
    lines = ['| Fast DDS discovery | start to ready, median (s) | each (s) | stop, median (s) |',
             '|---|---|---|---|']
    for kind, label in (('profile', "the package's profile (`fastdds_discovery.xml`)"),
                        ('defaults', "Fast DDS's defaults")):
        r = res[kind]
        lines.append(f"| {label} | {r['median_ready_s']:.2f} | "
                     f"{', '.join(f'{v:.2f}' for v in r['ready_s'])} | {r['median_stop_s']:.2f} |")
    lines += ['', f"{res['samples']} starts of each, alternating: the three node processes "
              "spawned, a lockstep probe made, and the clock driver ready (every node "
              "answered, every publisher matched, the optimiser warmed up)."]
    return '\n'.join(lines)
