"""
Bad messages on the loop topics: NaN, +-inf, 1e300, stale and future stamps.

A test publisher plays the upstream node of each node under test (one node per graph). No
non-finite value may leave a node: every float field of every command, truth and status is
checked, and every measurement value flagged valid. The plant holds (or clamps) and counts
rejected commands; the controller flags the measurement and predicts.
"""

import math

from msbs_core.control.controller import Controller
from msbs_core.params import load_params
from msbs_core.sensor_params import CHANNELS
from msbs_interfaces.msg import ControllerStatus, Measurement, PlantTruth, VoltageCommand
from msbs_ros_common.qos import LOOP_QOS, PUBLISHER_QOS
from msbs_ros_common.stamps import stamp_from_ns
import pytest
from rosgraph_msgs.msg import Clock

from fault_tools import IDEAL_SENSOR, non_finite_fields, wait_until  # noqa: I100

pytestmark = pytest.mark.graph

PARAMS = load_params()
DT_NS = int(round(PARAMS.timing.control_period * 1e9))
_OP = Controller(PARAMS).x_op
#: Equilibrium measurement (z_front, z_rear, I_front, I_rear).
EQUILIBRIUM = (float(_OP[0]), float(_OP[3]), float(_OP[2]), float(_OP[5]))

#: step -> (channel index, bad value) of the value faults.
VALUE_FAULTS = {40: (0, math.nan), 45: (1, math.inf), 50: (2, -math.inf), 55: (0, 1e300),
                60: (3, -1e300), 65: (1, -1e300)}
STALE_STEP, FUTURE_STEP = 80, 90
STEPS = 120


def _measurement(step, values, stamp_ns):
    m = Measurement(step=step, z_front=values[0], z_rear=values[1], current_front=values[2],
                    current_rear=values[3], z_front_valid=True, z_rear_valid=True,
                    current_front_valid=True, current_rear_valid=True)
    stamp_from_ns(stamp_ns, m.header.stamp)
    return m


@pytest.mark.parametrize('strategy', ['pid', 'geometric', 'feedback_decoupling'])
def test_controller_flags_bad_measurements_predicts_and_never_outputs_a_non_finite_value(
        graph, probe, strategy):
    commands = probe.collect(VoltageCommand, 'msbs/controller/command', PUBLISHER_QOS)
    status = probe.collect(ControllerStatus, 'msbs/controller/status', PUBLISHER_QOS)
    clock = probe.publisher(Clock, '/clock', PUBLISHER_QOS)
    measurements = probe.publisher(Measurement, 'msbs/sensor/measurement', LOOP_QOS)
    graph.start('controller_node', {'strategy': strategy, 'use_sim_time': True})
    probe.wait_for_subscribers(measurements)
    probe.wait_for_subscribers(clock)
    for step in range(STEPS):
        now = step * DT_NS
        clock.publish(Clock(clock=stamp_from_ns(now, Clock().clock)))
        values = list(EQUILIBRIUM)
        if step in VALUE_FAULTS:
            channel, bad = VALUE_FAULTS[step]
            values[channel] = bad
        stamp = now
        if step == STALE_STEP:
            stamp = now - 1_000_000_000
        elif step == FUTURE_STEP:
            stamp = now + 10_000_000_000
        measurements.publish(_measurement(step, values, max(stamp, 0)))
        wait_until(lambda: len(status) > 0 and status[-1].step == step, 10.0, graph,
                   f'the answer to step {step}')
    by_step = {s.step: s for s in status}
    assert sorted(by_step) == list(range(STEPS))
    assert sorted({c.step for c in commands}) == list(range(STEPS))
    for msg in list(commands) + list(status):
        assert not non_finite_fields(msg), (msg.step, non_finite_fields(msg))
    for step in VALUE_FAULTS:
        s = by_step[step]
        assert not s.measurement_valid, f'step {step} {VALUE_FAULTS[step]} not flagged'
        assert s.invalid_measurements > by_step[step - 1].invalid_measurements
        assert not s.failsafe_active, 'one bad channel: the estimator predicts it'
    assert by_step[STALE_STEP].stale_measurements > by_step[STALE_STEP - 1].stale_measurements
    assert by_step[STALE_STEP].failsafe_active
    future = by_step[FUTURE_STEP]
    assert not future.measurement_valid, 'a measurement from the future is not flagged'
    # after the faults the controller is back on the measurements, at equilibrium
    last = by_step[STEPS - 1]
    assert last.measurement_valid and not last.failsafe_active
    assert abs(last.z_cm_estimate) < 1e-4
    graph.assert_running()


