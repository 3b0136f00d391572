"""
Validated physical parameter set of the simulated vertical MSBS.

One frozen, nested dataclass loaded from one YAML file (the package data file
``msbs_core/config/msbs_params.yaml`` by default) is the single source of truth for
the plant and for every model-based controller. ``docs/parameters.md`` gives every
value with its reasoning.

Units are SI throughout (kg, m, s, A, V, ohm, H, N, Pa, rad).
"""

from dataclasses import asdict, dataclass, fields, is_dataclass, replace
import importlib.resources
import math
from pathlib import Path
from typing import Any, Mapping, Optional

import yaml

__all__ = [
    'AeroParams',
    'CoilParams',
    'ModelParams',
    'MsbsParams',
    'ParameterError',
    'StopParams',
    'TimingParams',
    'default_params_path',
    'load_params',
    'override_params',
    'params_from_dict',
    'params_to_dict',
    'save_params',
]


class ParameterError(ValueError):
    """A parameter is missing, unknown, non-finite or out of its allowed range."""


def _check_finite(obj, name: str) -> float:
    value = getattr(obj, name)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f'{_prefix(obj)}{name} must be a number, got {value!r}')
    value = float(value)
    if not math.isfinite(value):
        raise ParameterError(f'{_prefix(obj)}{name} must be finite, got {value!r}')
    object.__setattr__(obj, name, value)
    return value


def _check_positive(obj, name: str) -> float:
    value = _check_finite(obj, name)
    if value <= 0.0:
        raise ParameterError(f'{_prefix(obj)}{name} must be > 0, got {value!r}')
    return value


def _check_nonnegative(obj, name: str) -> float:
    value = _check_finite(obj, name)
    if value < 0.0:
        raise ParameterError(f'{_prefix(obj)}{name} must be >= 0, got {value!r}')
    return value


_SECTION_NAMES = {}


def _prefix(obj) -> str:
    section = _SECTION_NAMES.get(type(obj))
    return f'{section}.' if section else ''


@dataclass(frozen=True)
class ModelParams:
    """
    Suspended wind-tunnel model (a slender rigid rod with an embedded magnet).

    Attributes
    ----------
    mass : float
        Model mass m [kg] (Eq. 5).
    pitch_inertia : float
        Pitch moment of inertia J_y about the centre of mass [kg m^2] (Eq. 5).
    magnet_length : float
        Length L_per of the embedded permanent magnet [m]; its poles sit at the model's
        front and rear ends, which are also the sensed end points z_e1, z_e5 (Eq. 13).
    body_length : float
        Overall body length [m] (documentation, inertia reasoning; >= magnet_length).

    """

    mass: float
    pitch_inertia: float
    magnet_length: float
    body_length: float

    def __post_init__(self):
        """Validate the model parameters."""
        for name in ('mass', 'pitch_inertia', 'magnet_length', 'body_length'):
            _check_positive(self, name)
        if self.magnet_length > self.body_length:
            raise ParameterError(
                f'model.magnet_length ({self.magnet_length}) must not exceed '
                f'model.body_length ({self.body_length})')


