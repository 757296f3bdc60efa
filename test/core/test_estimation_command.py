"""The estimation experiment's command line: filter parameters set from it, bad ones refused."""

import pytest

from planar_batting_ros.experiments import estimation


def run_command(argv) -> int:
    try:
        return estimation.main(argv)
    except SystemExit as exit:  # argparse's errors
        return exit.code


@pytest.mark.parametrize("setting, message", [
    ("foo=1", "expected NAME=VALUE with NAME one of initial_frames,"),
    ("roughening", "expected NAME=VALUE"),
    ("roughening=-1", "roughening must be a number in [0.0, 10.0], got -1"),
    ("roughening=[1", "'[1' is not a number, word or list"),
    ("resampling=best", "resampling must be one of ['multinomial', 'systematic']"),
    ("particle_count=50", "--param particle_count: use --particles"),
])
def test_a_bad_filter_parameter_is_refused_in_one_line(setting, message, capsys):
    assert run_command(["--trials", "1", "--param", setting]) == 2
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert message in last and "Traceback" not in last


def test_filter_parameters_set_on_the_command_line_run_and_are_reported(capsys):
    argv = ["--trials", "1", "--particles", "50", "--duration", "1", "--kidnap", "0.5",
            "--param", "shape_switch_probability=0.5",
            "--param", "roughening_floor=[0, 0, 0, 0, 0, 0]"]
    assert run_command(argv) == 0
    title = capsys.readouterr().out.splitlines()[0]
    assert title.endswith("shape_switch_probability 0.5, roughening_floor (0, 0, 0, 0, 0, 0)")
