"""
Named scenarios of the strategy comparison, loaded from YAML (no rclpy import).

A scenario is one run of the ROS graph in lockstep that writes one bag. It is a sequence of
segments; each segment runs one strategy for a given simulated duration. At the start of a
segment the runner can reset the plant and the controller to their initial conditions (so two
strategies are compared from the same state within one bag), switch the strategy and set other
node parameters, all through the nodes' standard services, as a user would with
``ros2 param set`` / ``ros2 service call``. Events inside a segment (e.g. a step in dynamic
pressure: wind on) are parameter changes at a given simulated time.

Because the runner pauses the lockstep plant (its ``max_steps`` parameter) at every segment
boundary and event before it changes anything, every change takes effect at an exact step and a
scenario reproduces bit for bit.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Tuple

import yaml

from msbs_core.control import STRATEGIES

__all__ = [
    'Event',
    'Scenario',
    'ScenarioError',
    'Segment',
    'default_scenarios_path',
    'load_scenarios',
    'resolve_params_file',
]


class ScenarioError(ValueError):
    """A scenario file is malformed (unknown key, bad strategy, non-positive duration ...)."""


@dataclasses.dataclass(frozen=True)
class Event:
    """A parameter change at ``at`` seconds after the start of its segment."""

    at: float
    plant: Mapping[str, Any]
    controller: Mapping[str, Any]
    sensor: Mapping[str, Any]


@dataclasses.dataclass(frozen=True)
class Segment:
    """One strategy run for ``duration`` simulated seconds."""

    strategy: str
    duration: float
    reset: bool
    label: str
    plant: Mapping[str, Any]
    controller: Mapping[str, Any]
    sensor: Mapping[str, Any]
    events: Tuple[Event, ...]


@dataclasses.dataclass(frozen=True)
class Scenario:
    """A named scenario: node start-up parameters and the segments to run."""

    name: str
    title: str
    paper: str
    seed: int
    plant: Mapping[str, Any]
    sensor: Mapping[str, Any]
    controller: Mapping[str, Any]
    segments: Tuple[Segment, ...]
    #: Physical parameter YAML of this scenario (a variant beside the default set), resolved
    #: by :func:`resolve_params_file`; None = the run's (default: msbs_core's default set).
    params_file: Optional[str] = None

    @property
    def duration(self) -> float:
        """Total simulated duration [s]."""
        return sum(s.duration for s in self.segments)

    def boundaries(self, control_period: float) -> List[Tuple[int, str, object]]:
        """
        Return the pause points as ``(step, kind, item)`` sorted by step.

        ``kind`` is ``'segment'`` (item: the Segment starting there), ``'event'`` (item: the Event)
        or ``'end'``. Steps are rounded to the nearest control step.
        """
        points = []
        start = 0.0
        for segment in self.segments:
            points.append((_steps(start, control_period), 'segment', segment))
            for event in segment.events:
                points.append((_steps(start + event.at, control_period), 'event', event))
            start += segment.duration
        points.append((_steps(start, control_period), 'end', None))
        order = {'segment': 0, 'event': 1, 'end': 2}
        return sorted(points, key=lambda p: (p[0], order[p[1]]))


def _steps(t: float, dt: float) -> int:
    return int(round(t / dt))


_SCENARIO_KEYS = {'title', 'paper', 'seed', 'params_file', 'plant', 'sensor', 'controller',
                  'segments'}
_SEGMENT_KEYS = {'strategy', 'duration', 'reset', 'label', 'plant', 'controller', 'sensor',
                 'events'}
_EVENT_KEYS = {'at', 'plant', 'controller', 'sensor'}


def _mapping(value, where) -> Dict[str, Any]:
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise ScenarioError(f'{where} must be a mapping of parameter names to values')
    return dict(value)


def _unknown(keys, allowed, where):
    extra = set(keys) - allowed
    if extra:
        raise ScenarioError(f'{where}: unknown key(s) {sorted(extra)}; allowed: {sorted(allowed)}')


def _positive(value, where) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ScenarioError(f'{where} must be a number, got {value!r}') from None
    if not math.isfinite(value) or value <= 0.0:
        raise ScenarioError(f'{where} must be a positive finite number of seconds, got {value!r}')
    return value


def _parse_segment(raw, where) -> Segment:
    if not isinstance(raw, Mapping):
        raise ScenarioError(f'{where} must be a mapping')
    _unknown(raw, _SEGMENT_KEYS, where)
    strategy = raw.get('strategy')
    if strategy not in STRATEGIES:
        raise ScenarioError(
            f'{where}.strategy must be one of {", ".join(STRATEGIES)}, got {strategy!r}')
    duration = _positive(raw.get('duration'), f'{where}.duration')
    events = []
    for j, ev in enumerate(raw.get('events') or []):
        ew = f'{where}.events[{j}]'
        if not isinstance(ev, Mapping):
            raise ScenarioError(f'{ew} must be a mapping')
        _unknown(ev, _EVENT_KEYS, ew)
        at = _positive(ev.get('at'), f'{ew}.at')
        if at >= duration:
            raise ScenarioError(f'{ew}.at ({at} s) must lie inside the segment ({duration} s)')
        events.append(Event(at=at, plant=_mapping(ev.get('plant'), f'{ew}.plant'),
                            controller=_mapping(ev.get('controller'), f'{ew}.controller'),
                            sensor=_mapping(ev.get('sensor'), f'{ew}.sensor')))
    return Segment(strategy=strategy, duration=duration, reset=bool(raw.get('reset', False)),
                   label=str(raw.get('label', strategy)),
                   plant=_mapping(raw.get('plant'), f'{where}.plant'),
                   controller=_mapping(raw.get('controller'), f'{where}.controller'),
                   sensor=_mapping(raw.get('sensor'), f'{where}.sensor'),
                   events=tuple(sorted(events, key=lambda e: e.at)))


def _merge(base: Mapping, override: Mapping) -> Dict[str, Any]:
    merged = copy.deepcopy(dict(base))
    merged.update(override)
    return merged


def load_scenarios(path: Optional[Path] = None) -> Dict[str, Scenario]:
    """
    Load and validate a scenario file.

    Parameters
    ----------
    path : Path, optional
        YAML file with ``defaults`` (optional) and ``scenarios`` (name -> scenario); default
        :func:`default_scenarios_path`.

    Returns
    -------
    dict
        Scenario name -> :class:`Scenario`, in file order.

    Raises
    ------
    ScenarioError
        When the file is malformed; the message names the offending entry.

    """
    path = Path(path) if path is not None else default_scenarios_path()
    try:
        raw = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ScenarioError(f'cannot read scenario file {path}: {exc}') from exc
    if not isinstance(raw, Mapping) or not isinstance(raw.get('scenarios'), Mapping):
        raise ScenarioError(f'{path}: expected a mapping with a "scenarios" mapping')
    defaults = raw.get('defaults') or {}
    scenarios = {}
    for name, body in raw['scenarios'].items():
        where = f'scenarios.{name}'
        if not isinstance(body, Mapping):
            raise ScenarioError(f'{where} must be a mapping')
        _unknown(body, _SCENARIO_KEYS, where)
        segments = body.get('segments') or []
        if not segments:
            raise ScenarioError(f'{where}.segments must list at least one segment')
        scenarios[name] = Scenario(
            name=str(name), title=str(body.get('title', name)), paper=str(body.get('paper', '')),
            seed=int(body.get('seed', defaults.get('seed', 0))),
            plant=_merge(_mapping(defaults.get('plant'), 'defaults.plant'),
                         _mapping(body.get('plant'), f'{where}.plant')),
            sensor=_merge(_mapping(defaults.get('sensor'), 'defaults.sensor'),
                          _mapping(body.get('sensor'), f'{where}.sensor')),
            controller=_merge(_mapping(defaults.get('controller'), 'defaults.controller'),
                              _mapping(body.get('controller'), f'{where}.controller')),
            segments=tuple(_parse_segment(s, f'{where}.segments[{i}]')
                           for i, s in enumerate(segments)),
            params_file=_params_file(body.get('params_file'), f'{where}.params_file'))
    return scenarios


def _params_file(value, where) -> Optional[str]:
    if value is None:
        return None
    if not isinstance(value, str) or not value:
        raise ScenarioError(f'{where} must be a file name, got {value!r}')
    if not resolve_params_file(value).is_file():
        raise ScenarioError(f'{where}: no parameter file {resolve_params_file(value)}')
    return value


def resolve_params_file(name: str) -> Path:
    """
    Return the path of a scenario's ``params_file``.

    An absolute path is taken as it is; a relative name is looked up beside msbs_core's
    default parameter set (``msbs_core/config/``, where the documented variants live).
    """
    path = Path(name)
    if path.is_absolute():
        return path
    from msbs_core.params import default_params_path
    return default_params_path().parent / path


def default_scenarios_path() -> Path:
    """Return the installed (or source-tree) ``scenarios/scenarios.yaml`` of msbs_bringup."""
    here = Path(__file__).resolve().parent
    candidates = [here.parent / 'scenarios' / 'scenarios.yaml']
    try:
        from ament_index_python.packages import get_package_share_directory
        candidates.insert(0, Path(get_package_share_directory('msbs_bringup'))
                          / 'scenarios' / 'scenarios.yaml')
    except Exception:  # noqa: BLE001 - no ament index: source tree
        pass
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    return candidates[-1]
