"""Plant the subtle bugs a reviewer would try in the filter and the world, one at a time, and
check that the test suite catches each: the eight of issue 13 ("Tests that would catch a broken
filter") and seven more of the same kinds.

Each mutant is one textual change to one file of this tree. For each, the tree as committed
(HEAD) is cloned to a scratch directory, the change applied (it must match exactly once), the
numba kernels compiled there, and the suite run on the clone with ``pytest -x``: a mutant is
caught when a test fails, and the first failing test is reported. Run it with the environment's
own Python::

    .venv/bin/python tools/mutants.py [--jobs 2] [--only NAME ...] [--keep]

Exit status 0 when every mutant is caught, 1 when one survives or a suite ends without a verdict
(pytest interrupted, or an internal or usage error), 2 for bad arguments. A mutant
that survives takes the whole suite's time (some 8 minutes); a caught one usually stops within
the unit tests.
"""

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PYTHON = ROOT / ".venv" / "bin" / "python"

# The flight a prediction sees with the bat's track shifted or mirrored: a stand-in track whose
# motion(t0, t1) is the real one's, changed.
LATE_TRACK = ("__import__('types').SimpleNamespace(motion=lambda t0, t1, track=track: "
              "track.motion(t0 - 0.02, t1 - 0.02))")
MIRRORED_TRACK = ("__import__('types').SimpleNamespace(motion=lambda t0, t1, track=track: "
                  "(lambda m: type(m)(-m.theta0, -m.rate0, -m.theta1, -m.rate1, m.duration))"
                  "(track.motion(t0, t1)))")
# Tests that a clone fails whatever it holds: the installed package is this tree, and a
# mutant's line may be longer than the lint allows.
NOT_IN_A_CLONE = [
    "--deselect", "test/test_install_layout.py::test_package_is_imported_from_this_tree",
    "--deselect", "test/test_lint.py::test_ruff_check"]
TESTS_FAILED = 1  # pytest's exit status when tests ran and some failed
# Each clone's suite runs in a domain of its own: mutant i in FIRST_DOMAIN_ID + i (at most 101).
FIRST_DOMAIN_ID = 70
PREDICTION = "struck = self.simulator.step_through(self.particles, track, self.time, stamp,"

# (name, file, what is changed, the original text, its replacement)
MUTANTS = [
    ("prior dropped", "planar_batting_ros/core/estimator.py",
     "the Bayes update forgets the prior weights (posterior = likelihood alone)",
     "        posterior = self.log_weights + remaining * fused\n",
     "        posterior = remaining * fused\n"),
    ("bat track late", "planar_batting_ros/core/estimator.py",
     "the prediction sees the bat's track one camera frame (20 ms) late",
     PREDICTION, PREDICTION.replace("particles, track,", f"particles, {LATE_TRACK},")),
    ("bat angle mirrored", "planar_batting_ros/core/estimator.py",
     "the prediction sees the bat's angle (and rate) with the sign flipped",
     PREDICTION, PREDICTION.replace("particles, track,", f"particles, {MIRRORED_TRACK},")),
    ("recovery off", "planar_batting_ros/core/estimator.py",
     "recovery never refills the set (a kidnapped or re-served object is not found again)",
     "            fraction = max(fraction, self._recovery[k].deficit(",
     "            _unused = max(fraction, self._recovery[k].deficit("),
    ("roughening N^-1/2", "planar_batting_ros/core/estimator.py",
     "roughening's bandwidth scaled as G^-1/2 instead of Silverman's G^-1/(d+4)",
     "silverman = config.roughening * g ** (-1.0 / (DIMENSIONS + 4))",
     "silverman = config.roughening * g ** (-1.0 / 2.0)"),
    ("two-contact cross term", "planar_batting_ros/core/projection.py",
     "the two-contact impulse's coupling with one cross term's sign flipped",
     "    w12 = (n1x * n2x + n1y * n2y) / m + c1 * c2 / i\n",
     "    w12 = (n1x * n2x + n1y * n2y) / m - c1 * c2 / i\n"),
    ("closest approach in contact", "planar_batting_ros/core/event_loop.py",
     "the closest approach to the goal dropped for bodies in contact",
     "    if track:\n        closest[index] = sub_closest\n",
     "    if track:\n        pass\n"),
    ("serve x from y range", "planar_batting_ros/core/sampling.py",
     "the serve's x drawn from the y range",
     "rng.uniform(*serve.x_range, n), rng.uniform(*serve.y_range, n)",
     "rng.uniform(*serve.y_range, n), rng.uniform(*serve.y_range, n)"),
    # Ours, of the same kinds: a time offset, a frame, a sign, a dropped term, a lost input.
    ("move's flight back reversed", "planar_batting_ros/core/resample_move.py",
     "the move step weighs each window frame at the time as far after now as it was before",
     "window.stamps[first:] - now,", "now - window.stamps[first:],"),
    ("move's gravity flipped", "planar_batting_ros/core/resample_move.py",
     "the move step flies members back with gravity's sign flipped",
     "float(gravity[0]), float(gravity[1]),", "-float(gravity[0]), -float(gravity[1]),"),
    ("screen axis mirrored", "planar_batting_ros/core/camera.py",
     "every camera's screen axis turned -90 degrees instead of +90 (images mirrored)",
     "rx, ry = ax * dx + ay * dy, ax * dy - ay * dx",
     "rx, ry = ax * dx + ay * dy, ay * dx - ax * dy"),
    ("crossed endpoints dropped", "planar_batting_ros/core/camera.py",
     "the compiled likelihood forgets the swapped assignment of the reading's endpoints",
     "1.0 + math.exp(-(hi - lo) * (b - a) / (sigma * sigma)))",
     "1.0 + 0.0 * math.exp(-(hi - lo) * (b - a) / (sigma * sigma)))"),
    ("one camera fused", "planar_batting_ros/core/estimator.py",
     "the update keeps only the last camera's likelihood of a stamp",
     "            fused += log_likelihood\n", "            fused = log_likelihood\n"),
    ("no process noise", "planar_batting_ros/core/estimator.py",
     "the prediction leaves out the filter's process noise",
     "                                             self.config.process_noise_stddev)",
     "                                             0.0)"),
    ("systematic offset fixed", "planar_batting_ros/core/resampling.py",
     "systematic resampling's offset fixed at one half instead of uniform",
     "positions = (rng.random() + np.arange(count)) / count",
     "positions = (0.5 + np.arange(count)) / count"),
]


