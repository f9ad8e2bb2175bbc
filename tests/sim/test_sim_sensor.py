"""The FT300 model: tare, frames, noise, and the reading against the contact forces on the tool."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from helpers.sim import nominal_scene, pin_model, pin_tool0_in_base, vertical_path

from dmpctl import scenario
from dmpctl.drivers.sim import SimDriver
from dmpctl.sim import scene as S
from dmpctl.sim.errors import SimErrors
from dmpctl.sim.sensor import STREAM_RESOLUTION, FtSensor


def test_tared_reading_is_zero_at_rest_in_any_orientation() -> None:
    sc = S.Scene()
    ft = FtSensor(sc)
    raw_weight = []
    rng = np.random.default_rng(3)
    for _ in range(6):
        sc.set_joints(
            S.Q_REF + rng.uniform(-1.0, 1.0, 6)
        )  # wrist tilted: gravity in the sensor frame changes
        assert np.abs(ft.true_sensor()).max() < 1e-9
        raw_weight.append(np.linalg.norm(sc.data.sensordata[:3]))
    # the untared sensor carries the tool's weight, whatever the orientation
    assert np.allclose(raw_weight, scenario.TOOL_MASS * 9.81, atol=1e-9)


def test_sensor_frame_is_tool0_turned_by_ft_yaw() -> None:
    sc = S.Scene()
    ft = FtSensor(sc)
    q = S.Q_REF - 0.2
    sc.set_joints(q)
    expect = pin_tool0_in_base(pin_model(), q).rotation @ pin.utils.rotate("z", scenario.FT_YAW)
    assert np.abs(ft.rotation_base() - expect).max() < 1e-9
    w = np.array([1.0, 2.0, 3.0, 0.1, 0.2, 0.3])
    wb = ft.to_base(w)
    assert np.allclose(wb[:3], expect @ w[:3]) and np.allclose(wb[3:], expect @ w[3:])


def _hold(drv: SimDriver, path: tuple[np.ndarray, np.ndarray], q_end: np.ndarray | None = None) -> np.ndarray:
    """Follow ``path``, then hold its end (or ``q_end``) until settled; the held command."""
    qs, qds = path
    drv.reset(qs[0])
    for q, qd in zip(qs, qds, strict=True):
        drv.servo(q, qd)
    target = qs[-1] if q_end is None else q_end
    for _ in range(60):  # let it settle: quasi-static, so m·a of the tool is negligible
        drv.servo(target, np.zeros(6))
    return target


def _contact_wrench_sensor(drv: SimDriver) -> np.ndarray:
    """Σ contact wrench on the tool now (mj_contactForce), in the sensor frame about its origin."""
    sc = drv.scene
    cw = sc.tool_contact_wrench_world(sc.data.site_xpos[sc.ids.ft_site])
    R_ws = sc.data.site_xmat[sc.ids.ft_site].reshape(3, 3)
    return np.concatenate([R_ws.T @ cw[:3], R_ws.T @ cw[3:]])


def _recording_truth(drv: SimDriver) -> list[np.ndarray]:
    """Make the sensor also log the independent contact truth at every physics step it accumulates."""
    truth: list[np.ndarray] = []
    accumulate = drv.sensor.accumulate

    def logged() -> None:
        truth.append(_contact_wrench_sensor(drv))
        accumulate()

    drv.sensor.accumulate = logged  # type: ignore[method-assign]
    return truth


def test_sensor_equals_summed_contact_forces() -> None:
    """Tared wrench = Σ contact wrench on the tool (mj_contactForce), per instant and per 100 Hz message.

    Tolerance 2 mN and 0.2 mN·m at rest: what is left is m·a of the 0.35 kg tool while it settles; the
    message is the mean of the period's ten 1 ms instants, rounded like the FT300's stream (0.01 N, 1 mN·m).
    Three contact states: flat end pressed on the top, peg on the chamfer, peg pushed against the wall.
    """
    drv = SimDriver(force_limit_n=1e9)
    sc = drv.scene
    inside = vertical_path((0.0, 0.0), 0.01, -0.012)
    q_push = S.solve_tip_ik(
        nominal_scene(), scenario.TAUGHT_HOLE_TOP + [0.0015, 0.0, -0.012], q_seed=inside[0][-1]
    )
    cases = [
        (vertical_path((0.0, 0.012), 0.005, -0.0008), None),
        (vertical_path((0.0016, 0.0), 0.005, -0.0012), None),
        (inside, q_push),
    ]
    for path, q_end in cases:
        held = _hold(drv, path, q_end)
        assert sc.tool_in_contact()
        contact = _contact_wrench_sensor(drv)
        tared = drv.sensor.true_sensor()
        assert np.linalg.norm(contact[:3]) > 5.0
        assert np.abs(tared[:3] - contact[:3]).max() < 2e-3, (tared, contact)
        assert np.abs(tared[3:] - contact[3:]).max() < 2e-4
        # one more period, logging the truth of each of its physics steps
        truth = _recording_truth(drv)
        drv.servo(held, np.zeros(6))  # the same command held one period more
        assert len(truth) == 10
        mean = np.mean(truth, axis=0)
        message = drv.wrench_sensor()
        assert np.abs(message[:3] - mean[:3]).max() < 0.005 + 2e-3  # half a stream count + m·a
        assert np.abs(message[3:] - mean[3:]).max() < 0.0005 + 2e-4
        assert np.allclose(message / STREAM_RESOLUTION, np.round(message / STREAM_RESOLUTION), atol=1e-9)
        # no calibration error here: the nominal rotation the driver uses is the true one
        assert np.allclose(drv.wrench_base(), drv.wrench_base_true(), atol=1e-9)


#: Presses of the flat peg end on the rim's edge (radius, direction from the hole axis) where the 2 ms
#: contact of the earlier scene rang: 1 ms samples of 2 and 108 N in a 55 N press.
RIM_EDGE_PRESSES = ((2.1e-3, 301.7), (2.5e-3, 211.7), (2.5e-3, 291.7))


@pytest.mark.parametrize(("radius", "angle_deg"), RIM_EDGE_PRESSES)
def test_a_static_press_on_the_rim_reads_steady(radius: float, angle_deg: float) -> None:
    """200 messages (2 s) of a static ~55 N press, default sensor noise: within 1 N (std) of their trend.

    The trend (about −2 N/s) is the peg creeping outwards on the edge under MuJoCo's soft friction; what the
    test is about is what is left around it: no 1 ms dropouts and doublings (the earlier scene's 14 N std).
    """
    drv = SimDriver(SimErrors.none().with_(force_noise_n=0.1, torque_noise_nm=0.005), force_limit_n=1e9)
    a = np.radians(angle_deg)
    qs, qds = vertical_path((radius * np.cos(a), radius * np.sin(a)), 0.003, -0.0025, speed=0.01)
    _hold(drv, (qs, qds))
    assert drv.insertion_depth() < 0.5e-3  # still on the rim: it did not slip in
    readings = []
    for _ in range(200):
        drv.servo(qs[-1], np.zeros(6))
        readings.append(np.linalg.norm(drv.wrench_base()[:3]))
    readings = np.array(readings)
    assert readings.mean() > 40.0
    k = np.arange(len(readings))
    residual = readings - np.polyval(np.polyfit(k, readings, 1), k)
    assert residual.std() < 1.0, (readings.mean(), residual.std(), readings.min(), readings.max())
    assert np.abs(np.diff(readings)).max() < 2.0


def test_wrench_base_is_rotated_with_the_nominal_kinematics() -> None:
    """On a robot with calibration error the controller's rotation (nominal FK of the encoders) is not the
    true one: wrench_base = R_nominal(q) · message, with R_nominal from Pinocchio, not from the scene."""
    drv = SimDriver(SimErrors(seed=3, hole_estimate_mm=0.0, force_noise_n=0.0, torque_noise_nm=0.0),
                    force_limit_n=1e9)  # fmt: skip
    path = vertical_path((0.0, 0.012), 0.005, -0.0008)
    _hold(drv, path)
    message = drv.wrench_sensor()
    assert np.linalg.norm(message[:3]) > 1.0
    R_nom = pin_tool0_in_base(pin_model(), drv.joint_positions()).rotation @ pin.utils.rotate(
        "z", scenario.FT_YAW
    )
    expect = np.concatenate([R_nom @ message[:3], R_nom @ message[3:]])
    assert np.allclose(drv.wrench_base(), expect, atol=1e-9)
    # … which differs from the truth by the calibration's rotation of the sensor (about a degree)
    angle = np.arccos(np.clip((np.trace(R_nom.T @ drv.sensor.rotation_base()) - 1) / 2, -1, 1))
    assert 0.05 < np.degrees(angle) < 5.0
    assert not np.allclose(drv.wrench_base(), drv.wrench_base_true(), atol=1e-3)


def test_noise_is_seeded_gaussian_and_shared_by_both_frames() -> None:
    errors = SimErrors.none().with_(force_noise_n=0.5, torque_noise_nm=0.02)
    drv = SimDriver(errors, seed=11)
    hold = drv.joint_positions()
    samples_s, samples_b = [], []
    for _ in range(1500):
        drv.servo(hold, np.zeros(6))
        samples_s.append(drv.wrench_sensor())
        samples_b.append(drv.wrench_base())
        assert np.array_equal(drv.wrench_sensor(), samples_s[-1])  # one message per period
    s = np.array(samples_s)
    b = np.array(samples_b)
    R = drv.sensor.rotation_base()
    assert np.allclose(b[:, :3], s[:, :3] @ R.T) and np.allclose(b[:, 3:], s[:, 3:] @ R.T)
    # std within 8 % (the estimate's standard error at n = 1500 is 1.8 %), mean within 4 sigma/sqrt(n)
    assert np.allclose(s[:, :3].std(axis=0), 0.5, rtol=0.08)
    assert np.allclose(s[:, 3:].std(axis=0), 0.02, rtol=0.08)
    assert np.all(np.abs(s[:, :3].mean(axis=0)) < 4 * 0.5 / np.sqrt(1500))
    # white: neighbouring messages are uncorrelated (|r| < 4/sqrt(n))
    r = [np.corrcoef(s[:-1, i], s[1:, i])[0, 1] for i in range(6)]
    assert np.all(np.abs(r) < 4 / np.sqrt(1500))
    # a second driver with the same seeds reproduces the stream; another run seed does not
    again = SimDriver(errors, seed=11)
    other = SimDriver(errors, seed=12)
    again.servo(hold, np.zeros(6))
    other.servo(hold, np.zeros(6))
    assert np.array_equal(again.wrench_sensor(), s[0])
    assert not np.allclose(other.wrench_sensor(), s[0])


def test_bias_and_drift_are_the_robots_and_the_episodes() -> None:
    errors = SimErrors.none(seed=5).with_(force_noise_n=0.05, force_bias_n=2.0, force_drift_n_per_s=0.2)
    drv = SimDriver(errors, seed=3)
    hold = drv.joint_positions()
    t, w = [], []
    for _ in range(300):
        drv.servo(hold, np.zeros(6))
        t.append(drv.time)
        w.append(drv.wrench_sensor())
    t, w = np.array(t), np.array(w)
    bias, drift = errors.sensor_bias(), errors.sensor_drift(3)
    assert np.abs(bias[:3]).max() > 0.5 and np.abs(drift[:3]).max() > 0.05  # drawn, not zero
    A = np.column_stack([np.ones_like(t), t])
    fit = np.linalg.lstsq(A, w, rcond=None)[0]  # offset and slope per channel
    assert np.allclose(fit[0, :3], bias[:3], atol=0.03) and np.allclose(fit[1, :3], drift[:3], atol=0.03)
    assert np.allclose(fit[0, 3:], bias[3:], atol=0.003)
    # the bias belongs to the robot (every episode), the drift to the episode
    assert np.array_equal(SimErrors.none(seed=5).with_(force_bias_n=2.0).sensor_bias(), bias)
    assert not np.allclose(errors.sensor_drift(4), drift)
