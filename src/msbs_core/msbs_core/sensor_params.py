"""
Parameters of the CCD line-array position sensors and the coil-current sensors.

The paper's position system is five high-resolution CCD line arrays that image the model's
edges (Section 2.1, Fig. 2) plus current sensors on the coil pairs (Section 4.3). It gives no
figures for them; the defaults below are a plausible high-resolution line array and are argued
in ``docs/sensor.md``.

Definitions (SI units):

- ``optical_magnification`` m is the lateral magnification of the imaging optics, image size over
  object size. One pixel of size p on the array therefore spans ``p / m`` of the model's
  vertical position (object space): the *effective pitch*. A magnification below one images
  the model smaller on the array and makes the effective pitch coarser than the pixel.
- ``current_range`` is the full span of the bipolar current ADC, ``[-range/2, +range/2)``,
  resolved in ``2**current_adc_bits`` codes: resolution ``range / 2**bits``.

Channels are always ordered as :data:`CHANNELS`: front end position, rear end position, front
coil-pair current, rear coil-pair current (the order of the ``Measurement`` message).
"""

from dataclasses import dataclass, field, fields, replace
from typing import Dict, Mapping, Tuple, Union

from .parameter_spec import check_value, ParameterSpec, RECORD_BATCH_STEPS

__all__ = [
    'CHANNELS',
    'DEFAULT_CONTROL_PERIOD',
    'LATENCY_SAMPLES_MAX',
    'SENSOR_NODE_PARAMETERS',
    'STUCK_MODES',
    'SensorParameterError',
    'SensorParams',
    'StuckFault',
    'params_from_flat',
    'params_to_flat',
]

#: Channel names in the fixed order used by every array of the sensor model.
CHANNELS = ('z_front', 'z_rear', 'current_front', 'current_rear')

#: Stuck-at fault modes: ``off``; ``hold`` = the channel keeps reporting the value it reported
#: when the fault started; ``fixed`` = the channel reports ``value`` from the start time on.
STUCK_MODES = ('off', 'hold', 'fixed')

#: Largest latency the model supports [samples] (length of its sample history minus one).
LATENCY_SAMPLES_MAX = 100

#: Largest current ADC resolution the model supports [bits].
CURRENT_ADC_BITS_MAX = 32

Scalar = Union[float, int, str]


class SensorParameterError(ValueError):
    """A sensor parameter is out of its valid range; the message names the field."""

    def __init__(self, field_name, message):
        super().__init__('%s: %s' % (field_name, message))
        self.field = field_name


#: Control period of a sensor node started without ``control_period`` [s].
DEFAULT_CONTROL_PERIOD = 0.5e-3

_CHANNEL_TEXT = {
    'z_front': ('front end position z_e1', 'm', 1.0),
    'z_rear': ('rear end position z_e5', 'm', 1.0),
    'current_front': ('front coil-pair current I_vf', 'A', 1.0e3),
    'current_rear': ('rear coil-pair current I_vb', 'A', 1.0e3),
}

#: {ROS parameter name: (description, bounds)}: the one place of the sensor's bounds. The
#: :class:`SensorParams` validation and the sensor node's descriptors both read it.
_TABLE = {
    'control_period': ('control period of the loop [s] (the plant step)', (1e-6, 1.0)),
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
    'latency_samples': ('output delay [sensor samples]', (0, LATENCY_SAMPLES_MAX)),
    'current_noise_std': ('std of the Gaussian current noise per coil pair [A]', (0.0, 10.0)),
    'current_adc_bits': ('current ADC resolution [bits]; 0 = ideal converter',
                         (0, CURRENT_ADC_BITS_MAX)),
    'current_range': ('full span of the bipolar current ADC [A], input [-range/2, '
                      '+range/2)', (1e-3, 1e4)),
    'dropout_probability': (
        'probability a measurement is dropped (published with every flag invalid) [-]',
        (0.0, 1.0)),
    'seed': ('seed of the random streams [-]; a change re-seeds them', (0, 2 ** 63 - 1)),
}
for _channel, (_text, _unit, _bound) in _CHANNEL_TEXT.items():
    _TABLE['stuck_at.%s.mode' % _channel] = (
        'stuck-at fault of the %s: one of %s' % (_text, ', '.join(STUCK_MODES)), None)
    _TABLE['stuck_at.%s.start_time' % _channel] = (
        'simulated time the %s fault starts [s]' % _text, (0.0, 1e6))
    _TABLE['stuck_at.%s.value' % _channel] = (
        'value reported by a fixed %s fault [%s]' % (_text, _unit), (-_bound, _bound))


def _checked(name, value, kind=float, key=None, *, bounded=True):
    """Return ``value`` as ``kind`` within the bounds of ``_TABLE[key or name]`` (if bounded)."""
    spec = ParameterSpec(name, kind(), '', _TABLE[key or name][1] if bounded else None)
    reason = check_value(spec, value)
    if reason is not None:
        raise SensorParameterError(name, reason)
    return kind(value)