CONTROL = ("control (no change)", "README.md", "nothing", "", "")


def plant(clone: Path, path: str, old: str, new: str) -> None:
    if not old:
        return
    file = clone / path
    text = file.read_text(encoding="utf-8")
    if text.count(old) != 1:
        raise SystemExit(f"error: {path} holds the text to change {text.count(old)} times, "
                         f"not once: {old.strip()[:60]!r}")
    file.write_text(text.replace(old, new), encoding="utf-8")


def environment(clone: Path, domain: int) -> dict:
    env = dict(os.environ, PYTHONPATH=str(clone), PBR_TEST_DOMAIN_ID=str(domain),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_STATIC_PEERS="",
               ROS_DOMAIN_ID=str(domain), AMENT_PREFIX_PATH=str(ROOT / ".venv"),
               RMW_IMPLEMENTATION="rmw_fastrtps_cpp")
    return env


def run_mutant(index: int, mutant, scratch: Path) -> dict:
    name, path, _, old, new = mutant
    clone = scratch / re.sub(r"\W+", "_", name)
    subprocess.run(["git", "clone", "-q", str(ROOT), str(clone)], check=True)
    plant(clone, path, old, new)
    env = environment(clone, FIRST_DOMAIN_ID + index)
    start = time.monotonic()
    compiled = subprocess.run([str(PYTHON), "-m", "planar_batting_ros.core.warm_up"], cwd=clone,
                              env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    if compiled.returncode:  # the suite could not import the kernels either
        return _outcome(name, True, "the kernels do not compile", start)
    result = subprocess.run([str(PYTHON), "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider",
                             *NOT_IN_A_CLONE, "test"], cwd=clone, env=env, capture_output=True,
                            text=True)
    if result.returncode not in (0, TESTS_FAILED):  # interrupted, an internal or usage error
        raise RuntimeError(f"{name}: pytest ended with status {result.returncode}, not a "
                           f"verdict:\n{result.stdout[-2000:]}{result.stderr[-2000:]}")
    failed = re.findall(r"^FAILED (\S+)", result.stdout, re.MULTILINE)
    return _outcome(name, result.returncode == TESTS_FAILED, failed[0] if failed else "-", start)


def _outcome(name: str, caught: bool, by: str, start: float) -> dict:
    outcome = {"name": name, "caught": caught, "by": by, "seconds": time.monotonic() - start}
    print(f"{name}: {'caught by ' + by if caught else 'not caught'} "
          f"({outcome['seconds']:.0f} s)", file=sys.stderr, flush=True)
    return outcome


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="tools/mutants.py", description=__doc__.split("\n\n")[0])
    parser.add_argument("--jobs", type=int, default=1, help="mutants run at once (default 1)")
    parser.add_argument("--only", nargs="+", metavar="NAME",
                        help=f"mutants to run, of: {', '.join(m[0] for m in MUTANTS)}")
    parser.add_argument("--keep", action="store_true", help="keep the scratch clones")
    parser.add_argument("--control", action="store_true",
                        help="also run the unchanged tree, which must pass (the whole suite)")
    args = parser.parse_args(argv)
    names = [m[0] for m in MUTANTS]
    unknown = sorted(set(args.only or ()) - set(names))
    if unknown:
        parser.error(f"no mutant {unknown[0]!r}; the mutants are: {', '.join(names)}")
    if args.jobs < 1:
        parser.error("--jobs must be at least 1")
    chosen = [(i, m) for i, m in enumerate(MUTANTS) if not args.only or m[0] in args.only]
    if args.control:
        chosen.append((len(MUTANTS), CONTROL))
    scratch = Path(tempfile.mkdtemp(prefix="mutants_"))
    try:
        with ThreadPoolExecutor(args.jobs) as pool:
            results = list(pool.map(lambda im: run_mutant(*im, scratch), chosen))
    except RuntimeError as error:  # a suite that gave no verdict: its output follows the line
        print(f"error: {error}", file=sys.stderr)
        return 1
    finally:
        if not args.keep:
            shutil.rmtree(scratch, ignore_errors=True)
    print(f"{'mutant':<28} {'caught':<7} {'seconds':>8}  first failing test")
    for (_, mutant), r in zip(chosen, results):
        print(f"{r['name']:<28} {'yes' if r['caught'] else 'NO':<7} {r['seconds']:>8.0f}  "
              f"{r['by']}")
    control = [r for (_, m), r in zip(chosen, results) if m is CONTROL]
    if control and control[0]["caught"]:
        print("error: the unchanged tree fails in a clone; the figures above mean nothing",
              file=sys.stderr)
        return 1
    return 0 if all(r["caught"] for (_, m), r in zip(chosen, results) if m is not CONTROL) \
        else 1


if __name__ == "__main__":
    sys.exit(main())
