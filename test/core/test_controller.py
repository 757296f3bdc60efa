"""The bat controller: each mode commands what it should, and no plan makes it leave the limits."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planar_batting_ros.core.bat import JointFollower
from planar_batting_ros.core.config import BatConfig
from planar_batting_ros.planning.controller import BatController
from planar_batting_ros.planning.plan import HOLD, SINUSOID, STRIKE, BatPlan

CONFIG = BatConfig()
PERIOD = 0.005


def _within_limits(setpoint):
    theta, rate = setpoint
    return (math.isfinite(theta) and math.isfinite(rate)
            and CONFIG.angle_min <= theta <= CONFIG.angle_max
            and abs(rate) <= CONFIG.velocity_limit)


def _run(controller, joint, start, end):
    """Step the world's arm on the controller's commands from ``start`` to ``end`` [s]."""
    states = []
    for k in range(int(round((end - start) / PERIOD))):
        now = start + k * PERIOD
        setpoint = controller.command(now, joint.theta, joint.rate)
        assert _within_limits(setpoint)
        states.append((now, joint.theta, joint.rate))
        joint.step(*setpoint, PERIOD)
    return states


def test_without_a_plan_it_holds_what_it_measures():
    controller = BatController(CONFIG)
    assert controller.command(0.0, 0.2, 0.0) == (0.2, 0.0)
    joint = JointFollower(CONFIG, -0.1, 0.0)
    states = _run(controller, joint, 0.0, 1.5)
    assert all(theta == pytest.approx(0.2) for _, theta, _ in states[-10:])


def test_hold_brakes_to_rest_and_holds():
    controller = BatController(CONFIG)
    joint = JointFollower(CONFIG, 0.0, 0.8)
    assert controller.set_plan(BatPlan(mode=HOLD), 1.0, joint.theta, joint.rate) is None
    states = _run(controller, joint, 1.0, 2.0)
    rest = 0.8 ** 2 / (2 * CONFIG.acceleration_limit)
    assert states[-1][1] == pytest.approx(rest, abs=1e-6)
    assert states[-1][2] == pytest.approx(0.0, abs=1e-9)


def test_sinusoid_follows_eq_10_until_its_end_then_holds():
    controller = BatController(CONFIG)
    plan = BatPlan(mode=SINUSOID, amplitude=math.pi / 6, frequency=0.6, start_time=0.5,
                   end_time=3.0)
    assert controller.set_plan(plan, 0.5, 0.0, 0.0) is None
    for t in (0.5, 1.0, 2.9):
        theta, _ = controller.command(t, 0.0, 0.0)
        assert theta == pytest.approx(math.pi / 6 * math.sin(0.6 * (t - 0.5)))
        # The rate is the wave's one period ahead (what the arm reaches at the period's end).
        _, rate = controller.command(t, 0.0, 0.0)
        assert rate == pytest.approx(math.pi / 6 * 0.6 * math.cos(0.6 * (t + PERIOD - 0.5)))
    end = math.pi / 6 * math.sin(0.6 * 2.5)
    end_rate = math.pi / 6 * 0.6 * math.cos(0.6 * 2.5)
    rest = end + end_rate * abs(end_rate) / (2 * CONFIG.acceleration_limit)
    assert controller.command(10.0, 0.0, 0.0) == pytest.approx((rest, 0.0))


def test_a_strike_meets_its_target_through_the_arm_and_then_stops():
    controller = BatController(CONFIG)
    joint = JointFollower(CONFIG, -0.2, 0.0)
    plan = BatPlan(mode=STRIKE, strike_time=1.5, strike_angle=0.1, strike_rate=0.9)
    assert controller.set_plan(plan, 0.0, joint.theta, joint.rate) is None
    states = _run(controller, joint, 0.0, 3.0)
    at_contact = next(s for s in states if s[0] >= 1.5 - 1e-9)
    assert at_contact[1] == pytest.approx(0.1, abs=5e-5)
    assert at_contact[2] == pytest.approx(0.9, abs=5e-3)
    assert states[-1][2] == pytest.approx(0.0, abs=1e-9)


def test_an_unreachable_strike_goes_to_the_nearest_reachable_state_with_a_warning():
    controller = BatController(CONFIG)
    plan = BatPlan(mode=STRIKE, strike_time=0.2, strike_angle=0.4, strike_rate=1.0)
    warning = controller.set_plan(plan, 0.0, -0.3, 0.0)
    assert "cannot be reached" in warning and "nearest reachable" in warning
    assert controller.warning == warning
    assert _within_limits(controller.command(0.1, -0.3, 0.0))


@pytest.mark.parametrize("plan, words", [
    (BatPlan(mode="swing"), "unknown mode"),
    (BatPlan(mode=STRIKE, strike_time=math.nan, strike_angle=0.1, strike_rate=0.0),
     "non-finite"),
    (BatPlan(mode=STRIKE, strike_time=2.0, strike_angle=0.1, strike_rate=math.inf),
     "non-finite"),
    (BatPlan(mode=STRIKE, strike_time=2.0, strike_angle=0.8, strike_rate=0.0),
     "outside the joint's range"),
    (BatPlan(mode=STRIKE, strike_time=2.0, strike_angle=0.1, strike_rate=-1.5),
     "outside the joint's range"),
    (BatPlan(mode=STRIKE, strike_time=0.5, strike_angle=0.1, strike_rate=0.5), "stale"),
    (BatPlan(mode=SINUSOID, amplitude=0.7, frequency=0.2), "outside the joint's limits"),
    (BatPlan(mode=SINUSOID, amplitude=0.5, frequency=2.5), "outside the joint's limits"),
    (BatPlan(mode=SINUSOID, amplitude=math.nan, frequency=0.2), "non-finite"),
    (BatPlan(mode=SINUSOID, amplitude=0.3, frequency=0.2, end_time=math.nan), "non-finite"),
    (BatPlan(mode=SINUSOID, amplitude=None, frequency=0.2), "malformed"),
])
def test_refused_plans_warn_once_and_hold(plan, words):
    controller = BatController(CONFIG)
    joint = JointFollower(CONFIG, 0.1, 0.4)
    warning = controller.set_plan(plan, 1.0, joint.theta, joint.rate)
    assert warning is not None and words in warning and warning.endswith("holding")
    states = _run(controller, joint, 1.0, 1.5)
    rest = 0.1 + 0.4 ** 2 / (2 * CONFIG.acceleration_limit)
    assert states[-1][1] == pytest.approx(rest, abs=1e-6)
    assert states[-1][2] == pytest.approx(0.0, abs=1e-9)
    # A good plan afterwards clears the warning.
    assert controller.set_plan(BatPlan(mode=HOLD), 1.5, joint.theta, joint.rate) is None
    assert controller.warning is None


def test_a_strike_due_just_now_within_stale_after_is_taken_as_due_now():
    controller = BatController(CONFIG, stale_after=0.1)
    plan = BatPlan(mode=STRIKE, strike_time=0.95, strike_angle=0.1, strike_rate=0.5)
    warning = controller.set_plan(plan, 1.0, 0.0, 0.0)
    assert "cannot be reached" in warning
    assert controller.command(1.5, 0.0, 0.0) == (0.0, 0.0)


ANY_FLOAT = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                      st.floats(-3.0, 3.0), st.sampled_from([0.0, math.pi / 6, -math.pi / 6]))
TIMES = st.one_of(st.floats(-5.0, 20.0), st.floats(allow_nan=True, allow_infinity=True))
PLANS = st.builds(
    BatPlan,
    mode=st.one_of(st.sampled_from([HOLD, SINUSOID, STRIKE]), st.text(max_size=5)),
    amplitude=ANY_FLOAT, frequency=ANY_FLOAT, start_time=TIMES, end_time=TIMES,
    strike_time=TIMES, strike_angle=ANY_FLOAT, strike_rate=ANY_FLOAT)


@settings(max_examples=200, deadline=None)
@pytest.mark.timeout(600)  # hypothesis on a loaded machine
@given(plans=st.lists(st.tuples(PLANS, st.floats(0.0, 10.0)), min_size=1, max_size=4),
       theta=ANY_FLOAT, rate=ANY_FLOAT, times=st.lists(TIMES, min_size=1, max_size=20))
def test_no_plan_makes_a_command_leave_the_limits(plans, theta, rate, times):
    controller = BatController(CONFIG)
    for plan, now in plans:
        warning = controller.set_plan(plan, now, theta, rate)
        assert warning is None or isinstance(warning, str)
        for t in [now] + times:
            assert _within_limits(controller.command(t, theta, rate))


@settings(max_examples=40, deadline=None)
@pytest.mark.timeout(600)
@given(plan=PLANS, start=st.tuples(st.floats(-0.6, 0.6), st.floats(-1.2, 1.2)))
def test_the_arm_on_fuzzed_plans_moves_within_its_limits_and_consistently(plan, start):
    """Through the world's arm: every command within the limits, and the commands of one plan
    (after the first period) never ask for a rate change above the acceleration limit."""
    controller = BatController(CONFIG)
    joint = JointFollower(CONFIG, *start)
    now = float(np.clip(plan.start_time if math.isfinite(plan.start_time) else 0.0, 0, 5))
    controller.set_plan(plan, now, joint.theta, joint.rate)
    states = _run(controller, joint, now, now + 1.0)
    rates = np.array([controller.command(t, 0.0, 0.0)[1] for t, _, _ in states])
    assert np.all(np.abs(np.diff(rates)) <= CONFIG.acceleration_limit * PERIOD + 1e-9)


def test_preview_is_what_the_commands_will_be():
    controller = BatController(CONFIG)
    assert len(controller.preview(0.0, 1.0, 0.1)[0]) == 0  # no plan yet
    plan = BatPlan(mode=STRIKE, strike_time=1.0, strike_angle=0.2, strike_rate=0.5)
    controller.set_plan(plan, 0.0, 0.0, 0.0)
    times, angles, rates = controller.preview(0.0, 2.0, 0.05)
    assert times[0] == 0.0 and times[-1] == pytest.approx(2.0) and len(times) == 41
    for t, theta in zip(times, angles):
        assert controller.command(t, 0.0, 0.0)[0] == pytest.approx(theta)
    assert angles[20] == pytest.approx(0.2) and rates[20] == pytest.approx(0.5)
    assert all(_within_limits(s) for s in zip(angles, rates))


def test_a_sinusoid_started_too_long_ago_to_resolve_its_phase_is_refused():
    # Found by the fuzzer: t - start_time of a start 1.4e14 s off moves in steps of 0.03 s,
    # and the rate setpoint jumped by more than the acceleration limit allows in one period.
    controller = BatController(CONFIG)
    plan = BatPlan(mode=SINUSOID, amplitude=-math.pi / 6, frequency=1.5, start_time=1.35e14,
                   end_time=6.0)
    assert "from now" in controller.set_plan(plan, 5.0, 0.0, 0.0)
    plan = BatPlan(mode=SINUSOID, amplitude=math.pi / 6, frequency=1.5, start_time=1.7e9,
                   end_time=math.inf)
    assert controller.set_plan(plan, 1.7e9 + 3.0, 0.0, 0.0) is None  # a wall clock's times


def test_a_time_so_far_off_that_the_plan_overflows_holds():
    # Found by the fuzzer: sin(omega (t - start)) of an overflowing phase raised.
    controller = BatController(CONFIG)
    controller.set_plan(BatPlan(mode=SINUSOID, amplitude=0.0, frequency=2.0, end_time=1.0),
                        0.0, 0.0, 0.0)
    assert _within_limits(controller.command(-8.98846567431158e307, 0.1, 0.0))
    assert "no setpoint" in controller.warning
    controller.set_plan(BatPlan(mode=STRIKE, strike_time=2.0, strike_angle=0.1,
                                strike_rate=0.5), 0.0, 0.0, 0.0)
    assert _within_limits(controller.command(1e308, 0.1, 0.0))
