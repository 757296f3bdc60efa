"""Figures of a recorded run (a :class:`~planar_batting_ros.run_log.RunLog`), matplotlib Agg.

- trajectory: the true path of the object's centre against the best particle's, goal passes
  starred, on the table drawn to scale;
- entropy: Eq. (11) over time with the impacts, serves and drains marked (the paper's Fig. 4),
  and below it the estimate's position error when the log has the truth;
- particles: the particle set at chosen times, coloured by shape, with the true and the best
  outlines (the paper's Figs. 6 and 7).

Each function draws what the log has: a log from hardware has no truth and no events.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from planar_batting_msgs.msg import WorldEvent

from planar_batting_ros.core.config import WorldConfig
from planar_batting_ros.core.shapes import ShapeCatalog
from planar_batting_ros.plotting import SHAPE_COLOURS, draw_outline, draw_table, plt

EVENT_MARKS = {WorldEvent.KIND_IMPACT_BAT: ("tab:red", "bat impact"),
               WorldEvent.KIND_IMPACT_WALL: ("tab:grey", "wall impact"),
               WorldEvent.KIND_SERVE: ("tab:green", "serve"),
               WorldEvent.KIND_DRAIN: ("black", "drain"),
               WorldEvent.KIND_GOAL_PASS: ("gold", "goal pass")}


def position_error(log) -> tuple[np.ndarray, np.ndarray] | None:
    """(belief times, |best - truth| [m]) with the truth at the same stamp; None without both."""
    if log.truth is None or log.belief is None:
        return None
    truth_t = log.truth["t"]
    index = np.clip(np.searchsorted(truth_t, log.belief["t"]), 0, len(truth_t) - 1)
    in_play = log.truth["in_play"][index] > 0
    error = np.hypot(log.belief["best"][:, 0] - log.truth["x"][index],
                     log.belief["best"][:, 1] - log.truth["y"][index])
    return log.belief["t"][in_play], error[in_play]


def _final_bat_angle(log) -> float:
    if log.bat is None or not len(log.bat["theta"]):
        return 0.0
    return float(log.bat["theta"][-1])


def trajectory_figure(log, world: WorldConfig, path: Path) -> Path:
    fig, ax = plt.subplots(figsize=(7, 7))
    draw_table(ax, world, _final_bat_angle(log))
    if log.truth is not None:
        x = np.where(log.truth["in_play"] > 0, log.truth["x"], np.nan)  # breaks at drains
        ax.plot(x, log.truth["y"], color="tab:green", lw=1.2, label="truth (centre of mass)")
    if log.belief is not None:
        ax.plot(log.belief["best"][:, 0], log.belief["best"][:, 1], ".", ms=2,
                color="tab:purple", label="best particle")
    if log.events is not None:
        passes = log.events["kind"] == WorldEvent.KIND_GOAL_PASS
        ax.plot(log.events["x"][passes], log.events["y"][passes], "*", ms=12, color="gold",
                mec="black", label="goal pass (one per delta)")
    ax.legend(loc="lower right", fontsize=8)
    ax.set_title("Trajectory: truth and estimate" if log.truth is not None
                 else "Trajectory of the estimate (no world topics in this log)")
    return _save(fig, path)


def entropy_figure(log, path: Path) -> Path | None:
    if log.belief is None:
        return None
    error = position_error(log)
    rows = 2 if error is not None else 1
    fig, axes = plt.subplots(rows, 1, figsize=(9, 3.2 * rows), sharex=True, squeeze=False)
    ax = axes[0, 0]
    ax.plot(log.belief["t"], log.belief["entropy"], color="tab:blue", lw=1.2,
            label="entropy (Eq. 11)")
    if log.events is not None:
        labelled = set()
        for t, kind in zip(log.events["t"], log.events["kind"].astype(int)):
            if kind in EVENT_MARKS:
                colour, label = EVENT_MARKS[kind]
                ax.axvline(t, color=colour, lw=0.8, ls="--",
                           label=None if kind in labelled else label)
                labelled.add(kind)
    ax.set_ylabel("entropy [nat]")
    ax.legend(loc="upper right", fontsize=8)
    if error is not None:
        axes[1, 0].semilogy(error[0], np.maximum(error[1], 1e-4), color="tab:purple", lw=1.0)
        axes[1, 0].set_ylabel("|best - truth| [m]")
    axes[-1, 0].set_xlabel("sim time [s]")
    return _save(fig, path)


def particles_figure(log, world: WorldConfig, snapshots, path: Path) -> Path | None:
    if not snapshots:
        return None
    shapes = ShapeCatalog(density=world.density)
    fig, axes = plt.subplots(1, len(snapshots), figsize=(4.2 * len(snapshots), 5.2),
                             squeeze=False)
    for ax, snap in zip(axes[0], snapshots):
        draw_table(ax, world, _final_bat_angle(log))
        colours = np.array(SHAPE_COLOURS)[snap.shape % len(SHAPE_COLOURS)]
        ax.scatter(snap.position[:, 0], snap.position[:, 1], s=2, c=colours, alpha=0.5, lw=0)
        if log.truth is not None:
            k = int(np.abs(log.truth["t"] - snap.time).argmin())
            row = [log.truth[key][k] for key in ("x", "y", "phi")] + [0, 0, 0,
                                                                       log.truth["shape"][k]]
            draw_outline(ax, shapes, np.array(row), facecolor="none", edgecolor="tab:green",
                         lw=1.5)
        ax.set_title(f"t = {snap.time:.2f} s", fontsize=10)
    fig.suptitle("Particles coloured by shape" + ("; green: truth" if log.truth is not None
                                                   else ""), fontsize=9)
    return _save(fig, path)


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
