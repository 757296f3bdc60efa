"""``planar-batting report RUN``: plots and a text summary of a recorded run.

Usage::

    planar-batting report RUN [--out DIR] [--world FILE] [--times T ...]

``RUN`` is a bag the recorder wrote (a directory or its ``.mcap``). Written into ``--out``
(default ``<RUN>_report`` next to it): ``trajectory.png`` (truth against the best particle,
goal passes), ``entropy.png`` (entropy with the impacts marked, and the position error),
``particles.png`` (the particle set at ``--times``, default three instants spread over the
run) and ``summary.txt``, which is also printed. A log without world topics (hardware) gets
the plots of what it has. A path that is no bag is one line and exit status 2.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np
from planar_batting_msgs.msg import WorldEvent

from planar_batting_ros import launching
from planar_batting_ros.core.config import load_world_config
from planar_batting_ros.core.shapes import STANDARD_SHAPES
from planar_batting_ros.errors import PlanarBattingError
from planar_batting_ros.nodes.common import default_config_path

EVENT_NAMES = {WorldEvent.KIND_IMPACT_BAT: "bat impacts",
               WorldEvent.KIND_IMPACT_WALL: "wall impacts",
               WorldEvent.KIND_GOAL_PASS: "goal passes", WorldEvent.KIND_DRAIN: "drains",
               WorldEvent.KIND_SERVE: "serves"}


def parse_args(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="planar-batting report",
                                     description="Plots and a summary of a recorded run.")
    parser.add_argument("run", help="bag directory or .mcap file the recorder wrote")
    parser.add_argument("--out", default=None, help="output directory (default RUN_report)")
    parser.add_argument("--world", default=None,
                        help="world YAML for drawing the table (default: the installed one)")
    parser.add_argument("--times", nargs="+", type=float, default=None, metavar="SECONDS",
                        help="sim times of the particle snapshots (default: three, spread)")
    return parser.parse_args(argv)


def summary_lines(log, plots: list[Path]) -> list[str]:
    from planar_batting_ros.report_plots import position_error

    lines = [f"run: {log.path}"]
    if log.damage:
        lines.append(f"damaged log: {log.damage}")
    lines.append("topics: " + ", ".join(f"{name} ({count})"
                                        for name, (_, count) in sorted(log.topics.items())))
    if not log.is_simulated:
        lines.append("no world topics (a hardware log): no truth, no events")
    if log.events is not None:
        kinds = log.events["kind"].astype(int)
        lines.append("events: " + ", ".join(f"{name} {int((kinds == kind).sum())}"
                                            for kind, name in EVENT_NAMES.items()))
        lines.append(goal_passes_per_delta(log.events))
    if log.belief is not None:
        belief = log.belief
        lines.append(f"beliefs: {len(belief['t'])} from {belief['t'][0]:.2f} s to "
                     f"{belief['t'][-1]:.2f} s; entropy {belief['entropy'][0]:.2f} -> "
                     f"{belief['entropy'][-1]:.2f} nat")
        last = np.asarray(belief["shape_probability"][-1], dtype=float)
        if last.size:
            lines.append(final_shape_line(last, belief["t"][-1], log.truth))
    error = position_error(log)
    if error is not None and len(error[1]):
        lines.append(f"position error of the best particle [m]: median "
                     f"{np.median(error[1]):.3f}, p90 {np.percentile(error[1], 90):.3f}, "
                     f"max {error[1].max():.3f}")
    lines += [f"figure: {path}" for path in plots]
    return lines


def shape_name(shape_id: int) -> str:
    """The name of the standard shape ``shape_id`` (what the world's shape ids index), or
    ``shape <id>`` past the table."""
    if 0 <= shape_id < len(STANDARD_SHAPES):
        return STANDARD_SHAPES[shape_id].name
    return f"shape {shape_id}"


def final_shape_line(posterior: np.ndarray, stamp: float, truth) -> str:
    """The last belief's most likely shape and, where the log has the truth, the object's shape
    at that stamp with the posterior's probability on it."""
    best = int(posterior.argmax())
    line = f"final shape posterior: most likely {shape_name(best)} (p = {posterior[best]:.2f})"
    if truth is not None and len(truth["t"]):
        true = int(truth["shape"][min(np.searchsorted(truth["t"], stamp), len(truth["t"]) - 1)])
        probability = posterior[true] if true < len(posterior) else 0.0
        line += f"; true shape {shape_name(true)} (p = {probability:.2f})"
    return line


def goal_passes_per_delta(events) -> str:
    """'goal passes per delta: 0.07: 1, ...' from the events' ``delta=...`` details."""
    counts: dict[str, int] = {}
    for kind, detail in zip(events["kind"].astype(int), events["detail"]):
        if kind == WorldEvent.KIND_GOAL_PASS:
            delta = next((word.partition("=")[2] for word in detail.split()
                          if word.startswith("delta=")), "?")
            counts[delta] = counts.get(delta, 0) + 1
    listed = ", ".join(f"{delta}: {count}" for delta, count in sorted(counts.items()))
    return f"goal passes per delta: {listed or 'none'}"


def default_times(log) -> list[float]:
    if not len(log.particle_times):
        return []
    return list(np.quantile(log.particle_times, [0.02, 0.5, 0.98]))


def main(argv: list[str]) -> int:
    args = parse_args(argv)
    # The installed world config is found through the ament index, which a plain shell of the
    # venv does not name (DESIGN 8); no graph is joined, so nothing else of the ROS set-up.
    os.environ.setdefault("AMENT_PREFIX_PATH", launching.default_prefix())
    from planar_batting_ros import report_plots
    from planar_batting_ros.run_log import load_run

    log = load_run(args.run)  # BagError (a PlanarBattingError) for what is no bag
    out = Path(args.out) if args.out else Path(str(Path(args.run).resolve()) + "_report")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise PlanarBattingError(f"cannot create {out}: {error.strerror}") from error
    world = load_world_config(args.world or default_config_path("world.yaml"))
    snapshots = log.particles_near(args.times if args.times else default_times(log))
    plots = [report_plots.trajectory_figure(log, world, out / "trajectory.png"),
             report_plots.entropy_figure(log, out / "entropy.png"),
             report_plots.particles_figure(log, world, snapshots, out / "particles.png")]
    lines = summary_lines(log, [p for p in plots if p is not None])
    (out / "summary.txt").write_text("\n".join(lines) + "\n")
    print("\n".join(lines + [f"summary: {out / 'summary.txt'}"]))
    return 0
