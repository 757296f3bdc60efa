"""Figures of runs (matplotlib, no display needed): the table, entropy, particle snapshots.

Plotting lives outside the core; everything here reads finished runs.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (the backend must be chosen first)
import numpy as np  # noqa: E402

from planar_batting_ros.core.config import WorldConfig  # noqa: E402
from planar_batting_ros.core.rig import DRAIN, IMPACT_BAT, IMPACT_WALL, SERVE  # noqa: E402
from planar_batting_ros.core.shapes import ShapeCatalog  # noqa: E402

SHAPE_COLOURS = plt.get_cmap("tab10").colors


def draw_table(ax, world: WorldConfig, bat_angle: float) -> None:
    """Walls, bat, goal and camera of the world, to scale."""
    for wall in world.walls:
        ax.plot(*np.transpose([wall.start, wall.end]), color="black", lw=2)
    tip = world.bat.length * np.array([np.cos(bat_angle), np.sin(bat_angle)])
    ax.plot([0.0, tip[0]], [0.0, tip[1]], color="tab:brown", lw=3)
    ax.add_patch(plt.Circle(world.goal.center, world.goal.radius, color="tab:red", alpha=0.25))
    ax.axhline(world.drain_height, color="grey", ls=":", lw=1)
    ax.set_aspect("equal")
    ax.set_xlim(-1.0, 9.2)
    ax.set_ylim(world.drain_height - 0.5, 8.6)


def draw_outline(ax, shapes: ShapeCatalog, row, **style) -> None:
    """The outline of one body, from a (7,) row (x, y, phi, ..., shape)."""
    outline = shapes.outlines[int(row[6])][::64]
    c, s = np.cos(row[2]), np.sin(row[2])
    points = outline @ np.array([[c, s], [-s, c]]) + row[:2]
    ax.fill(points[:, 0], points[:, 1], **style)


def entropy_figure(run, path: Path) -> Path:
    """Entropy of Eq. (11) over time, impacts marked (the paper's Fig. 4)."""
    times = [f.time for f in run.frames]
    entropy = [f.belief.entropy for f in run.frames]
    fig, ax = plt.subplots(figsize=(9, 3.5))
    ax.plot(times, entropy, color="tab:blue", lw=1.2, label="entropy (Eq. 11)")
    marks = {IMPACT_BAT: ("tab:red", "bat impact"), IMPACT_WALL: ("tab:grey", "wall impact"),
             SERVE: ("tab:green", "serve"), DRAIN: ("black", "drain / removed")}
    labelled = set()
    for event in run.events:
        if event.kind in marks:
            colour, label = marks[event.kind]
            ax.axvline(event.time, color=colour, lw=0.8, ls="--",
                       label=None if event.kind in labelled else label)
            labelled.add(event.kind)
    ax.set_xlabel("sim time [s]")
    ax.set_ylabel("entropy [nat]")
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title("Particle-set entropy: it falls in flight and jumps at impacts")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def snapshot_figure(run, world: WorldConfig, shapes: ShapeCatalog, times, path: Path,
                    title: str) -> Path:
    """Particles at the snapshots nearest ``times`` (the paper's Figs. 6-7)."""
    frames = {round(f.time, 6): f for f in run.frames}
    fig, axes = plt.subplots(1, len(times), figsize=(4.2 * len(times), 5.2))
    for ax, wanted in zip(np.atleast_1d(axes), times):
        snap = min(run.snapshots, key=lambda s: abs(s.time - wanted))
        frame = frames.get(round(snap.time, 6))
        draw_table(ax, world, snap.bat_angle)
        p = snap.particles
        colours = np.array(SHAPE_COLOURS)[p.shape % len(SHAPE_COLOURS)]
        ax.scatter(p.position[:, 0], p.position[:, 1], s=2, c=colours, alpha=0.5, lw=0)
        if frame is not None and frame.truth is not None:
            draw_outline(ax, shapes, frame.truth, facecolor="none", edgecolor="tab:green",
                         lw=1.5)
            draw_outline(ax, shapes, frame.belief.best.as_matrix()[0], facecolor="none",
                         edgecolor="tab:purple", lw=1.0, ls="--")
        ax.set_title(f"t = {snap.time:.2f} s", fontsize=10)
    fig.suptitle(title + "  (dots: particles coloured by shape; green: truth; "
                 "purple dashed: best particle)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def write_estimation_figures(run, world: WorldConfig, directory, tag: str) -> list[Path]:
    """Entropy over time and particle snapshots of one run, as PNG files."""
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    shapes = ShapeCatalog(density=world.density)
    paths = [entropy_figure(run, out / f"entropy_{tag}.png")]
    if run.snapshots:
        first_impact = next((e.time for e in run.events if e.kind == IMPACT_BAT), None)
        start = run.snapshots[0].time
        flight = [start, start + 0.5 * ((first_impact or start + 2.0) - start),
                  (first_impact or start + 2.0) - 0.05]
        paths.append(snapshot_figure(run, world, shapes, flight,
                                     out / f"particles_flight_{tag}.png",
                                     "Flight: the set converges"))
        if first_impact is not None:
            paths.append(snapshot_figure(run, world, shapes,
                                         [first_impact - 0.05, first_impact + 0.15,
                                          first_impact + 0.8],
                                         out / f"particles_impact_{tag}.png",
                                         "A bat impact: the set spreads again"))
    return paths


def reliability_figure(curves: dict, path) -> Path:
    """The shape posterior's reliability, one panel per particle count: each probability the
    filter gave a shape (binned) against how often that shape was the true one, with the
    number of (frame, shape) pairs in each bin; the diagonal is a calibrated posterior.

    ``curves``: {particle count: (edges, mean claimed, observed frequency, counts)}, as
    :func:`planar_batting_ros.experiments.estimation.reliability` returns them.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(1, len(curves), figsize=(4.6 * len(curves), 4.4), squeeze=False)
    for ax, (count, (edges, claimed, frequency, counts)) in zip(axes[0], curves.items()):
        ax.plot([0, 1], [0, 1], color="grey", lw=0.8, ls="--", label="calibrated")
        filled = counts > 0
        ax.plot(claimed[filled], frequency[filled], "o-", color="tab:blue",
                label="filter")
        for x, y, n in zip(claimed[filled], frequency[filled], counts[filled]):
            ax.annotate(f"{n:,}", (x, y), textcoords="offset points", xytext=(4, -10),
                        fontsize=7)
        ax.set_xlim(0, 1)
        ax.set_ylim(0, 1)
        ax.set_aspect("equal")
        ax.set_xlabel("probability given to a shape (bins of 0.1)")
        ax.set_ylabel("frequency of that shape being the true one")
        ax.set_title(f"N = {count:,}", fontsize=10)
        ax.legend(loc="upper left", fontsize=8)
    fig.suptitle("Shape posterior reliability\n(every frame and shape; numbers: pairs per bin)",
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
