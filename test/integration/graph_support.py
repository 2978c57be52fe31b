"""What the node tests share: starting the installed executables as a graph (on the wall
or the simulated clock), a probe on it, and the waits and readings the tests use."""
import math
import os
import time


import msg_defs
from msg_defs.conversions import quaternion_to_yaw
from cambada_motion.tools.harness.launcher import NODES, RobotGraph
from cambada_motion.tools.harness.probe import Probe


STARTUP = 20.0     # s: generous, 2 cores may be busy


def pose_of(odom):
    p = odom.pose.pose
    return p.position.x, p.position.y, quaternion_to_yaw(p.orientation)


def yaw_error(a, b):
    return abs((a - b + math.pi) % (2 * math.pi) - math.pi)


def start(graphs, tmp_path, domain_id, namespace='', **overrides):
    g = RobotGraph(str(tmp_path / 'logs'), namespace=namespace, domain_id=domain_id,
                   overrides=overrides, nodes=tuple(n for n in NODES if n in overrides
                                                    or not overrides.get('only'))).start()
    graphs.append(g)
    return g


#: The nodes' parameters on the simulated clock (docs/simulated-time.md).


#: The nodes' parameters on the simulated clock (docs/simulated-time.md).
SIM = {'use_sim_time': True, 'lockstep': True}


def start_sim(graphs, tmp_path, domain_id, namespace='', only=False, **overrides):
    """:func:`start` on the simulated clock: every node of the graph in lockstep."""
    nodes = [n for n in NODES if n in overrides or not only]
    return start(graphs, tmp_path, domain_id, namespace, only=only,
                 **{n: {**overrides.get(n, {}), **SIM} for n in nodes})


def sim_probe(*args, graphs=(), children=(), **kwargs):
    """A lockstep Probe (``args``/``kwargs`` as Probe's) with a clock driver for the nodes
    of ``graphs`` attached and started: from then on its waits run simulated time, and a
    timeout is a bound in simulated seconds, the same on every run. ``children``: the
    Probe keywords of further probes sharing its participant, returned after it."""
    from cambada_motion.tools.harness.clock import LockstepDriver
    probe = Probe(*args, lockstep=True, autostart=False, **kwargs)
    kids = [Probe(parent=probe, lockstep=True, **kw) for kw in children]
    probe.start()
    driver = LockstepDriver(probe.node, [f'{g.namespace}/{n}' for g in graphs for n in g.nodes],
                            observers=[k.node for k in kids])
    driver.start()
    for p in (probe, *kids):
        p.driver = driver
    return (probe, *kids) if kids else probe


def ready(probe, timeout=STARTUP):
    assert probe.wait_for(lambda: probe.goal_subscribed() and probe.last(msg_defs.ODOM) is not None
                          and probe.last(msg_defs.GROUND_TRUTH) is not None
                          and probe.last(msg_defs.CMD_VEL_EXECUTED) is not None, timeout)


def _call(probe, future, timeout=5.0):
    assert probe.wait_for(future.done, timeout)
    return future.result()


def _services_ready(probe, client, timeout=STARTUP) -> bool:
    """The node's parameter services answer: found, then a harmless call answered. Found
    is not enough: the first request once got no reply at all (a fresh-clone CI run
    here; presumably sent before the server's reply writer had matched this client's
    reader), so ask again, a second at a time."""
    end = time.monotonic() + timeout
    if not client.wait_for_services(timeout_sec=timeout):
        return False
    while time.monotonic() < end:
        if probe.wait_for(client.get_parameters(['use_sim_time']).done, 1.0):
            return True
    return False


def _children(pid: int) -> list[int]:
    """The processes whose parent is ``pid`` (from /proc)."""
    out = []
    for d in os.listdir('/proc'):
        if d.isdigit():
            try:
                with open(f'/proc/{d}/stat') as f:
                    stat = f.read()
            except OSError:
                continue
            if int(stat.rsplit(')', 1)[1].split()[1]) == pid:
                out.append(int(d))
    return out


def _idle_worker(agent: int) -> int | None:
    """The agent's spawned worker whose every thread runs SCHED_IDLE, or None."""
    for c in _children(agent):
        try:
            with open(f'/proc/{c}/cmdline') as f:
                cmd = f.read()
            tids = [int(t) for t in os.listdir(f'/proc/{c}/task')]
            idle = all(os.sched_getscheduler(t) == os.SCHED_IDLE for t in tids)
        except OSError:
            continue
        if 'spawn_main' in cmd and idle:
            return c
    return None


def _thread_policies(pid: int) -> dict:
    """{thread name: {(policy, priority), ...}} of a process (from /proc)."""
    out: dict = {}
    for t in os.listdir(f'/proc/{pid}/task'):
        try:
            with open(f'/proc/{pid}/task/{t}/comm') as f:
                name = f.read().strip()
            p = (os.sched_getscheduler(int(t)), os.sched_getparam(int(t)).sched_priority)
        except OSError:
            continue
        kind = 'dds' if name.startswith('dds.') else 'main' if int(t) == pid else 'own'
        out.setdefault(kind, set()).add(p)
    return out