def _pair(name, value, keys):
    try:
        first, second = value
    except (TypeError, ValueError):
        raise SensorParameterError(name, 'must be a pair, got %r' % (value,)) from None
    return tuple(_checked(name, v, key=k) for v, k in zip((first, second), keys))


@dataclass(frozen=True)
class StuckFault:
    """
    Stuck-at fault of one sensor channel.

    Parameters
    ----------
    mode : str
        ``'off'`` (no fault), ``'hold'`` (from ``start_time`` on, the channel repeats the value
        and validity it reported at the first step with ``t >= start_time``) or ``'fixed'``
        (from ``start_time`` on, the channel reports ``value``, flagged valid).
    start_time : float
        Simulated time at which the fault starts [s], >= 0.
    value : float
        Reported value of a ``'fixed'`` fault [m or A]; unused otherwise.

    """

    mode: str = 'off'
    start_time: float = 0.0
    value: float = 0.0

    def __post_init__(self):
        """Validate the fault definition."""
        if self.mode not in STUCK_MODES:
            raise SensorParameterError(
                'stuck_at.mode', 'must be one of %s, got %r' % (STUCK_MODES, self.mode))
        # the bounds of value depend on the channel: SensorParams checks them
        object.__setattr__(self, 'start_time', _checked(
            'stuck_at.start_time', self.start_time, key='stuck_at.z_front.start_time'))
        object.__setattr__(self, 'value', _checked('stuck_at.value', self.value,
                                                   bounded=False))


def _no_faults():
    return tuple(StuckFault() for _ in CHANNELS)


@dataclass(frozen=True)
class SensorParams:
    """
    Validated parameters of the measurement chain (see ``docs/sensor.md``).

    Parameters
    ----------
    pixel_size : float
        Pixel pitch of the CCD line array [m], >= 0; 0 turns position quantization off.
    optical_magnification : float
        Lateral magnification of the optics, image size / object size [-], > 0.
    position_noise_std : float
        Standard deviation of the additive Gaussian position noise, per end [m], >= 0.
    position_bias : tuple of float
        Constant offsets (front, rear) added to the measured positions [m].
    field_of_view : tuple of float
        (z_min, z_max) of the array in object space [m]; a reported position outside it is
        flagged invalid (never clipped). z_min < z_max.
    sample_period : float
        Line period of the sensors [s], > 0; an integer multiple of the control period
        (checked by :class:`~msbs_core.sensor.SensorModel`). Between samples the last sample
        is held.
    latency_samples : int
        Delay of the output in sensor samples, 0 .. ``LATENCY_SAMPLES_MAX``.
    current_noise_std : float
        Standard deviation of the additive Gaussian current noise, per coil pair [A], >= 0.
    current_adc_bits : int
        Current ADC resolution [bits], 0 .. 32; 0 = ideal converter (no quantization).
    current_range : float
        Full span of the bipolar current ADC [A], > 0: input range [-range/2, +range/2).
    dropout_probability : float
        Probability that a published measurement is dropped [-], 0 .. 1. A dropped
        measurement is still published, with every validity flag false and NaN values.
    stuck_at : tuple of StuckFault
        One fault per channel, in :data:`CHANNELS` order.
    seed : int
        Seed of the random streams, >= 0.

    """

    pixel_size: float = 7.0e-6
    optical_magnification: float = 0.5
    position_noise_std: float = 3.0e-6
    position_bias: Tuple[float, float] = (0.0, 0.0)
    field_of_view: Tuple[float, float] = (-0.028, 0.028)
    sample_period: float = 0.5e-3
    latency_samples: int = 1
    current_noise_std: float = 0.005
    current_adc_bits: int = 16
    current_range: float = 40.0
    dropout_probability: float = 0.0
    stuck_at: Tuple[StuckFault, ...] = field(default_factory=_no_faults)
    seed: int = 0

    def __post_init__(self):
        """Validate and normalise every field against the bounds of the parameter table."""
        setter = object.__setattr__
        for name in ('pixel_size', 'optical_magnification', 'position_noise_std',
                     'sample_period', 'current_noise_std', 'current_range',
                     'dropout_probability'):
            setter(self, name, _checked(name, getattr(self, name)))
        for name in ('latency_samples', 'current_adc_bits', 'seed'):
            setter(self, name, _checked(name, getattr(self, name), int))
        setter(self, 'position_bias', _pair('position_bias', self.position_bias,
                                            _PAIR_KEYS['position_bias']))
        fov = _pair('field_of_view', self.field_of_view, _PAIR_KEYS['field_of_view'])
        if not fov[0] < fov[1]:
            raise SensorParameterError(
                'field_of_view', 'min must be < max, got (%r, %r)' % fov)
        setter(self, 'field_of_view', fov)
        faults = tuple(self.stuck_at)
        if len(faults) != len(CHANNELS) or not all(isinstance(f, StuckFault) for f in faults):
            raise SensorParameterError(
                'stuck_at', 'must be %d StuckFault, one per channel %s'
                % (len(CHANNELS), CHANNELS))
        for channel, fault in zip(CHANNELS, faults):
            _checked('stuck_at.%s.value' % channel, fault.value)
        setter(self, 'stuck_at', faults)

    @property
    def effective_pitch(self):
        """Return the position quantization step, pixel_size / magnification [m]."""
        return self.pixel_size / self.optical_magnification

    @property
    def current_resolution(self):
        """Return the current quantization step, range / 2**bits [A] (0: ideal converter)."""
        if self.current_adc_bits == 0:
            return 0.0
        return self.current_range / 2.0 ** self.current_adc_bits

    def replace(self, **changes):
        """Return a validated copy with the given fields changed."""
        return replace(self, **changes)