@dataclass(frozen=True)
class CoilParams:
    """
    Vertical electromagnet pairs (front 1+3, rear 5+7; each pair in series, Table 1).

    Attributes
    ----------
    k_m : float
        Electromagnetic force coefficient of one electromagnet [N m^3/A] (Eq. 6).
    gap_upper, gap_lower : float
        Vertical distance from the upper / lower electromagnet core face to the model axis
        at nominal height [m] (L_v of the text after Eq. 8).
    x_front, x_rear : float
        Electromagnet positions along x relative to the model's centre of mass [m].
    resistance_front, resistance_rear : float
        Series resistance R_vf, R_vb of each pair [ohm] (Eq. 15/16).
    inductance_front, inductance_rear : float
        Series inductance L_vf, L_vb of each pair [H] (Eq. 15/16).
    v_max : float
        Amplifier voltage limit, |u| <= v_max [V].
    i_max : float
        Amplifier current limit, |I| <= i_max [A].
    stiffness_scale : float
        Factor on the positional stiffness k_z of the analytic linear model only (Eq. 9/10)
        [-]; 1.0 for the true plant. Used by robustness studies (``MsbsParams.mismatched``)
        to model a wrong assumed field gradient; the nonlinear physics ignores it.

    """

    k_m: float
    gap_upper: float
    gap_lower: float
    x_front: float
    x_rear: float
    resistance_front: float
    resistance_rear: float
    inductance_front: float
    inductance_rear: float
    v_max: float
    i_max: float
    stiffness_scale: float = 1.0

    def __post_init__(self):
        """Validate the coil parameters."""
        for name in ('k_m', 'gap_upper', 'gap_lower', 'resistance_front', 'resistance_rear',
                     'inductance_front', 'inductance_rear', 'v_max', 'i_max',
                     'stiffness_scale'):
            _check_positive(self, name)
        _check_finite(self, 'x_front')
        _check_finite(self, 'x_rear')
        if not self.x_front > self.x_rear:
            raise ParameterError(
                f'coils.x_front ({self.x_front}) must be ahead of coils.x_rear ({self.x_rear})')


@dataclass(frozen=True)
class StopParams:
    """
    Mechanical stops (supports) limiting the end heights z_e1, z_e5.

    Attributes
    ----------
    z_min, z_max : float
        Lowest / highest end height before the end touches its support [m] (z up, 0 =
        nominal suspension height).
    stiffness : float
        Penalty contact stiffness per end [N/m].
    damping : float
        Contact damping per end [N s/m] (the contact force never pulls).
    damping_depth : float
        Penetration over which the damping ramps in linearly from zero [m], so that the
        contact force is continuous at touchdown (docs/plant.md).

    """

    z_min: float
    z_max: float
    stiffness: float
    damping: float
    damping_depth: float = 1e-4

    def __post_init__(self):
        """Validate the stop parameters."""
        _check_finite(self, 'z_min')
        _check_finite(self, 'z_max')
        _check_positive(self, 'stiffness')
        _check_nonnegative(self, 'damping')
        _check_positive(self, 'damping_depth')
        if not self.z_min < 0.0 < self.z_max:
            raise ParameterError(
                f'stops.z_min ({self.z_min}) < 0 < stops.z_max ({self.z_max}) is required')


@dataclass(frozen=True)
class AeroParams:
    """
    Aerodynamic loads (Eq. 3's lift F_L and a pitching moment), wind off by default.

    F_L = q S (CL0 + CL_alpha alpha), M = q S c (Cm0 + Cm_alpha alpha), alpha = theta.

    Attributes
    ----------
    dynamic_pressure : float
        Freestream dynamic pressure q at t = 0 [Pa] (0 = wind off).
    reference_area : float
        Reference area S [m^2].
    reference_length : float
        Reference length c of the pitching moment [m].
    cl0, cl_alpha : float
        Lift coefficient at zero incidence [-] and lift slope [1/rad].
    cm0, cm_alpha : float
        Pitching-moment coefficient about the centre of mass at zero incidence [-] and its
        slope [1/rad] (nose up positive).
    step_time : float or None
        Simulated time of a step in dynamic pressure [s]; None = no step.
    dynamic_pressure_after : float
        Dynamic pressure after the step [Pa].

    """

    dynamic_pressure: float
    reference_area: float
    reference_length: float
    cl0: float
    cl_alpha: float
    cm0: float
    cm_alpha: float
    step_time: Optional[float] = None
    dynamic_pressure_after: float = 0.0

    def __post_init__(self):
        """Validate the aerodynamic parameters."""
        _check_nonnegative(self, 'dynamic_pressure')
        _check_positive(self, 'reference_area')
        _check_positive(self, 'reference_length')
        for name in ('cl0', 'cl_alpha', 'cm0', 'cm_alpha'):
            _check_finite(self, name)
        if self.step_time is not None:
            _check_nonnegative(self, 'step_time')
        _check_nonnegative(self, 'dynamic_pressure_after')


