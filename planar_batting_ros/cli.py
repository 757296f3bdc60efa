"""``planar-batting``: the project's command line, one subcommand per job.

    planar-batting experiment ...   Table I: strategies x trials, headless (issue: the planner)
    planar-batting replay LOG ...   republish a recorded bag into the graph
    planar-batting report LOG ...   plots and a summary of a recorded run
    planar-batting run ...          the whole graph: one trial, recorded (``make run``)

Each subcommand lives in its own module and is imported only when asked for, so
``planar-batting replay`` does not pay for the planner's imports. A subcommand's ``main(argv)``
returns the exit status; bad input is one line on stderr and a non-zero status
(:class:`~planar_batting_ros.errors.PlanarBattingError`), never a traceback.
"""

from __future__ import annotations

import importlib
import sys

from planar_batting_ros.errors import PlanarBattingError

# name: (module with main(argv) -> int, one-line help)
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "run": ("planar_batting_ros.run", "the whole graph: one trial, recorded (make run)"),
    "replay": ("planar_batting_ros.replay_command", "republish a recorded bag into the graph"),
    "report": ("planar_batting_ros.report_command", "plots and a summary of a recorded run"),
    "experiment": ("planar_batting_ros.experiments.batting",
                   "Table I: strategies x trials, headless, in parallel"),
}


def usage() -> str:
    lines = ["usage: planar-batting <command> [options]", "", "commands:"]
    lines += [f"  {name:<12} {text}" for name, (_, text) in sorted(SUBCOMMANDS.items())]
    lines += ["", "planar-batting <command> --help tells a command's options."]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(usage())
        return 0 if argv else 2
    name, rest = argv[0], argv[1:]
    if name not in SUBCOMMANDS:
        allowed = ", ".join(sorted(SUBCOMMANDS)) or "none yet"
        print(f"planar-batting: error: unknown command {name!r}; allowed: {allowed}",
              file=sys.stderr)
        return 2
    module = importlib.import_module(SUBCOMMANDS[name][0])
    try:
        return int(module.main(rest) or 0)
    except PlanarBattingError as error:
        print(f"planar-batting {name}: error: {str(error).splitlines()[0]}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