_PAIR_KEYS = {
    'position_bias': ('position_bias.front', 'position_bias.rear'),
    'field_of_view': ('field_of_view.min', 'field_of_view.max'),
}


def params_to_flat(params: SensorParams) -> Dict[str, Scalar]:
    """
    Flatten parameters to the scalar names the sensor node declares as ROS parameters.

    Parameters
    ----------
    params : SensorParams
        Parameters to flatten.

    Returns
    -------
    dict
        ``{name: value}`` with dotted names for grouped fields: ``position_bias.front``,
        ``field_of_view.min``, ``stuck_at.<channel>.mode|start_time|value`` ...

    """
    flat = {}
    for item in fields(SensorParams):
        value = getattr(params, item.name)
        if item.name in _PAIR_KEYS:
            for key, component in zip(_PAIR_KEYS[item.name], value):
                flat[key] = component
        elif item.name == 'stuck_at':
            for channel, fault in zip(CHANNELS, value):
                flat['stuck_at.%s.mode' % channel] = fault.mode
                flat['stuck_at.%s.start_time' % channel] = fault.start_time
                flat['stuck_at.%s.value' % channel] = fault.value
        else:
            flat[item.name] = value
    return flat


def params_from_flat(flat: Mapping[str, Scalar], base: SensorParams = None) -> SensorParams:
    """
    Build validated parameters from flat names (inverse of :func:`params_to_flat`).

    Parameters
    ----------
    flat : mapping
        ``{name: value}``; names missing from it keep the value of ``base``.
    base : SensorParams, optional
        Values of the names not given (default: ``SensorParams()``).

    Returns
    -------
    SensorParams

    Raises
    ------
    SensorParameterError
        For an unknown name or an invalid value; the message names the parameter.

    """
    merged = params_to_flat(base if base is not None else SensorParams())
    unknown = sorted(set(flat) - set(merged))
    if unknown:
        raise SensorParameterError(unknown[0], 'unknown sensor parameter')
    merged.update(flat)
    kwargs = {}
    for item in fields(SensorParams):
        if item.name in _PAIR_KEYS:
            kwargs[item.name] = tuple(merged[key] for key in _PAIR_KEYS[item.name])
        elif item.name == 'stuck_at':
            faults = []
            for channel in CHANNELS:
                prefix = 'stuck_at.%s.' % channel
                try:
                    faults.append(StuckFault(
                        mode=merged[prefix + 'mode'], start_time=merged[prefix + 'start_time'],
                        value=merged[prefix + 'value']))
                except SensorParameterError as error:
                    raise SensorParameterError(
                        prefix + error.field.split('.')[-1],
                        str(error).split(': ', 1)[1]) from None
            kwargs['stuck_at'] = tuple(faults)
        else:
            kwargs[item.name] = merged[item.name]
    try:
        return SensorParams(**kwargs)
    except SensorParameterError as error:
        if error.field in _PAIR_KEYS:
            raise SensorParameterError(
                '/'.join(_PAIR_KEYS[error.field]), str(error).split(': ', 1)[1]) from None
        raise


#: Every parameter of the sensor node, defaults from :class:`SensorParams` (the node declares
#: them; ``msbs_ros_common.parameters`` makes the descriptors and the on-set checks), and its
#: record tap's ``record_batch_steps``.
SENSOR_NODE_PARAMETERS = tuple(
    ParameterSpec(name, default, _TABLE[name][0], _TABLE[name][1],
                  choices=STUCK_MODES if name.endswith('.mode') else (),
                  read_only=name == 'control_period')
    for name, default in {'control_period': DEFAULT_CONTROL_PERIOD,
                          **params_to_flat(SensorParams())}.items()) + (RECORD_BATCH_STEPS,)
