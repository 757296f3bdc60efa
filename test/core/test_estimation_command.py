"""The estimation experiment's command line: filter parameters set from it, bad ones refused."""

import numpy as np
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


@pytest.mark.parametrize("option, reason", [
    (["--camera-noise", "0.01"], "camera noise 0.01 would need 6,005,001 grid points"),
    (["--no-position-observer"], "--no-position-observer"),
])
def test_a_position_observer_not_run_says_why(option, reason, capsys):
    """Left out on request, or because its grid would need 6 million points: its rows print
    nan, and the command says why."""
    argv = ["--trials", "1", "--particles", "50", "--duration", "1", "--kidnap", "0.5", *option]
    assert run_command(argv) == 0
    captured = capsys.readouterr()
    assert f"the observer who knows all but the position is not run (its rows print nan): " \
           f"{reason}" in captured.err
    rows = [line for line in captured.out.splitlines() if "knowing all but the position" in line]
    assert len(rows) == 2 and all(row.split()[-1] == "nan" for row in rows)


def test_the_median_error_bound_is_the_largest_radius_fewer_than_half_could_be_within():
    radii = estimation.FLIGHT_RADII
    caps = [0.02, 0.1, 0.3, 0.45, 0.49, 0.5, 0.8, 0.9][:len(radii)]
    assert estimation._median_error_exceeds(np.array(caps)) == radii[4]
    assert estimation._median_error_exceeds(np.full(len(radii), 0.6)) == 0.0
    assert estimation._median_error_exceeds(np.full(len(radii), 0.1)) == radii[-1]
    assert np.isnan(estimation._median_error_exceeds(np.full(len(radii), np.nan)))


def test_a_figure_at_a_time_after_the_serve_is_the_nearest_frame_or_nan_if_it_ended():
    elapsed = np.arange(1, 152) * 0.02 - 0.005  # frames 5 ms off the serve's tick
    values = np.arange(151.0)
    assert estimation._at(elapsed, values, 3.0) == 149.0
    assert estimation._at(elapsed, values, 1.0) == 49.0
    assert np.isnan(estimation._at(elapsed[:100], values[:100], 3.0))
    assert np.isnan(estimation._at(elapsed[:0], values[:0], 3.0))