def test_plant_rejects_non_finite_and_huge_commands_holds_the_previous_and_clamps(
        graph, probe):
    truth = probe.collect(PlantTruth, 'msbs/plant/truth', PUBLISHER_QOS)
    commands = probe.publisher(VoltageCommand, 'msbs/controller/command', LOOP_QOS)
    graph.start('plant_node', {'mode': 'lockstep', 'republish_period': 0.05})
    probe.wait_for_subscribers(commands)
    wait_until(lambda: truth, 30.0, graph, 'step 0')
    bias = (truth[0].voltage_front, truth[0].voltage_rear)
    bad = {5: (math.nan, bias[1]), 6: (bias[0], math.inf), 7: (-math.inf, -math.inf),
           8: (1e300, bias[1]), 9: (bias[0], -1e300)}
    clamp_step = 12
    for step in range(20):
        u = bad.get(step, bias)
        if step == clamp_step:
            u = (900.0, bias[1])  # below command_reject_voltage: saturates at v_max
        command = VoltageCommand(step=step, voltage_front=u[0], voltage_rear=u[1])
        # stamps are not trusted in lockstep: stale and future stamps change nothing
        stamp_from_ns({3: 0, 4: 10**15}.get(step, step * DT_NS), command.header.stamp)
        commands.publish(command)
        wait_until(lambda: truth[-1].step == step + 1, 10.0, graph, f'step {step + 1}')
    by_step = {t.step: t for t in truth}
    for t in truth:
        assert not non_finite_fields(t), (t.step, non_finite_fields(t))
        assert t.header.stamp.sec * 10**9 + t.header.stamp.nanosec == t.step * DT_NS
    assert by_step[20].commands_rejected == len(bad)
    for step in bad:  # the previous command (the bias) is held
        applied = by_step[step + 1]
        assert (applied.voltage_front, applied.voltage_rear) == pytest.approx(bias)
    clamped = by_step[clamp_step + 1]
    assert clamped.voltage_saturated_front
    assert clamped.voltage_front == pytest.approx(PARAMS.coils.v_max)


def test_sensor_flags_non_finite_and_impossible_inputs_and_reports_only_finite_valid_values(
        graph, probe):
    out = probe.collect(Measurement, 'msbs/sensor/measurement', PUBLISHER_QOS)
    clean = probe.publisher(Measurement, 'msbs/plant/measurement', LOOP_QOS)
    graph.start('sensor_node', {**IDEAL_SENSOR, 'latency_samples': 0})
    probe.wait_for_subscribers(clean)
    faults = {3: (0, math.nan), 4: (1, math.inf), 5: (2, -math.inf), 6: (3, 1e300),
              7: (0, -1e300)}
    for step in range(12):
        values = list(EQUILIBRIUM)
        if step in faults:
            channel, bad = faults[step]
            values[channel] = bad
        clean.publish(_measurement(step, values, step * DT_NS))
        wait_until(lambda: out and out[-1].step == step, 10.0, graph, f'step {step}')
    for m in out:
        for name in CHANNELS:
            value, valid = getattr(m, name), getattr(m, name + '_valid')
            assert not valid or math.isfinite(value), (m.step, name, value)
            # documented contract (docs/sensor.md): an invalid channel carries NaN
            assert valid or math.isnan(value)
    by_step = {m.step: m for m in out}
    for step, (channel, _) in faults.items():
        assert not getattr(by_step[step], CHANNELS[channel] + '_valid'), (step, CHANNELS[channel])
