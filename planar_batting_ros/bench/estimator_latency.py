"""Benchmark: does the estimator node keep up with the camera? Camera-to-belief latency.

``python -m planar_batting_ros.bench.estimator_latency [--particles 2000 20000] [--seconds 20]``

For each particle count, world_sim, one camera per camera of the world and the estimator run as
real processes on this host (their own ROS domain, localhost-only discovery) at real time; a
probe node in this process subscribes to every ``camera/<name>/segment`` and to
``estimator/belief`` and notes when each arrives (one clock, this process's). The latency of a
frame is the arrival of its belief minus the arrival of the last of its segments; frames whose
belief never came are counted as missed. A node that keeps up at 50 Hz has a p95 below the 20 ms
between frames and misses none. Frames later than those 20 ms are counted, with the longest run
of them in a row: isolated slow updates give short runs, a stall or a queue long ones. Where the
longest run began and its latencies are printed too: a queue behind slow updates drains frame by
frame, a delay in transport stays flat. The p95 of the frames after the first second is printed
beside the run's: the serve's first frames draw from the readings and move every shape's
members, and a queue can build behind them.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from planar_batting_ros import launching

FRAME_PERIOD = 0.02  # [s] between camera frames at the default 50 Hz
SETTLE_SECONDS = 1.0  # [s] of the serve's first frames left out of the "after 1 s" p95


def measure(particles: int, seconds: float, domain_id: int) -> dict:
    env = launching.ros_environment(domain_id)
    launching.apply_to_current_process(env)
    import rclpy
    from planar_batting_msgs.msg import Belief, CameraSegment
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.signals import SignalHandlerOptions

    from planar_batting_ros.core.config import WorldConfig
    from planar_batting_ros.nodes.camera import segment_topic

    cameras = [c.name for c in WorldConfig().cameras]
    arrivals = {name: {} for name in [*cameras, "belief"]}

    def note(kind):
        def callback(msg):
            stamp = (msg.header.stamp.sec, msg.header.stamp.nanosec)
            arrivals[kind].setdefault(stamp, time.perf_counter())
        return callback

    context = Context()
    rclpy.init(context=context, domain_id=domain_id,
               signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(f"latency_probe_{particles}", context=context)
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    probes = [node.create_subscription(CameraSegment, segment_topic(name), note(name), qos)
              for name in cameras]
    probes.append(node.create_subscription(Belief, "estimator/belief", note("belief"), qos))
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        with launching.ProcessGraph(env) as graph:
            # Seeded, as world_sim and camera are by default: runs see the same serves.
            graph.start_executable("estimator", ["--ros-args", "-p",
                                                 f"particle_count:={particles}", "-p",
                                                 "random_seed:=2"])
            for name in cameras:
                graph.start_executable("camera", ["--ros-args", "-r", f"__node:=camera_{name}",
                                                  "-p", f"camera_name:={name}"],
                                       name=f"camera_{name}")
            graph.wait_for_nodes(["estimator"] + [f"camera_{n}" for n in cameras], timeout=60)
            # Sim time starts only when the probe's own subscriptions are matched: frames
            # written before the match would be lost to it.
            matched_by = time.monotonic() + 30
            while (min(p.get_publisher_count() for p in probes) < 1
                   and time.monotonic() < matched_by):
                executor.spin_once(timeout_sec=0.05)
            graph.start_executable("world_sim", [
                "--ros-args", "-p", f"duration:={seconds}", "-p",
                f"wait_for_subscribers:=[world/object_state={1 + len(cameras)}, "
                "estimator/belief]"])
            deadline = time.monotonic() + seconds + 60
            while time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.01)
                graph.raise_if_any_died()
                if min(len(arrivals[n]) for n in cameras) >= seconds * 50 - 1:
                    break
            end = time.monotonic() + 2.0  # let the last beliefs arrive
            while time.monotonic() < end:
                executor.spin_once(timeout_sec=0.01)
            log = graph.processes["estimator"]
            graph.stop()
            summary_line = [line for line in log.output().splitlines() if "updates," in line]
    finally:
        executor.shutdown()
        node.destroy_node()
        context.try_shutdown()
    # A frame's segments are in once both cameras' have come: latency from the later one.
    frames = sorted(set.intersection(*(set(arrivals[n]) for n in cameras)))
    arrived = {s: max(arrivals[n][s] for n in cameras) for s in frames}
    latency = np.array([arrivals["belief"][s] - arrived[s] for s in frames
                        if s in arrivals["belief"]])
    settled = latency[int(round(SETTLE_SECONDS / FRAME_PERIOD)):]
    late = latency > FRAME_PERIOD
    # Longest run of consecutive late frames: the run lengths between the on-time ones.
    on_time = np.flatnonzero(np.concatenate([[True], ~late, [True]]))
    runs = np.diff(on_time) - 1
    longest = int(runs.max()) if len(runs) else 0
    where = ""
    if longest:
        # Where it was and what it looked like: a flat plateau is a delay in transport, a
        # saw-tooth that drains at the update rate a queue behind slow updates.
        first = int(on_time[np.argmax(runs)])  # index of its first late frame
        run = 1e3 * latency[first:first + longest]
        where = (f"longest late run from {first * FRAME_PERIOD:.2f} s: latency "
                 f"{run[0]:.0f} ms first, {run.min():.0f}-{run.max():.0f} ms, "
                 f"{run[-1]:.0f} ms last")
    return {"particles": particles, "frames": len(frames), "late": int(late.sum()),
            "longest_late_run": longest, "longest_late_run_shape": where,
            "missed": len(frames) - len(latency),
            "p50_ms": 1e3 * float(np.median(latency)) if len(latency) else float("nan"),
            "p95_ms": 1e3 * float(np.percentile(latency, 95)) if len(latency) else float("nan"),
            "max_ms": 1e3 * float(latency.max()) if len(latency) else float("nan"),
            "settled_p95_ms": 1e3 * float(np.percentile(settled, 95)) if len(settled)
            else float("nan"),
            "node": summary_line[-1].strip() if summary_line else ""}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m planar_batting_ros.bench.estimator_latency",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--particles", type=int, nargs="+", default=[2000, 20000])
    parser.add_argument("--seconds", type=float, default=20.0, help="sim seconds per count")
    parser.add_argument("--domain-id", type=int, default=None)
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    if min(args.particles) < 10 or args.seconds <= 0:
        parser.error("--particles >= 10 and --seconds > 0 are required")
    domain = args.domain_id if args.domain_id is not None else launching.session_domain_id()
    shm_before = launching.shm_files()
    try:
        print(f"{'particles':>10} {'frames':>7} {'missed':>7} {'p50 [ms]':>9} {'p95 [ms]':>9} "
              f"{'max [ms]':>9} {'late':>5} {'in a row':>9} {'p95 after 1 s':>14}")
        for count in args.particles:
            r = measure(count, args.seconds, domain)
            print(f"{r['particles']:>10} {r['frames']:>7} {r['missed']:>7} {r['p50_ms']:>9.1f} "
                  f"{r['p95_ms']:>9.1f} {r['max_ms']:>9.1f} {r['late']:>5} "
                  f"{r['longest_late_run']:>9} {r['settled_p95_ms']:>14.1f}", flush=True)
            if r["node"]:
                print(f"           node: {r['node']}")
            if r["longest_late_run_shape"]:
                print(f"           {r['longest_late_run_shape']}")
    except launching.LaunchError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    finally:
        # Fast DDS leaves its shared-memory files behind; remove the ones these runs made.
        launching.remove_stale_shm(shm_before)
    return 0


if __name__ == "__main__":
    sys.exit(main())
