"""What the machine does besides the benchmark: a process's CPU time and memory, the host's
steal time, and a probe of the moments when nothing of ours could run."""
from __future__ import annotations

import json
import os
import subprocess
import sys


def _proc_stats(pid: int) -> tuple[float, int]:
    """(CPU seconds used so far, RSS KiB)."""
    with open(f'/proc/{pid}/stat') as f:
        fields = f.read().rsplit(')', 1)[1].split()
    cpu = (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')
    rss = 0
    with open(f'/proc/{pid}/status') as f:
        for line in f:
            if line.startswith('VmRSS:'):
                rss = int(line.split()[1])
    return cpu, rss


#: A cyclictest-like probe, run as its own process under SCHED_FIFO 99 (above every node),
#: one per core, each pinned to its core: it sleeps 1 ms at a time and records each
#: wake-up more than 4 ms late, with its monotonic time. Such a wake-up means nothing on
#: that core could run then: the host of this virtual machine took it, or the kernel did
#: (one probe alone sees only the core it runs on). Prints JSON at the end.
_STALL_PROBE = '''
import json, os, sys, time
seconds, cpu = float(sys.argv[1]), int(sys.argv[2])
try:
    os.sched_setaffinity(0, {cpu})
except OSError:
    pass
try:
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(99))
    fifo = True
except OSError:
    fifo = False
stalls, end = [], time.monotonic() + seconds
t = time.monotonic()
while t < end:
    time.sleep(0.001)
    now = time.monotonic()
    if now - t > 0.005:
        stalls.append((t, now - t - 0.001))
    t = now
print(json.dumps({'fifo': fifo, 'stalls': stalls}))
'''


def _stall_probe(seconds: float) -> list[subprocess.Popen]:
    cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, 'sched_getaffinity') \
        else range(os.cpu_count() or 1)
    return [subprocess.Popen([sys.executable, '-c', _STALL_PROBE, str(seconds), str(c)],
                             stdout=subprocess.PIPE, text=True) for c in cpus]


def _stall_result(procs: list[subprocess.Popen]) -> dict:
    """The stalls of every core: count, longest (ms), their times."""
    res = [json.loads(p.communicate(timeout=30)[0]) for p in procs]
    stalls = sorted(st for r in res for st in r['stalls'])
    lat = [d for _, d in stalls]
    return {'fifo': all(r['fifo'] for r in res), 'stalls': len(lat), 'cores': len(res),
            'longest_ms': 1e3 * max(lat) if lat else 0.0,
            'times': [t for t, _ in stalls]}


def _steal() -> float:
    """CPU seconds this (virtual) machine's cores have lost to its host so far: time in
    which nothing here can run, whatever its priority."""
    with open('/proc/stat') as f:
        fields = f.readline().split()
    return int(fields[8]) / os.sysconf('SC_CLK_TCK') if len(fields) > 8 else 0.0
