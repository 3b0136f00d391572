"""
Split a run into strategy segments.

When the bag carries the runner's segment plan (custom metadata ``segments``: label, strategy,
start, duration of each segment) the plan gives the boundaries, so two segments of the same
strategy (e.g. exact vs mismatched model) stay apart; otherwise the run is split at the
strategy switches of the controller status.
"""

from dataclasses import dataclass
import json
from typing import List

import numpy as np

from .run import Run, Series

__all__ = ['Segment', 'SegmentError', 'segment_series', 'split_segments']


class SegmentError(ValueError):
    """Raised when a run has no data to segment."""


@dataclass(frozen=True)
class Segment:
    """
    An interval of one active strategy.

    Attributes
    ----------
    index : int
        Position in the run, from 0.
    strategy : str
        Active strategy ('unknown' if the bag has no controller status).
    t_start : float
        Stamp of the first status with this strategy [s].
    t_end : float
        Stamp of the first status of the next segment, or of the run's last sample [s].
    last : bool
        This is the run's last segment (its end is inclusive).
    label : str
        Name of the segment in the runner's plan (the strategy when there is no plan).

    """

    index: int
    strategy: str
    t_start: float
    t_end: float
    last: bool
    label: str = ''

    @property
    def duration(self) -> float:
        """Return t_end - t_start [s]."""
        return self.t_end - self.t_start

    def mask(self, t) -> np.ndarray:
        """Return the mask of the times ``t`` [s] inside this segment."""
        t = np.asarray(t, dtype=float)
        upper = t <= self.t_end if self.last else t < self.t_end
        return (t >= self.t_start) & upper


def _main_series(run: Run) -> Series:
    for series in (run.truth, run.measurement, run.plant_measurement):
        if series is not None and len(series):
            return series
    raise SegmentError(f'{run.path}: no truth or measurement messages')


def split_segments(run: Run) -> List[Segment]:
    """
    Return the strategy segments of ``run`` in time order.

    The boundaries are the stamps of the first controller status of each new strategy
    (``run.switches``); the first segment starts at the first status (or the first sample)
    and the last ends at the run's last truth/measurement sample.

    """
    main = _main_series(run)
    t_end = float(main.t[-1])
    plan = run.metadata.get('segments')
    if plan:
        entries = json.loads(plan)
        return [Segment(i, str(e['strategy']), float(e['start']),
                        t_end if i == len(entries) - 1
                        else float(e['start']) + float(e['duration']),
                        i == len(entries) - 1, str(e.get('label') or e['strategy']))
                for i, e in enumerate(entries)]
    if run.status is None or len(run.status) == 0:
        return [Segment(0, 'unknown', float(main.t[0]), t_end, True)]
    starts = [(float(run.status.t[0]), str(run.status['strategy'][0]))]
    starts += [(s.t, s.strategy) for s in run.switches]
    segments = []
    for i, (t0, strategy) in enumerate(starts):
        last = i == len(starts) - 1
        t1 = t_end if last else starts[i + 1][0]
        segments.append(Segment(i, strategy, t0, max(t1, t0), last, strategy))
    return segments


def segment_series(series: Series, segment: Segment) -> Series:
    """Return the messages of ``series`` inside ``segment``."""
    return series.select(segment.mask(series.t))