@dataclass(frozen=True)
class TimingParams:
    """
    Control timing and integration.

    Attributes
    ----------
    control_period : float
        Control (sampling) period dt [s] (0.5 ms in the paper's experiments).
    substeps : int
        Fixed RK4 sub-steps per control period [-].

    """

    control_period: float
    substeps: int

    def __post_init__(self):
        """Validate the timing parameters."""
        _check_positive(self, 'control_period')
        if isinstance(self.substeps, bool) or not isinstance(self.substeps, int) \
                or not 1 <= self.substeps <= 1000:
            raise ParameterError(
                f'timing.substeps must be an integer in [1, 1000], got {self.substeps!r}')


_SECTION_NAMES.update({ModelParams: 'model', CoilParams: 'coils', StopParams: 'stops',
                       AeroParams: 'aero', TimingParams: 'timing'})

_SECTIONS = {'model': ModelParams, 'coils': CoilParams, 'stops': StopParams,
             'aero': AeroParams, 'timing': TimingParams}


@dataclass(frozen=True)
class MsbsParams:
    """
    Complete, validated parameter set (nested frozen dataclasses).

    Attributes
    ----------
    model : ModelParams
    coils : CoilParams
    stops : StopParams
    aero : AeroParams
    timing : TimingParams
    gravity : float
        Gravitational acceleration g [m/s^2].

    """

    model: ModelParams
    coils: CoilParams
    stops: StopParams
    aero: AeroParams
    timing: TimingParams
    gravity: float

    def __post_init__(self):
        """Validate cross-section consistency (gaps versus stops)."""
        for name, cls in _SECTIONS.items():
            if not isinstance(getattr(self, name), cls):
                raise ParameterError(f'{name} must be a {cls.__name__}')
        _check_positive(self, 'gravity')
        if self.coils.gap_upper - self.stops.z_max <= 0.0:
            raise ParameterError(
                'coils.gap_upper must exceed stops.z_max (the model would touch the upper core)')
        if self.coils.gap_lower + self.stops.z_min <= 0.0:
            raise ParameterError(
                'coils.gap_lower must exceed -stops.z_min (the model would touch the lower core)')

    def mismatched(self, *, mass: float = 1.0, inertia: float = 1.0, stiffness: float = 1.0,
                   current_gain: float = 1.0, resistance: float = 1.0,
                   inductance: float = 1.0) -> 'MsbsParams':
        """
        Return a copy with scaled parameters, for robustness studies.

        Parameters
        ----------
        mass, inertia : float
            Factors on model.mass and model.pitch_inertia [-].
        stiffness : float
            Factor on coils.stiffness_scale (positional stiffness of the analytic linear
            model, Eq. 9/10) [-].
        current_gain : float
            Factor on coils.k_m (Eq. 6) [-].
        resistance, inductance : float
            Factors on both pairs' R and L (Eq. 15/16) [-].

        Returns
        -------
        MsbsParams
            The scaled, re-validated copy.

        """
        factors = dict(mass=mass, inertia=inertia, stiffness=stiffness,
                       current_gain=current_gain, resistance=resistance, inductance=inductance)
        for key, value in factors.items():
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
                raise ParameterError(
                    f'mismatch factor {key} must be finite and > 0, got {value!r}')
        model = replace(self.model, mass=self.model.mass * mass,
                        pitch_inertia=self.model.pitch_inertia * inertia)
        c = self.coils
        coils = replace(c, k_m=c.k_m * current_gain,
                        stiffness_scale=c.stiffness_scale * stiffness,
                        resistance_front=c.resistance_front * resistance,
                        resistance_rear=c.resistance_rear * resistance,
                        inductance_front=c.inductance_front * inductance,
                        inductance_rear=c.inductance_rear * inductance)
        return replace(self, model=model, coils=coils)

    def to_dict(self) -> dict:
        """Return the parameters as a nested dict of plain Python values."""
        return params_to_dict(self)


def params_to_dict(params: MsbsParams) -> dict:
    """
    Convert a parameter set to a nested dict (the YAML layout).

    Parameters
    ----------
    params : MsbsParams
        Parameter set.

    Returns
    -------
    dict
        ``{'model': {...}, 'coils': {...}, 'stops': {...}, 'aero': {...}, 'timing': {...},
        'gravity': g}``, values plain floats / ints / None.

    """
    if not is_dataclass(params):
        raise ParameterError('params_to_dict expects an MsbsParams')
    return asdict(params)


