import pytest

from server.controller import PIController


def simulate(pi, frames=600, speed=0.0, gain=2.0, drag=0.05, steering=0.0):
    """A first-order car: speed += gain*throttle - drag*speed per frame. Returns speeds."""
    speeds = []
    for _ in range(frames):
        throttle = pi.update(speed, steering)
        assert -1.0 <= throttle <= 1.0
        speed = max(0.0, speed + gain * throttle - drag * speed)
        speeds.append(speed)
    return speeds


def test_first_frame_matches_classic_drive_py():
    pi = PIController(9.0)
    # error 9 -> 0.1*9 + 0.002*9 = 0.918, as drive.py computes
    assert pi.update(0.0) == pytest.approx(0.918)
    assert pi.integral == pytest.approx(9.0)


def test_step_response_settles_at_the_set_speed():
    speeds = simulate(PIController(9.0))
    assert speeds[-1] == pytest.approx(9.0, abs=0.05)
    assert max(speeds) < 9.0 * 1.2  # bounded overshoot


def test_step_down_and_braking():
    pi = PIController(5.0)
    throttle = pi.update(20.0)
    assert throttle < 0  # too fast: brake
    speeds = simulate(pi, speed=20.0)
    assert speeds[-1] == pytest.approx(5.0, abs=0.05)


def test_output_is_clamped():
    pi = PIController(30.0, kp=1.0)
    assert pi.update(0.0) == 1.0
    pi = PIController(0.0, kp=1.0)
    assert pi.update(30.0) == -1.0


def test_anti_windup_stops_the_integral_while_saturated():
    pi = PIController(30.0)
    for _ in range(1000):  # a car stuck against a wall: full throttle, no speed
        assert pi.update(0.0) == 1.0
    assert pi.integral <= 30.0 * 2  # classic drive.py would hold 30000 here
    # once free, the car does not overshoot for hundreds of frames to unwind the integral
    speeds = simulate(pi, frames=800)
    assert max(speeds) < 30.0 * 1.25


def test_slowdown_with_steering():
    pi = PIController(10.0, slowdown=0.5)
    assert pi.target_mph(0.0) == 10.0
    assert pi.target_mph(1.0) == 5.0
    assert pi.target_mph(-3.0) == 5.0
    speeds = simulate(pi, steering=1.0)
    assert speeds[-1] == pytest.approx(5.0, abs=0.05)


def test_bad_values():
    with pytest.raises(ValueError):
        PIController(slowdown=2.0)
    assert PIController().update(float("nan")) == 0.0
