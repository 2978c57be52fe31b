"""PNG figures of runs read from bags: paths over the ideal line (the paper's figures),
lateral deviation over time, velocity profiles against the limits."""
from __future__ import annotations

import math

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .bagio import RunData  # noqa: E402
from .metrics import line_deviation  # noqa: E402


def _window(run: RunData, rec: dict):
    t0 = run.goals[-1][0]
    end = t0 + (rec['time_to_goal_s'] if rec['time_to_goal_s'] is not None else 1e9) + 0.5
    tr = run.truth
    sel = (tr.t >= t0) & (tr.t <= end)
    return t0, sel


def path_axes(ax, run: RunData, rec: dict, label: str, predicted: bool = False,
              style: str = '--', arrows: bool = True):
    t0, sel = _window(run, rec)
    tr = run.truth
    x, y, yaw = tr['x'][sel], tr['y'][sel], tr['yaw'][sel]
    s, g = rec['start'], rec['goal']
    ax.plot([s[0], g[0]], [s[1], g[1]], 'k-', lw=1.0, label='ideal straight line')
    line, = ax.plot(x, y, style, lw=1.6, label=f'{label} (robot)')
    if predicted and len(run.predicted):
        ps = (run.predicted.t >= t0) & (run.predicted.t <= tr.t[sel][-1])
        ax.plot(run.predicted['x'][ps], run.predicted['y'][ps], '-', lw=0.9,
                color=line.get_color(), alpha=0.6, label=f'{label} (predicted)')
    if arrows and len(x):
        k = max(1, len(x) // 12)
        ax.quiver(x[::k], y[::k], np.cos(yaw[::k]), np.sin(yaw[::k]), color=line.get_color(),
                  scale=25, width=0.004, alpha=0.7)
    ax.plot(*s[:2], 'go', ms=5)
    ax.plot(*g[:2], 'r*', ms=9)
    ax.set_aspect('equal', adjustable='datalim')
    ax.set_xlabel('x (m)')
    ax.set_ylabel('y (m)')
    ax.grid(True, alpha=0.3)


def paths_figure(path: str, panels: list[tuple[str, list[tuple[RunData, dict, str]]]],
                 predicted: bool = False, cols: int = 1) -> None:
    rows = math.ceil(len(panels) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(6.0 * cols, 3.6 * rows), squeeze=False)
    for ax, (title, items) in zip(axes.flat, panels):
        for i, (run, rec, label) in enumerate(items):
            path_axes(ax, run, rec, label, predicted, arrows=len(items) <= 2)
        ax.set_title(title, fontsize=10)
        handles, labels = ax.get_legend_handles_labels()
        uniq = dict(zip(labels, handles))
        ax.legend(uniq.values(), uniq.keys(), fontsize=7, loc='best')
    for ax in list(axes.flat)[len(panels):]:
        ax.axis('off')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def deviation_figure(path: str, panels: list[tuple[str, list[tuple[RunData, dict, str]]]]) -> None:
    fig, axes = plt.subplots(len(panels), 1, figsize=(7.0, 2.4 * len(panels)), squeeze=False)
    for ax, (title, items) in zip(axes[:, 0], panels):
        for run, rec, label in items:
            t0, sel = _window(run, rec)
            tr = run.truth
            d = line_deviation(tr['x'][sel], tr['y'][sel], rec['start'], rec['goal'])
            ax.plot(tr.t[sel] - t0, d * 100.0, lw=1.2, label=label)
        ax.set_title(title, fontsize=10)
        ax.set_ylabel('deviation (cm)')
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    axes[-1, 0].set_xlabel('time since the goal (s)')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def velocity_figure(path: str, items: list[tuple[RunData, dict, str]], v_max: float,
                    a_max_of, w_max: float) -> None:
    """Speed, linear acceleration and angular speed of the executed commands vs the limits."""
    fig, axes = plt.subplots(3, 1, figsize=(7.0, 7.0), sharex=True)
    for run, rec, label in items:
        t0 = run.goals[-1][0]
        ex = run.executed
        end = t0 + (rec['time_to_goal_s'] or 10.0) + 0.5
        sel = (ex.t >= t0 - 0.1) & (ex.t <= end)
        t = ex.t[sel] - t0
        vx, vy, w = ex['vx'][sel], ex['vy'][sel], ex['w'][sel]
        speed = np.hypot(vx, vy)
        line, = axes[0].plot(t, speed, lw=1.2, label=label)
        # acceleration of the robot over the floor: world velocity from the true heading
        tr = run.truth
        yaw = np.interp(ex.t[sel], tr.t, np.unwrap(tr['yaw'])) if len(tr) else np.zeros_like(t)
        wx = np.cos(yaw) * vx - np.sin(yaw) * vy
        wy = np.sin(yaw) * vx + np.cos(yaw) * vy
        if len(t) > 2:
            acc = np.hypot(np.gradient(wx, ex.t[sel]), np.gradient(wy, ex.t[sel]))
            axes[1].plot(t, acc, lw=1.0, color=line.get_color(), label=label)
        axes[1].axhline(a_max_of(rec), color=line.get_color(), ls=':', lw=1.0)
        axes[2].plot(t, np.abs(w), lw=1.2, color=line.get_color(), label=label)
    axes[0].axhline(v_max, color='k', ls='--', lw=1.0, label='v_max')
    axes[2].axhline(w_max, color='k', ls='--', lw=1.0, label='w_max')
    axes[0].set_ylabel('|v| executed (m/s)')
    axes[1].set_ylabel('|a| over the floor (m/s²)')
    axes[2].set_ylabel('|ω| executed (rad/s)')
    axes[2].set_xlabel('time since the goal (s)')
    axes[1].set_title('dotted: a_max of the run', fontsize=8)
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def profiles_figure(path: str, moves: list[tuple[str, list[tuple[RunData, dict, str]], object]]
                    ) -> None:
    """Per move a row: speed and heading against time since the goal, one line per
    strategy, and the move's time optimum (``analysis.optimum.Optimum``) dashed."""
    fig, axes = plt.subplots(len(moves), 2, figsize=(10.0, 2.2 * len(moves)), squeeze=False)
    for (title, items, opt), (ax_v, ax_h) in zip(moves, axes):
        for run, rec, label in items:
            t0, sel = _window(run, rec)
            tr = run.truth
            t = tr.t[sel] - t0
            line, = ax_v.plot(t, np.hypot(tr['vx'][sel], tr['vy'][sel]), lw=1.3, label=label)
            ax_h.plot(t, np.degrees(np.unwrap(tr['yaw'][sel])), lw=1.3, color=line.get_color(),
                      label=label)
        if opt is not None:
            ax_v.plot(opt.t, opt.speed, 'k--', lw=1.1, label='optimum')
            ax_h.plot(opt.t, np.degrees(opt.theta), 'k--', lw=1.1, label='optimum')
        ax_v.set_title(f'{title}: speed', fontsize=9)
        ax_h.set_title(f'{title}: heading', fontsize=9)
        ax_v.set_ylabel('m/s')
        ax_h.set_ylabel('deg')
        for ax in (ax_v, ax_h):
            ax.grid(True, alpha=0.3)
            ax.set_xlabel('time since the goal (s)')
        ax_v.legend(fontsize=7, loc='upper right')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def timing_figure(path: str, times: dict[str, list[float]], optimum: float) -> None:
    fig, ax = plt.subplots(figsize=(6.0, 2.8))
    for i, (name, ts) in enumerate(times.items()):
        ax.plot(ts, [i] * len(ts), 'o', alpha=0.6)
        if ts:
            ax.errorbar([np.mean(ts)], [i], xerr=[np.std(ts, ddof=1) if len(ts) > 1 else 0],
                        fmt='k|', capsize=6, ms=20)
    ax.axvline(optimum, color='r', ls='--', lw=1.0, label='time optimum')
    ax.set_yticks(range(len(times)), list(times))
    ax.set_xlabel('time to goal (s)')
    ax.set_ylim(-0.7, len(times) - 0.3)
    ax.grid(True, axis='x', alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def delay_cost_figure(est, path: str, title: str = '') -> None:
    """The prediction error against the candidate delay, with the estimate and its
    interval (the output of :func:`cambada_motion.core.delay_estimation.estimate_delay`)."""
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    ax.plot(est.candidates * 1e3, np.sqrt(est.cost) * 100, '-', lw=1.4,
            label='RMS prediction error')
    ax.axvspan(est.ci_low_s * 1e3, est.ci_high_s * 1e3, color='tab:orange', alpha=0.3,
               label=f'95 % interval [{est.ci_low_s * 1e3:.1f}, {est.ci_high_s * 1e3:.1f}] ms')
    ax.axvline(est.delay_s * 1e3, color='tab:red', lw=1.0,
               label=f'estimate {est.delay_s * 1e3:.1f} ms')
    ax.set_xlabel('candidate delay (ms)')
    ax.set_ylabel('RMS error of the predicted pose (cm)')
    ax.set_title(title or 'delay estimation')
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
