"""
Controller node: sensor measurements in, coil voltage commands and controller status out.

Thin ROS shell around :class:`msbs_core.control.controller.Controller`. Subscribes
``msbs/sensor/measurement`` and, from the subscription callback (lockstep: one command per
measurement), publishes ``msbs/controller/command`` with the stamp and step of the measurement
it answers, and ``msbs/controller/status``. A repeated step (the plant re-publishes step 0 at
start-up) is answered with the same command without advancing the controller; a step that goes
backwards (plant reset) restarts the controller.

Parameters (all validated in the on-set callback, applied in the post-set callback):
``strategy`` (pid | feedback_decoupling | geometric), the gains ``pid.*``, ``geometric.*``,
``feedback_decoupling.*``, ``current_loop.*``, ``setpoint.front`` / ``setpoint.rear`` [m],
``max_measurement_age`` [s]; read-only: ``params_file``, ``model_mismatch.*`` (factors on the
controller's model), ``estimator.*``, ``record_batch_steps`` (default 20; every command and
status also goes to the controller's record tap on ``msbs/record/controller_node``,
:mod:`msbs_ros_common.record_tap`, the way they reach the recorder).
Messages are read and packed by the wire layer (:mod:`msbs_ros_common.wire`): the command and
the status take their values by field name from the core's
:class:`~msbs_core.control.controller.ControlReport`, the node's :class:`StatusLabels` and the
measurement they answer (header and step).
Names, types, ranges and descriptions are
:data:`msbs_core.node_parameters.CONTROLLER_NODE_PARAMETERS`.
See ``docs/control.md``.
"""

import sys
from typing import NamedTuple, Tuple

from msbs_core.control.controller import (
    ControlReport, Controller, ControllerStepError, ERRORS, EstimatorSettings, SetpointError)
from msbs_core.control.gains import default_gains, GainError
from msbs_core.node_parameters import (
    CONTROLLER_NODE_PARAMETERS, DEFAULT_STRATEGY, GAIN_GROUPS, MISMATCH_NAMES)
from msbs_core.params import default_params_path, load_params
from msbs_interfaces.msg import ControllerStatus, Measurement, VoltageCommand
from msbs_ros_common.affinity import declare_cpu_affinity
from msbs_ros_common.node_main import run_node
from msbs_ros_common.parameters import declare_parameters, rejection
from msbs_ros_common.priority import declare_realtime_priority
from msbs_ros_common.qos import declare_wait_for_reader, LOOP_QOS, PUBLISHER_QOS, ReaderGate
from msbs_ros_common.record_tap import record_tap
from msbs_ros_common.stamps import NS_PER_S, ns_from_seconds, time_to_seconds
from msbs_ros_common.wire import installed
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock_type import ClockType
from rclpy.node import Node
from rclpy.time import Time
from rosgraph_msgs.msg import Clock

__all__ = ['ControllerNode', 'DEFAULT_STRATEGY', 'StatusLabels', 'main']

#: The controller's recorded topics, in the order of their index in its record tap.
TAPPED_TOPICS = ('msbs/controller/command', 'msbs/controller/status')


class StatusLabels(NamedTuple):
    """The fields of a ControllerStatus that change only at a switch: names and its time."""

    #: Active strategy.
    strategy: str
    #: The last switch's outgoing strategy ('' before the first).
    previous_strategy: str
    #: ``builtin_interfaces/Time`` record of the last switch request (zero if none).
    last_switch_stamp: tuple
    #: Names and units of the strategy's errors.
    error_names: Tuple[str, ...]
    error_units: Tuple[str, ...]


#: The node clock's type under use_sim_time (an enum member looked up once, not per /clock).
_ROS_TIME = ClockType.ROS_TIME


