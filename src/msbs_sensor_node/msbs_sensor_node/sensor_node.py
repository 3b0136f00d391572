"""
Sensor node: the plant's clean measurements in, what the CCDs and current sensors report out.

Subscribes ``msbs/plant/measurement`` and publishes ``msbs/sensor/measurement`` (both
``msbs_interfaces/Measurement``, reliable, keep-last 100) from the subscription callback, with
the input's header stamp and ``step``: in lockstep the sensor adds no step of its own. The model
is :class:`msbs_core.sensor.SensorModel`; every model parameter is a ROS parameter (names of
:func:`msbs_core.sensor.params_to_flat`), settable while running; names, ranges and
descriptions are :data:`msbs_core.sensor_params.SENSOR_NODE_PARAMETERS`. See ``docs/sensor.md``.
Messages are read and packed by the wire layer (:mod:`msbs_ros_common.wire`): the output
takes its values from the core's :class:`~msbs_core.sensor.SensorReading` and its header from
the input, by field name. ``record_batch_steps`` (read-only, default 20): every measurement
also goes to the sensor's record tap on ``msbs/record/sensor_node``
(:mod:`msbs_ros_common.record_tap`), the way it reaches the recorder.
"""

import math
import sys

from msbs_core.sensor import (
    SensorModel, SensorParameterError, SensorReading, params_from_flat, sample_ratio)
from msbs_core.sensor_params import SENSOR_NODE_PARAMETERS
from msbs_interfaces.msg import Measurement
from msbs_ros_common.affinity import declare_cpu_affinity
from msbs_ros_common.node_main import run_node
from msbs_ros_common.parameters import declare_parameters, ParameterValueError, rejection
from msbs_ros_common.priority import declare_realtime_priority
from msbs_ros_common.qos import declare_wait_for_reader, LOOP_QOS, PUBLISHER_QOS, ReaderGate
from msbs_ros_common.record_tap import record_tap
from msbs_ros_common.stamps import time_to_seconds
from msbs_ros_common.wire import installed
from rclpy.node import Node
from rcl_interfaces.msg import SetParametersResult

__all__ = ['SensorNode', 'main']

INPUT_TOPIC = 'msbs/plant/measurement'
OUTPUT_TOPIC = 'msbs/sensor/measurement'
QUEUE_DEPTH = 100


class SensorNode(Node):
    """Apply the sensor model to every clean measurement of the plant."""

    def __init__(self, **kwargs):
        super().__init__('sensor_node', **kwargs)
        self._specs = declare_parameters(self, SENSOR_NODE_PARAMETERS)
        declare_realtime_priority(self)
        declare_cpu_affinity(self)
        declare_wait_for_reader(self)
        control_period = self.get_parameter('control_period').value
        # the sensor model's parameters (not the loop's period, not the record tap's)
        self._names = tuple(name for name in self._specs
                            if name not in ('control_period', 'record_batch_steps'))
        params = self._params_from_node()
        self._model = SensorModel(params, control_period=control_period)
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        layout = installed().layout('msbs_interfaces/msg/Measurement')
        self._read = layout.unpacker()
        # the values from the reading, the header (and anything else) from the input
        self._pack = layout.packer(SensorReading, layout.record)
        self._publisher = self.create_publisher(Measurement, OUTPUT_TOPIC, PUBLISHER_QOS)
        self.tap = record_tap(self, (OUTPUT_TOPIC,))
        self._reader = ReaderGate(self, (self._publisher,), tap=self.tap)
        self.create_subscription(Measurement, INPUT_TOPIC, self._on_measurement, LOOP_QOS,
                                 raw=True)
        self.get_logger().info(
            'sensor model: effective pitch %.3g m, %d control steps per sample, latency %d '
            'samples, seed %d' % (params.effective_pitch, sample_ratio(params, control_period),
                                  params.latency_samples, params.seed))

    @property
    def model(self) -> SensorModel:
        """Return the sensor model in use."""
        return self._model

    def _params_from_node(self, overrides=None):
        values = {name: self.get_parameter(name).value for name in self._names}
        values.update(overrides or {})
        return params_from_flat(values)

    def _validate_parameters(self, parameters):
        refused = rejection(self._specs, parameters)
        if refused is not None:
            return refused
        overrides = {p.name: p.value for p in parameters if p.name in self._names}
        if not overrides:
            return SetParametersResult(successful=True)
        try:
            candidate = self._params_from_node(overrides)
            sample_ratio(candidate, self._model.control_period)
        except SensorParameterError as error:
            return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, parameters):
        if not any(p.name in self._names for p in parameters):
            return
        params = self._params_from_node()
        self._model.update_params(params)
        self.get_logger().info('sensor parameters updated: %s' % ', '.join(
            '%s=%r' % (p.name, p.value) for p in parameters))

    def _on_measurement(self, data):
        # CDR bytes in and out (raw subscription, serialized publish; msbs_ros_common.wire)
        if not self._reader:
            return                          # the lockstep plant offers the step again
        clean = self._read(data)
        step = clean.step
        last = self._model.last_step
        if last is not None and step < last:
            self.get_logger().warning(
                'input step %d after step %d: the plant restarted, resetting the sensor model'
                % (step, last))
            self._model.reset()
        stamp = clean.header.stamp
        reading = self._model.sample(
            step, time_to_seconds(stamp.sec, stamp.nanosec),
            clean.z_front if clean.z_front_valid else math.nan,
            clean.z_rear if clean.z_rear_valid else math.nan,
            clean.current_front if clean.current_front_valid else math.nan,
            clean.current_rear if clean.current_rear_valid else math.nan)
        measurement = self._pack(reading, clean)
        self._publisher.publish(measurement)
        tap = self.tap
        tap.add(0, measurement)
        tap.end_step()

    def flush_batches(self):
        """Publish the record tap not yet full (before the node stops)."""
        self.tap.flush()


def main(args=None):
    """Run the sensor node until shutdown; exit code 1 on an invalid parameter."""
    return run_node(SensorNode, args, name='sensor_node',
                    fatal=(SensorParameterError, ParameterValueError))


if __name__ == '__main__':
    sys.exit(main())
