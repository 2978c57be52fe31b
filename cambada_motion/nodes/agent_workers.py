"""The agent's two worker processes: the plan optimiser (time_optimal's plans refined by
direct optimal control, :mod:`cambada_motion.core.optimal_plan`) and the delay estimator
(:mod:`cambada_motion.core.online_delay`). A control cycle never waits for either, not
even for the GIL. In lockstep their answers are taken at a fixed simulated time after the
request (docs/simulated-time.md)."""
from __future__ import annotations

import concurrent.futures
import multiprocessing
import os
import signal
import time

from ..core.optimal_plan import (SIMULATED_SOLVE_TIME, OptimizerConfig, Pending, PlanRefiner,
                                 solve_job, warm_up)
from ..core.online_delay import estimate_window, quick_verdict
from ..process import die_with_parent, run_in_background
from .params import robot_from


def _delay_worker_init(agent_pid: int, lockstep: bool) -> None:
    """The delay estimation worker runs only on CPU time the nodes leave (SCHED_IDLE: at
    nice 10, with several robots on one machine, it still delayed the agents), and dies
    with the agent: an agent killed with SIGKILL (a crash) would otherwise leave it behind
    for good. A terminal's Ctrl-C (SIGINT to the whole process group) is the agent's.
    In lockstep the clock waits for its estimate, so it runs at nice 10: under SCHED_IDLE
    several simulations at once left it no CPU for tens of seconds, and the clock stood."""
    from .. import fastpaths
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if fastpaths.enabled('scheduling') and not lockstep:
        run_in_background(10)
    else:
        os.nice(10)
    die_with_parent(signal.SIGKILL)
    if os.getppid() != agent_pid:       # the agent died before the prctl took
        os._exit(0)


#: The optimiser worker's nice value: below the nodes when they run on the normal
#: scheduler (they come first); above other normal work when they run under SCHED_FIFO
#: (they come first anyway, and an answer that comes after the plan's lead is lost; on a
#: busy machine other work at nice 0 holds a worker at nice 5 past it).
PLAN_WORKER_NICE = {'normal': 5, 'fifo': -5}


