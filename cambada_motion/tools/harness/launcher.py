"""Start the suite's executables as separate processes, as ``ros2 run`` would.

``launch/cambada_motion.launch.py`` is the same for a full ROS 2 install; this module is
for machines with PyPI's ROS 2 (no ``ros2`` CLI, no launch), for the node tests and the
experiment runner. Every process gets ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``: DDS
stays on this machine.
"""
from __future__ import annotations

import os
import signal
import subprocess
import time
from dataclasses import dataclass, field
from typing import Mapping

from ... import dds_env
from ...process import PARENT_ENV

NODES = ('agent', 'hwcomm', 'fake_odometry')


def executable(name: str) -> str:
    """``<prefix>/lib/cambada_motion/<name>`` from the ament index."""
    from ament_index_python.packages import get_package_prefix
    path = os.path.join(get_package_prefix('cambada_motion'), 'lib', 'cambada_motion', name)
    if not os.access(path, os.X_OK):
        raise FileNotFoundError(f'{path} is not an executable: is the colcon install sourced?')
    return path


def params_file() -> str:
    """The installed config (the robot description and the nodes' parameters)."""
    from ...share import config_file
    return config_file()


def node_values(node: str, path: str | None = None) -> dict:
    """The parameters ``node`` gets from the params file ``path`` (default: the installed
    config): its ``/**`` section (the robot description), then its ``/**/node`` section."""
    from ...params_file import node_values as read_node_values
    return read_node_values(node, path or params_file())


def robot(path: str | None = None):
    """The robot description of the params file ``path`` (default: the installed config)."""
    from ...core.robot import RobotDescription
    return RobotDescription.from_yaml(path or params_file())



def ros_env(domain_id: int | None = None) -> dict:
    env = dds_env.apply(dict(os.environ))
    if domain_id is not None:
        env['ROS_DOMAIN_ID'] = str(domain_id)
    env['PYTHONUNBUFFERED'] = '1'
    return env


def parse_literal(text: str):
    """A command-line value as int, float, bool or str (``--set name=value``)."""
    for conv in (int, float):
        try:
            return conv(text)
        except ValueError:
            pass
    return {'true': True, 'false': False}.get(text.lower(), text)


def _ros_value(v) -> str:
    """A YAML literal for a parameter value."""
    if isinstance(v, bool):
        return 'true' if v else 'false'
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, (list, tuple)):
        return '[' + ', '.join(_ros_value(x) for x in v) + ']'
    if isinstance(v, str):
        return '"' + v.replace('"', '\\"') + '"'
    return str(v)


@dataclass
class NodeProcess:
    name: str
    proc: subprocess.Popen
    log_path: str

    def log(self) -> str:
        with open(self.log_path, errors='replace') as f:
            return f.read()


@dataclass
class RobotGraph:
    """agent + hwcomm + fake_odometry of one robot, in namespace ``namespace``."""

    log_dir: str
    namespace: str = ''
    domain_id: int | None = None
    overrides: Mapping[str, Mapping[str, object]] = field(default_factory=dict)
    nodes: tuple[str, ...] = NODES
    remaps: Mapping[str, tuple[str, ...]] = field(default_factory=dict)   # node -> 'a:=b', ...
    params: str | None = None
    processes: list[NodeProcess] = field(default_factory=list)

    def command(self, node: str) -> list[str]:
        """The node's command line; overrides go in a second params file.

        A ``-p name:=value`` is a ``/**`` override, and rclpy applies a params file's
        node-specific section (``/**/agent``) after it, so ``-p`` would lose to the
        config file. A later ``--params-file`` with the same section wins.
        """
        cmd = [executable(node), '--ros-args', '--params-file', self.params or params_file()]
        values = self.overrides.get(node, {})
        if values:
            path = os.path.join(self.log_dir, f'{self._tag}_{node}_overrides.yaml')
            with open(path, 'w') as f:
                f.write(f'/**/{node}:\n  ros__parameters:\n')
                for k, v in values.items():
                    f.write(f'    {k}: {_ros_value(v)}\n')
            cmd += ['--params-file', path]
        if self.namespace:
            cmd += ['-r', f'__ns:={self.namespace}']
        for rule in self.remaps.get(node, ()):
            cmd += ['-r', rule]
        return cmd

    @property
    def _tag(self) -> str:
        return self.namespace.strip('/').replace('/', '_') or 'root'

    def start(self) -> 'RobotGraph':
        os.makedirs(self.log_dir, exist_ok=True)
        for node in self.nodes:
            self.processes.append(self._spawn(node))
        return self

    def _spawn(self, node: str) -> NodeProcess:
        n = sum(1 for p in self.processes if p.name == node)
        path = os.path.join(self.log_dir, f'{self._tag}_{node}{f"_{n}" if n else ""}.log')
        with open(path, 'w') as out:
            env = dict(ros_env(self.domain_id), **{PARENT_ENV: str(os.getpid())})
            proc = subprocess.Popen(self.command(node), env=env, stdout=out,   # the node dies
                                    stderr=subprocess.STDOUT, start_new_session=True)  # with us
        return NodeProcess(node, proc, path)

    def process(self, node: str) -> NodeProcess:
        """The newest process of ``node``."""
        return [p for p in self.processes if p.name == node][-1]

    def kill(self, node: str, sig: int = signal.SIGKILL) -> int:
        """Kills a node (a crash, by default) and returns its exit code."""
        p = self.process(node)
        p.proc.send_signal(sig)
        return p.proc.wait(10.0)

    def restart(self, node: str) -> NodeProcess:
        """Starts ``node`` again (after :meth:`kill`)."""
        p = self._spawn(node)
        self.processes.append(p)
        return p

    def signal_all(self, sig: int = signal.SIGINT) -> None:
        """Sends ``sig`` to every running node at once."""
        for p in self.processes:
            if p.proc.poll() is None:
                p.proc.send_signal(sig)

    def alive(self) -> bool:
        """Every node running (its newest process: a killed one may have been restarted)."""
        return all(self.process(n).proc.poll() is None for n in {p.name for p in self.processes})

    def stop(self, sig: int = signal.SIGINT, timeout: float = 10.0,
             together: bool = False) -> dict[str, int]:
        """Signals the nodes one after the other (agent first, so the commands stop
        before hwcomm sends motors-off) and returns their exit codes (of the newest
        process of each node), killing a node that has not exited within ``timeout`` s.
        ``together``: all at once (a simulated robot whose clock has stopped: no command
        can move it any more)."""
        if together:
            self.signal_all(sig)
            return self.wait(timeout)
        codes = {}
        for p in self.processes:
            if p.proc.poll() is None:
                p.proc.send_signal(sig)
            codes[p.name] = self._wait(p, timeout)
        return codes

    def wait(self, timeout: float = 10.0) -> dict[str, int]:
        """The exit codes of nodes already signalled (:meth:`signal_all`), each killed if
        it has not exited within ``timeout`` s."""
        return {p.name: self._wait(p, timeout) for p in self.processes}

    @staticmethod
    def _wait(p: NodeProcess, timeout: float) -> int:
        try:
            return p.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            p.proc.send_signal(signal.SIGUSR1)     # stacks into its log, then kill
            time.sleep(0.5)
            p.proc.kill()
            return p.proc.wait()