def params_from_dict(d: Mapping[str, Any]) -> MsbsParams:
    """
    Build and validate a parameter set from a nested mapping (the YAML layout).

    Parameters
    ----------
    d : Mapping
        Sections ``model``, ``coils``, ``stops``, ``aero``, ``timing`` and the scalar
        ``gravity``. Unknown or missing keys raise (fields with defaults may be omitted).

    Returns
    -------
    MsbsParams

    Raises
    ------
    ParameterError
        With a message naming the offending field.

    """
    if not isinstance(d, Mapping):
        raise ParameterError(f'parameter document must be a mapping, got {type(d).__name__}')
    expected = set(_SECTIONS) | {'gravity'}
    unknown = set(d) - expected
    if unknown:
        raise ParameterError(f'unknown parameter section(s): {sorted(unknown)}')
    missing = expected - set(d)
    if missing:
        raise ParameterError(f'missing parameter section(s): {sorted(missing)}')
    sections = {}
    for name, cls in _SECTIONS.items():
        sub = d[name]
        if not isinstance(sub, Mapping):
            raise ParameterError(f'{name} must be a mapping')
        names = {f.name for f in fields(cls)}
        unknown = set(sub) - names
        if unknown:
            names = [f'{name}.{k}' for k in sorted(unknown)]
            raise ParameterError(f'unknown parameter(s): {names}')
        try:
            sections[name] = cls(**sub)
        except TypeError as exc:
            required = [f.name for f in fields(cls)
                        if f.default is f.default_factory and f.name not in sub]
            raise ParameterError(
                f'missing parameter(s): {[f"{name}.{k}" for k in required]} ({exc})') from None
    return MsbsParams(gravity=d['gravity'], **sections)


def override_params(params: MsbsParams, overrides: Mapping[str, Any]) -> MsbsParams:
    """
    Return a copy with dotted-name overrides applied, re-validated.

    Parameters
    ----------
    params : MsbsParams
        Parameter set.
    overrides : Mapping[str, Any]
        E.g. ``{'coils.gap_upper': 0.05, 'gravity': 9.81}``.

    Returns
    -------
    MsbsParams

    """
    d = params_to_dict(params)
    for key, value in overrides.items():
        parts = key.split('.')
        node = d
        for part in parts[:-1]:
            if part not in node or not isinstance(node[part], dict):
                raise ParameterError(f'unknown parameter {key!r}')
            node = node[part]
        if parts[-1] not in node:
            raise ParameterError(f'unknown parameter {key!r}')
        node[parts[-1]] = value
    return params_from_dict(d)


def default_params_path() -> Path:
    """Return the path of the package data file ``msbs_core/config/msbs_params.yaml``."""
    return Path(str(importlib.resources.files('msbs_core') / 'config' / 'msbs_params.yaml'))


def load_params(path=None) -> MsbsParams:
    """
    Load and validate the parameter YAML.

    Parameters
    ----------
    path : str or Path, optional
        YAML file; default :func:`default_params_path`.

    Returns
    -------
    MsbsParams

    Raises
    ------
    ParameterError
        If the file cannot be parsed or a value is invalid.

    """
    path = Path(path) if path is not None else default_params_path()
    try:
        with open(path, 'r', encoding='utf-8') as stream:
            doc = yaml.safe_load(stream)
    except (OSError, yaml.YAMLError) as exc:
        raise ParameterError(f'cannot read parameter file {path}: {exc}') from exc
    return params_from_dict(doc)


def save_params(params: MsbsParams, path) -> Path:
    """
    Write the parameters as YAML (e.g. beside a bag), loadable by :func:`load_params`.

    Parameters
    ----------
    params : MsbsParams
        Parameter set.
    path : str or Path
        File to write.

    Returns
    -------
    Path
        The written file.

    """
    path = Path(path)
    with open(path, 'w', encoding='utf-8') as stream:
        yaml.safe_dump(params_to_dict(params), stream, sort_keys=False)
    return path