def _plan_worker_init(agent_pid: int, config, nice: int) -> None:
    """The optimiser's worker dies with the agent and takes its nice value
    (PLAN_WORKER_NICE; as the agent's where a raise is refused). A terminal's Ctrl-C is
    the agent's."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        os.setpriority(os.PRIO_PROCESS, 0, nice)
    except OSError:            # no CAP_SYS_NICE for a raise: as the agent
        pass
    die_with_parent(signal.SIGKILL)
    if os.getppid() != agent_pid:
        os._exit(0)


def _stop(pool: concurrent.futures.ProcessPoolExecutor) -> None:
    """Shuts ``pool`` down without waiting for the work under way (a warm-up solve, a
    window's estimate): its worker ends now. Otherwise the agent's exit waits for it (the
    executor's exit hook joins the worker) and outlasts its 3 s stop."""
    processes = list((getattr(pool, '_processes', None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in processes:
        try:
            proc.terminate()
        except (OSError, AttributeError, ValueError):   # gone already
            pass


def _pool(initializer, *initargs) -> concurrent.futures.ProcessPoolExecutor:
    # spawn, not fork: a forked copy of the agent would carry DDS's threads
    return concurrent.futures.ProcessPoolExecutor(
        1, mp_context=multiprocessing.get_context('spawn'), initializer=initializer,
        initargs=(os.getpid(), *initargs))


class PlanOptimizerWorker:
    """The optimiser's process, started (and warmed up) when a configuration needs it, so
    that the first goal does not wait; a new robot or limits start a new one."""

    def __init__(self, lockstep: bool, log, hold=lambda future: None):
        self.lockstep = lockstep
        #: its worker's nice value: the agent sets PLAN_WORKER_NICE['fifo'] when its
        #: control thread runs under SCHED_FIFO
        self.nice = PLAN_WORKER_NICE['normal']
        self._log = log          # a ThrottledLog
        self._hold = hold        # the lockstep clock waits for the warm-up
        self._pool = None
        self._config: OptimizerConfig | None = None
        self.ready = None        # a future: done once the worker has warmed up

    def for_controller(self, controller, values: dict, logger) -> PlanRefiner | None:
        """The refiner of ``controller``'s plans with the agent's parameter ``values``, or
        None (not time_optimal, plan_optimizer off, no casadi)."""
        if not controller.plans or values['plan_optimizer'] == 'off':
            return None
        import importlib.util
        if importlib.util.find_spec('casadi') is None:
            logger.error('plan_optimizer ipopt needs casadi (pip install casadi), not installed: '
                         'the plans are not refined')
            return None
        r = robot_from(values)
        return self.refiner(OptimizerConfig(controller.plan_limits, tuple(r.wheel_angles),
                                            r.robot_radius, r.wheel_radius,
                                            frame=r.limiter_frame,
                                            line_weight=values['plan_line_weight']),
                            values['plan_optimizer_lead'], values['control_period'],
                            values['plan_return_speed'])

    def refiner(self, config: OptimizerConfig, lead: float, cycle: float,
                return_speed: float = PlanRefiner.RETURN_SPEED) -> PlanRefiner:
        if self._pool is None or self._config != config:
            self.close()
            self._pool = _pool(_plan_worker_init, config, self.nice)
            # start the worker now: it builds the program and solves a long move before
            # the first goal needs it; done = ready, its result the longer solve's wall time
            self.ready = self._pool.submit(warm_up, config, lead)
            self._hold(self.ready)
            self._config = config
        pool = self._pool

        def submit(job, now):
            asked = time.monotonic()
            fut = pool.submit(solve_job, config, job)
            answered = []        # when the worker's answer came (its future's callback)
            fut.add_done_callback(lambda _: answered.append(time.monotonic()))

            def result():
                try:
                    return fut.result()
                except Exception as exc:           # the worker died, or IPOPT raised
                    self._log.error('plan_optimizer', f'plan optimizer: {exc!r}', 5.0)
                    return None
            if self.lockstep:    # a fixed simulated time after the request; the clock waits
                return Pending(lambda t: t >= now + SIMULATED_SOLVE_TIME, result,
                               lambda: SIMULATED_SOLVE_TIME)
            return Pending(lambda t: fut.done(), result,
                           lambda: answered[0] - asked if answered else time.monotonic() - asked)
        ready = self.ready

        def slowest() -> float:
            """The warm-up's solve time (wall clock; in lockstep answers come at a fixed
            simulated time)."""
            if self.lockstep or not ready.done() or ready.exception() is not None:
                return 0.0
            return float(ready.result())
        return PlanRefiner(submit, lead=lead, slowest=slowest, cycle=cycle,
                           plan_accel=config.limits.linear_accel, return_speed=return_speed)

    def values(self, refiner: PlanRefiner | None) -> dict:
        """Its diagnostics."""
        if refiner is None:
            return {'plan_optimizer': 'off'}
        state = 'starting' if not self.ready.done() else \
            'failed' if self.ready.exception() else 'ready'
        return {'plan_optimizer': 'ipopt', 'plan_optimizer_state': state,
                'optimizer_jobs': refiner.sent, 'optimizer_taken': refiner.taken,
                'optimizer_late': refiner.late, 'optimizer_failed': refiner.failed,
                'optimizer_warm_up_s': f'{refiner.warm_up_time():.3f}',
                'optimizer_slowest_s': f'{refiner.answer_time:.3f}',
                'optimizer_last_s': f'{refiner.last_answer_time:.3f}'}

    def close(self) -> None:
        if self._pool is not None:
            _stop(self._pool)
            self._pool = None


class DelayWorker:
    """The delay estimator's process: one window's estimate at a time, asked for and
    collected by :meth:`tick` once a second."""

    def __init__(self, lockstep: bool, log):
        self.lockstep = lockstep
        self._log = log
        self._pool = None
        self._job = None

    def start(self) -> None:
        """Starts the process now (the node's start, or the estimation turned on): its
        start (its imports, at normal priority before it can go to SCHED_IDLE) must not
        fall on a motion, where it took the CPU from the control processes."""
        if self._pool is None:
            self._pool = _pool(_delay_worker_init, self.lockstep)
            self._pool.submit(int)

    def tick(self, estimator) -> None:
        """Collects a finished estimate into ``estimator`` (an OnlineDelayEstimator; in
        lockstep the one asked for a tick ago), then asks for the next window's."""
        job = self._job
        if job is not None and (job.done() or self.lockstep):   # lockstep: a second on
            self._job = None
            try:
                estimator.update(job.result())
            except Exception as exc:     # a broken worker: say so, try a new one later
                self._log.error('delay_estimation', f'delay estimation failed: {exc}', 10.0)
                self._pool = None
        if self._job is None:
            snap = estimator.snapshot()
            verdict = None if snap is None else quick_verdict(snap)
            if verdict is not None:          # at rest or cruising: nothing to estimate
                estimator.update(verdict)
            elif snap is not None:
                self.start()
                self._job = self._pool.submit(estimate_window, snap)

    def close(self) -> None:
        if self._pool is not None:
            _stop(self._pool)
            self._pool = None
