"""Figures like the paper's Figures 5 and 6, from one or more bags (matplotlib, Agg backend).

    from tentacle_bag.plots import plot_bags
    paths = plot_bags(["bags/demo-kc0", "bags/demo-kc6"], "out/")

* ``fig5_boundary_error.png``: the boundary-angle error ``y'(s) - y'_d`` [deg] over the
  consecutive setpoint steps, one line per bag, with the steady-state error that (31) predicts
  for each step dashed.
* ``fig6_tension_large_step.png``: the cable tension F [N] during the largest step, time from
  the step [s], the bags overlaid (e.g. kc = 0 against kc = 6 b/r).

Legends name each run's gains (kp, kd, kc, and kc in units of b/r). matplotlib is imported only
when plotting.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from tentacle_bag.analysis import (
    NS,
    RunData,
    SetpointStep,
    find_steps,
    load_run,
    predicted_final_angle,
)
from tentacle_bag.errors import BagError
from tentacle_msgs_py.names import CABLE_TENSION, JOINT_STATES

FIG5 = "fig5_boundary_error.png"
FIG6 = "fig6_tension_large_step.png"
DEG = 180.0 / math.pi


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def run_label(run: RunData, joint: str, step: SetpointStep | None = None) -> str:
    """The legend entry of a run: its gains on ``joint`` (or the bag name if unknown)."""
    cfg = run.config_at(step.log_ns if step else run.start_ns)
    if cfg is None:
        return run.path.name
    g = cfg.gains(joint)
    if g is None:
        return run.path.name
    lever = cfg.robot().actuator(joint).tension_lever
    return g.label(lever)


def _as_runs(bags: Sequence[str | Path | RunData]) -> list[RunData]:
    return [b if isinstance(b, RunData) else load_run(b) for b in bags]


def _joint(runs: Sequence[RunData], joint: str | None) -> str:
    if joint:
        return joint
    for r in runs:
        steps = find_steps(r)
        if steps:
            return steps[0].joint
    raise BagError("no setpoint steps in any bag: nothing to plot")


def _save(plt: Any, fig: Any, ax: Any, path: Path, *, xlabel: str, ylabel: str,
          title: str) -> Path:
    """Label, grid, legend, write ``path`` (creating its folder) and close the figure."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def plot_boundary_error(bags: Sequence[str | Path | RunData], out: str | Path,
                        joint: str | None = None, filename: str = FIG5) -> Path:
    """Figure 5: boundary-angle error over the steps, bags overlaid. Returns the PNG path."""
    runs = _as_runs(bags)
    joint = _joint(runs, joint)
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(9, 4.8), dpi=120)
    for k, run in enumerate(runs):
        steps = find_steps(run, joint)
        if not steps:
            continue
        js = run.series[JOINT_STATES]
        order = np.argsort(js.stamp_ns, kind="stable")
        st, y = js.stamp_ns[order], js.column("position", joint)[order]
        t0 = steps[0].t_ns
        # y'_d(t): the latest step's target at each sample
        idx = np.searchsorted([s.t_ns for s in steps], st, side="right") - 1
        ok = (idx >= 0) & np.isfinite(y)
        targets = np.array([s.target for s in steps])
        err = (y[ok] - targets[idx[ok]]) * DEG
        color = f"C{k}"
        ax.plot((st[ok] - t0) / NS, err, color=color, lw=0.9, label=run_label(run, joint))
        for s in steps:
            cfg = run.config_at(s.log_ns)
            if cfg is None:
                continue
            g = cfg.gains(joint)
            if g is None:
                continue
            pred = (predicted_final_angle(cfg.robot(), joint, g, s.target) - s.target) * DEG
            ax.hlines(pred, (s.t_ns - t0) / NS, (s.end_ns - t0) / NS, colors=color,
                      linestyles="dashed", lw=1.0)
    ax.plot([], [], "k--", lw=1.0, label="steady-state error predicted by (31)")
    ax.axhline(0.0, color="0.6", lw=0.6)
    return _save(plt, fig, ax, Path(out) / filename,
                 xlabel="time since the first step [s]",
                 ylabel=f"boundary-angle error y'-y'_d of {joint} [deg]",
                 title="Boundary-angle error over consecutive setpoint steps (cf. paper, Fig. 5)")


def plot_tension_large_step(bags: Sequence[str | Path | RunData], out: str | Path,
                            joint: str | None = None, filename: str = FIG6) -> Path:
    """Figure 6: cable tension during each bag's largest step, overlaid. Returns the PNG path."""
    runs = _as_runs(bags)
    joint = _joint(runs, joint)
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(9, 4.8), dpi=120)
    sizes = []
    for k, run in enumerate(runs):
        steps = find_steps(run, joint)
        ct = run.series[CABLE_TENSION]
        if not steps or len(ct) == 0:
            continue
        big = max(steps, key=lambda s: abs(s.target - s.previous))
        sizes.append(abs(big.target - big.previous) * DEG)
        st, f = ct.stamp_ns, ct.column("effort", joint)
        sel = (st >= big.t_ns - 200_000_000) & (st < big.end_ns) & np.isfinite(f)
        order = np.argsort(st[sel], kind="stable")
        ax.plot((st[sel][order] - big.t_ns) / NS, f[sel][order], color=f"C{k}", lw=0.8,
                label=f"{run_label(run, joint, big)} "
                      f"({big.previous * DEG:.0f}->{big.target * DEG:.0f} deg)")
    if not sizes:
        plt.close(fig)
        raise BagError("no bag has both setpoint steps and cable_tension: no Figure 6")
    ax.axvline(0.0, color="0.6", lw=0.6)
    return _save(plt, fig, ax, Path(out) / filename,
                 xlabel="time since the step [s]",
                 ylabel=f"cable tension F of {joint} [N]",
                 title="Cable tension during the large step (cf. paper, Fig. 6)")


def plot_bags(bags: Sequence[str | Path | RunData], out: str | Path,
              joint: str | None = None, names: tuple[str, str] = (FIG5, FIG6)) -> list[Path]:
    """Both figures for ``bags`` (paths or :class:`RunData`) into directory ``out``
    (file names ``names``); returns their paths."""
    runs = _as_runs(bags)
    return [plot_boundary_error(runs, out, joint, names[0]),
            plot_tension_large_step(runs, out, joint, names[1])]