class ControllerNode(Node):
    """ROS node wrapping :class:`msbs_core.control.controller.Controller`."""

    def __init__(self, **kwargs):
        """Declare the parameters, build the controller, create the topics."""
        super().__init__('controller_node', **kwargs)
        self._specs = declare_parameters(self, CONTROLLER_NODE_PARAMETERS)
        declare_realtime_priority(self)
        declare_cpu_affinity(self)
        declare_wait_for_reader(self)
        self._controller = self._build_controller()
        self._switches_logged = 0
        self._last_stamp = 0.0
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        messages = installed()
        measurement = messages.layout('msbs_interfaces/msg/Measurement')
        self._read_measurement = measurement.unpacker()
        self._clock_ns = messages.layout('rosgraph_msgs/msg/Clock').stamp_reader()
        self._msg_time = messages.record('builtin_interfaces/msg/Time')
        # header and step from the measurement answered, the values from the report; no NaN
        # leaves the node: a quantity that does not apply (current demand under
        # feedback_decoupling, errors in the fail-safe) is published as 0.0
        self._pack_command = messages.layout('msbs_interfaces/msg/VoltageCommand').packer(
            measurement.record, ControlReport)
        self._pack_status = messages.layout('msbs_interfaces/msg/ControllerStatus').packer(
            measurement.record, StatusLabels, ControlReport, finite=True)
        self.tap = record_tap(self, TAPPED_TOPICS)
        self.command_pub = self.create_publisher(VoltageCommand, 'msbs/controller/command',
                                                 PUBLISHER_QOS)
        self.status_pub = self.create_publisher(ControllerStatus, 'msbs/controller/status',
                                                PUBLISHER_QOS)
        self._reader = ReaderGate(self, (self.command_pub, self.status_pub), tap=self.tap)
        self._switch = None                 # the last status's switch, and its labels
        self._labels = None
        self._sim_now = None
        self._clock_time = self._clock_synced = None    # (sec, nanosec) of /clock
        self._ros_clock = super().get_clock()
        self._clock_sub = None
        self._use_sim_time = False
        self._serve_sim_time(bool(self._value('use_sim_time')))
        self.create_subscription(Measurement, 'msbs/sensor/measurement', self._on_measurement,
                                 LOOP_QOS, raw=True)
        self.get_logger().info(f'controller ready, strategy {self._controller.strategy}')

    # ------------------------------------------------------------------ build
    def _value(self, name):
        return self.get_parameter(name).value

    def _gains_from_parameters(self, overrides=None):
        gains = default_gains()
        overrides = overrides or {}
        for group in GAIN_GROUPS:
            changes = {}
            for key in gains.to_flat():
                if key.startswith(group + '.'):
                    changes[key.split('.', 1)[1]] = overrides.get(key, self._value(key))
            gains = gains.with_strategy_gains(group, changes)
        return gains

    def _build_controller(self) -> Controller:
        path = self._value('params_file') or str(default_params_path())
        params = load_params(path)
        factors = {name: self._value(f'model_mismatch.{name}') for name in MISMATCH_NAMES}
        if any(value != 1.0 for value in factors.values()):
            params = params.mismatched(**factors)
            self.get_logger().info(f'controller model mismatched: {factors}')
        settings = EstimatorSettings(
            **{name: self._value(f'estimator.{name}') for name in EstimatorSettings._fields})
        return Controller(
            params, strategy=self._value('strategy'), gains=self._gains_from_parameters(),
            setpoints=(self._value('setpoint.front'), self._value('setpoint.rear')),
            max_measurement_age=self._value('max_measurement_age'), estimator=settings)

    # ------------------------------------------------------------------ parameters
    def _validate_parameters(self, parameters):
        """Reject invalid values (on-set callback); nothing is applied here."""
        # rclpy stamps the parameter event of an accepted change with the node's clock
        # after this callback (a pre-set callback would not do: rclpy joins the lists of
        # all of them, and the record tap has one)
        self._sync_clock()
        refused = rejection(self._specs, parameters)
        if refused is not None:
            return refused
        changes = {p.name: p.value for p in parameters}
        try:
            self._gains_from_parameters(changes)
        except GainError as error:
            return SetParametersResult(successful=False, reason=str(error))
        if 'setpoint.front' in changes or 'setpoint.rear' in changes:
            front = changes.get('setpoint.front', self._value('setpoint.front'))
            rear = changes.get('setpoint.rear', self._value('setpoint.rear'))
            if abs(front - rear) >= self._controller.length:
                return SetParametersResult(successful=False,
                                           reason=f'setpoints {(front, rear)} impossible')
        return SetParametersResult(successful=True)

    def _apply_parameters(self, parameters):
        """Apply accepted values (post-set callback)."""
        names = {p.name for p in parameters}
        ctrl = self._controller
        if 'use_sim_time' in names:
            self._serve_sim_time(bool(self._value('use_sim_time')))
        if names & {key for key in default_gains().to_flat()}:
            gains = self._gains_from_parameters()
            for group in GAIN_GROUPS:
                if any(name.startswith(group + '.') for name in names):
                    ctrl.set_gains(group, **getattr(gains, group).__dict__)
            self.get_logger().info(f'gains updated: {sorted(names)}')
        if names & {'setpoint.front', 'setpoint.rear'}:
            front, rear = self._value('setpoint.front'), self._value('setpoint.rear')
            try:
                ctrl.set_setpoints(front, rear)
            except SetpointError as error:
                self.get_logger().error(f'setpoints not applied: {error}')
            else:
                self.get_logger().info(
                    f'setpoints: front {front * 1e3:+.3f} mm, rear {rear * 1e3:+.3f} mm '
                    f'(t = {self._last_stamp:.6f} s)')
        if 'max_measurement_age' in names:
            ctrl.set_max_measurement_age(self._value('max_measurement_age'))
        if 'strategy' in names:
            new = self._value('strategy')
            old = ctrl.strategy
            if ctrl.switch(new, self._last_stamp):
                self.get_logger().info(
                    f'strategy switch requested: {old} -> {new} (t = {self._last_stamp:.6f} s)')

    def _serve_sim_time(self, enabled: bool):
        """
        Follow /clock with one raw, reliable subscription while ``use_sim_time`` is true.

        Simulated time comes from /clock reliably (rclpy's TimeSource subscription is best
        effort): the plant publishes the /clock of a step before the sensor can answer its
        measurement, so the executor (arrival order) takes it before the measurement it
        stamps. That subscription also gives the node's ROS clock its time (:meth:`get_clock`),
        so the subscription rclpy's TimeSource makes for ``use_sim_time`` (a second take of every
        /clock, each deserialized into a Python message) is removed.
        """
        self._use_sim_time = enabled
        if not enabled:
            if self._clock_sub is not None:
                self.destroy_subscription(self._clock_sub)
            self._clock_sub = None
            self._sim_now = None
            self._clock_time = self._clock_synced = None
            return
        if self._clock_sub is None:
            self._clock_sub = self.create_subscription(Clock, '/clock', self._on_clock,
                                                       LOOP_QOS, raw=True)
        for subscription in list(self.subscriptions):
            if subscription.topic_name == '/clock' and subscription is not self._clock_sub:
                self.destroy_subscription(subscription)         # the TimeSource's

    # ------------------------------------------------------------------ loop
    def _on_clock(self, data):
        # the /clock's CDR bytes (a raw subscription): simulated time; the node's ROS clock is
        # set from it when read (get_clock, _sync_clock)
        sec, nanosec = divmod(self._clock_ns(data), NS_PER_S)
        self._clock_time = sec, nanosec
        self._sim_now = time_to_seconds(sec, nanosec)

    def _sync_clock(self):
        """Set the node's ROS clock to the latest /clock taken (once per new /clock)."""
        latest = self._clock_time
        if latest is not None and latest != self._clock_synced:
            sec, nanosec = latest
            self._ros_clock.set_ros_time_override(
                Time(nanoseconds=sec * NS_PER_S + nanosec, clock_type=_ROS_TIME))
            self._clock_synced = latest

    def get_clock(self):
        """
        Return the node's clock; under ``use_sim_time``, set to the latest /clock first.

        The /clock callback keeps the time only: setting rclpy's clock for every /clock cost
        more than the rest of that callback, and the node's clock is read here, and by rclpy
        for the stamp of a parameter event (set in the on-set callback, :meth:`_sync_clock`).
        """
        self._sync_clock()
        return super().get_clock()

    def _on_measurement(self, data):
        """Answer one measurement with one command and one status (lockstep)."""
        # CDR bytes in and out (raw subscription, serialized publish; msbs_ros_common.wire)
        if not self._reader:
            return                          # the lockstep plant offers the step again
        measurement = self._read_measurement(data)
        step, stamp = measurement.step, measurement.header.stamp
        t = time_to_seconds(stamp.sec, stamp.nanosec)
        self._last_stamp = t
        now = None
        if self._use_sim_time:
            now = self._sim_now if self._sim_now is not None \
                else self.get_clock().now().nanoseconds * 1e-9
        # Controller.answer: update's step, its outputs as a ControlReport
        y = (measurement.z_front, measurement.z_rear, measurement.current_front,
             measurement.current_rear)
        valid = (measurement.z_front_valid, measurement.z_rear_valid,
                 measurement.current_front_valid, measurement.current_rear_valid)
        try:
            report = self._controller.answer(step, t, y, valid, now=now)
        except ControllerStepError as error:
            self.get_logger().warn(f'{error}: the plant restarted, restarting the controller')
            self._controller = self._build_controller()
            self._switches_logged = 0
            report = self._controller.answer(step, t, y, valid, now=now)
        if report.switch_count != self._switches_logged:        # one SwitchRecord per switch
            self._log_switches(report, now, t)
        command = self._pack_command(measurement, report)
        self.command_pub.publish(command)
        tap = self.tap
        tap.add(0, command)
        switch = (report.strategy_code, report.previous_code, report.last_switch_time,
                  report.switch_count)
        if switch != self._switch:
            self._switch = switch
            self._labels = self._status_labels(report)
        status = self._pack_status(measurement, self._labels, report)
        self.status_pub.publish(status)
        tap.add(1, status)
        tap.end_step()

    def _log_switches(self, report, now, t):
        """Log each switch applied since the last one logged (one SwitchRecord each)."""
        switches = self._controller.switches
        for record in switches[self._switches_logged:]:
            self.get_logger().info(
                f'strategy switch {record.from_strategy} -> {record.to_strategy} applied '
                f'at step {record.step} (requested t = {record.t:.6f} s), voltage jump '
                f'[{record.voltage_jump[0]:+.2e}, {record.voltage_jump[1]:+.2e}] V '
                f'(measurements so far: {report.invalid_measurements} with a channel not '
                f'used, {report.stale_measurements} stale; clock '
                f'{"none" if now is None else f"{now:.6f} s"}, stamp {t:.6f} s)')
        self._switches_logged = len(switches)

    def flush_batches(self):
        """Publish the record tap not yet full (before a stop)."""
        self.tap.flush()

    def _status_labels(self, report) -> StatusLabels:
        """Return the status fields a switch changes, for ``report``'s strategy and switch."""
        names, units = ERRORS[report.strategy]
        sec, nanosec = divmod(ns_from_seconds(report.last_switch_time), NS_PER_S)
        return StatusLabels(strategy=report.strategy,
                            previous_strategy=report.previous_strategy,
                            last_switch_stamp=self._msg_time(sec, nanosec), error_names=names,
                            error_units=units)


def main(args=None):
    """Run the controller node."""
    return run_node(ControllerNode, args, name='controller_node', fatal=(ValueError,))


if __name__ == '__main__':
    sys.exit(main())
