"""
Sensor node: the plant's clean measurements in, what the CCDs and current sensors report out.

Subscribes ``msbs/plant/measurement`` and publishes ``msbs/sensor/measurement`` (both
``msbs_interfaces/Measurement``, reliable, keep-last 100) from the subscription callback, with
the input's header stamp and ``step``: in lockstep the sensor adds no step of its own. The model
is :class:`msbs_core.sensor.SensorModel`; every model parameter is a ROS parameter (names of
:func:`msbs_core.sensor.params_to_flat`), settable while running. See ``docs/sensor.md``.
"""

import math
import sys

from msbs_core.sensor import (
    CHANNELS, SensorModel, SensorParameterError, SensorParams, STUCK_MODES,
    params_from_flat, params_to_flat, sample_ratio)
from msbs_interfaces.msg import Measurement
from msbs_ros_common.node_main import run_node
from msbs_ros_common.priority import declare_realtime_priority
from msbs_ros_common.qos import (
    declare_wait_for_reader, LOOP_QOS, PUBLISHER_QOS, ReaderGate)
from rclpy.node import Node
from rcl_interfaces.msg import (
    FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult)

__all__ = ['SensorNode', 'main']

INPUT_TOPIC = 'msbs/plant/measurement'
OUTPUT_TOPIC = 'msbs/sensor/measurement'
QUEUE_DEPTH = 100
DEFAULT_CONTROL_PERIOD = 0.5e-3

_CHANNEL_TEXT = {
    'z_front': ('front end position z_e1', 'm', 1.0),
    'z_rear': ('rear end position z_e5', 'm', 1.0),
    'current_front': ('front coil-pair current I_vf', 'A', 1.0e3),
    'current_rear': ('rear coil-pair current I_vb', 'A', 1.0e3),
}


def _float_range(low, high):
    return [FloatingPointRange(from_value=float(low), to_value=float(high), step=0.0)]


def _descriptors():
    """Return {parameter name: ParameterDescriptor} of every sensor model parameter."""
    table = {
        'pixel_size': ('CCD pixel pitch [m]; 0 = no position quantization', (0.0, 1e-3)),
        'optical_magnification': (
            'lateral optical magnification, image/object size [-]; effective pitch = '
            'pixel_size / optical_magnification', (1e-3, 1e3)),
        'position_noise_std': ('std of the Gaussian position noise per end [m]', (0.0, 1e-2)),
        'position_bias.front': ('offset added to the front end position [m]', (-1.0, 1.0)),
        'position_bias.rear': ('offset added to the rear end position [m]', (-1.0, 1.0)),
        'field_of_view.min': (
            'lower edge of the field of view [m] (< field_of_view.max); outside -> invalid',
            (-1.0, 1.0)),
        'field_of_view.max': (
            'upper edge of the field of view [m] (> field_of_view.min); outside -> invalid',
            (-1.0, 1.0)),
        'sample_period': (
            'sensor line period [s], an integer multiple of control_period; '
            'sample-and-hold in between', (1e-6, 10.0)),
        'latency_samples': ('output delay [sensor samples]', (0, 100)),
        'current_noise_std': ('std of the Gaussian current noise per coil pair [A]',
                              (0.0, 10.0)),
        'current_adc_bits': ('current ADC resolution [bits]; 0 = ideal converter', (0, 32)),
        'current_range': ('full span of the bipolar current ADC [A], input [-range/2, '
                          '+range/2)', (1e-3, 1e4)),
        'dropout_probability': (
            'probability a measurement is dropped (published with every flag invalid) [-]',
            (0.0, 1.0)),
        'seed': ('seed of the random streams [-]; a change re-seeds them', (0, 2 ** 63 - 1)),
    }
    for channel in CHANNELS:
        text, unit, bound = _CHANNEL_TEXT[channel]
        prefix = 'stuck_at.%s.' % channel
        table[prefix + 'mode'] = (
            'stuck-at fault of the %s: one of %s' % (text, ', '.join(STUCK_MODES)), None)
        table[prefix + 'start_time'] = (
            'simulated time the %s fault starts [s]' % text, (0.0, 1e6))
        table[prefix + 'value'] = (
            'value reported by a fixed %s fault [%s]' % (text, unit), (-bound, bound))
    descriptors = {}
    for name, (description, bounds) in table.items():
        descriptor = ParameterDescriptor(name=name, description=description)
        if name.endswith('.mode'):
            descriptor.additional_constraints = 'one of: %s' % ', '.join(STUCK_MODES)
        elif isinstance(bounds[0], int) and isinstance(bounds[1], int):
            descriptor.integer_range = [IntegerRange(
                from_value=bounds[0], to_value=bounds[1], step=1)]
        else:
            descriptor.floating_point_range = _float_range(*bounds)
        descriptors[name] = descriptor
    return descriptors


