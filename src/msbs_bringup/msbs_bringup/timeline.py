"""Strategy timeline collected live from ControllerStatus messages (ROS-free)."""

from dataclasses import asdict, dataclass
from typing import List, Optional

__all__ = ['StrategyEntry', 'StrategyTimeline']


@dataclass(frozen=True)
class StrategyEntry:
    """
    One strategy interval start.

    Attributes
    ----------
    stamp_ns : int
        Simulated time of the first status with this strategy [ns].
    step : int
        Control step index of that status [-].
    strategy : str
        Active strategy from then on.
    previous_strategy : str
        Strategy before ("" for the first entry).
    switch_count : int
        Controller's switch counter at that status [-].

    """

    stamp_ns: int
    step: int
    strategy: str
    previous_strategy: str
    switch_count: int


class StrategyTimeline:
    """Record the active strategy and every change of it, one status message at a time."""

    def __init__(self):
        self._entries: List[StrategyEntry] = []
        self._last: Optional[StrategyEntry] = None

    def update(self, *, stamp_ns: int, step: int, strategy: str, previous_strategy: str,
               switch_count: int) -> bool:
        """
        Take one status; return True when it starts a new entry.

        A new entry starts at the first status, when the strategy name changes or when the
        controller's ``switch_count`` increases (a switch to the same name is recorded too).

        """
        last = self._last
        if (last is not None and strategy == last.strategy
                and switch_count <= last.switch_count):
            return False
        entry = StrategyEntry(int(stamp_ns), int(step), str(strategy),
                              '' if last is None else str(previous_strategy or last.strategy),
                              int(switch_count))
        self._entries.append(entry)
        self._last = entry
        return True

    @property
    def entries(self) -> List[StrategyEntry]:
        """Return the entries in arrival order."""
        return list(self._entries)

    def as_dicts(self) -> List[dict]:
        """Return the entries as plain dicts (for JSON)."""
        return [asdict(e) for e in self._entries]