def _stamp_seconds(stamp):
    """Return a builtin_interfaces/Time as seconds [s]."""
    return stamp.sec + stamp.nanosec * 1e-9


class SensorNode(Node):
    """Apply the sensor model to every clean measurement of the plant."""

    def __init__(self, **kwargs):
        super().__init__('sensor_node', **kwargs)
        self.declare_parameter(
            'control_period', DEFAULT_CONTROL_PERIOD, ParameterDescriptor(
                description='control period of the loop [s] (the plant step)', read_only=True,
                floating_point_range=_float_range(1e-6, 1.0)))
        declare_realtime_priority(self)
        declare_wait_for_reader(self)
        control_period = self.get_parameter('control_period').value
        defaults = params_to_flat(SensorParams())
        self._names = tuple(defaults)
        for name, descriptor in _descriptors().items():
            self.declare_parameter(name, defaults[name], descriptor)
        params = self._params_from_node()
        self._model = SensorModel(params, control_period=control_period)
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self._publisher = self.create_publisher(Measurement, OUTPUT_TOPIC, PUBLISHER_QOS)
        self._reader = ReaderGate(self, (self._publisher,))
        self.create_subscription(Measurement, INPUT_TOPIC, self._on_measurement, LOOP_QOS)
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
        overrides = {p.name: p.value for p in parameters if p.name in self._names}
        if not overrides:
            return SetParametersResult(successful=True)
        for name, value in overrides.items():
            if isinstance(value, float) and not math.isfinite(value):
                return SetParametersResult(successful=False,
                                           reason='%s: must be finite, got %r' % (name, value))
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

    def _on_measurement(self, msg):
        if not self._reader:
            return                          # the lockstep plant offers the step again
        last = self._model.last_step
        if last is not None and msg.step < last:
            self.get_logger().warning(
                'input step %d after step %d: the plant restarted, resetting the sensor model'
                % (msg.step, last))
            self._model.reset()
        truth = [value if valid else math.nan for value, valid in (
            (msg.z_front, msg.z_front_valid), (msg.z_rear, msg.z_rear_valid),
            (msg.current_front, msg.current_front_valid),
            (msg.current_rear, msg.current_rear_valid))]
        reading = self._model.sample(msg.step, _stamp_seconds(msg.header.stamp), *truth)
        out = Measurement()
        out.header = msg.header
        out.step = msg.step
        out.z_front = reading.z_front
        out.z_rear = reading.z_rear
        out.current_front = reading.current_front
        out.current_rear = reading.current_rear
        out.z_front_valid = reading.z_front_valid
        out.z_rear_valid = reading.z_rear_valid
        out.current_front_valid = reading.current_front_valid
        out.current_rear_valid = reading.current_rear_valid
        self._publisher.publish(out)


def main(args=None):
    """Run the sensor node until shutdown; exit code 1 on an invalid parameter."""
    return run_node(SensorNode, args, name='sensor_node', fatal=(SensorParameterError,))


if __name__ == '__main__':
    sys.exit(main())
