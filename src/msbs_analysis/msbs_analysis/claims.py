"""
Paper claims placed beside measured values (the claims are data; every measurement is a bag's).

YAML layout (``claims:`` list; see docs/analysis.md)::

    claims:
      - id: table2_x1_sse_pid
        source: Table 2
        claim: steady-state error of x1 without decoupling
        paper: 0.001033          # number or text, as printed in the paper
        unit: m
        scenario: linear_pid_vs_fd   # the bag's custom metadata 'scenario' (or its dir name)
        strategy: pid            # segment strategy (optional)
        segment: 0               # segment index (optional; default: first matching)
        metric: steady_state_error_front
        min: 0.0                 # optional bounds on the measured value
        max: 0.002
        note: why the project differs (optional)

"""

from dataclasses import dataclass
import math
from pathlib import Path
from typing import Iterable, List, Mapping, Optional, Sequence

import yaml

__all__ = ['Claim', 'ClaimError', 'ClaimResult', 'evaluate_claims', 'load_claims']


class ClaimError(ValueError):
    """Raised for a malformed claims file."""


@dataclass(frozen=True)
class Claim:
    """One claim of the paper and where to measure it (fields as in the YAML layout)."""

    id: str
    source: str
    claim: str
    paper: object
    unit: str
    scenario: str
    metric: str
    strategy: Optional[str] = None
    segment: Optional[int] = None
    min: Optional[float] = None
    max: Optional[float] = None
    note: str = ''


@dataclass(frozen=True)
class ClaimResult:
    """
    A claim with the measured value.

    Attributes
    ----------
    claim : Claim
    measured : object
        Value of the metric in the matching segment; None if no bag/segment/metric matched.
    verdict : str
        'within bounds', 'outside bounds', 'not measured' (no bag, segment or metric),
        'undefined (NaN)' (e.g. a settling time of a run that never settles) or '' (no
        bounds given).

    """

    claim: Claim
    measured: object
    verdict: str


_REQUIRED = ('id', 'claim', 'paper', 'scenario', 'metric')


def load_claims(path) -> List[Claim]:
    """
    Read a claims YAML file.

    Raises
    ------
    ClaimError
        File unreadable, no ``claims`` list, or an entry without a required key.

    """
    try:
        data = yaml.safe_load(Path(path).read_text(encoding='utf-8'))
    except (OSError, yaml.YAMLError) as exc:
        raise ClaimError(f'{path}: cannot read claims ({exc})') from exc
    entries = data.get('claims') if isinstance(data, dict) else None
    if not isinstance(entries, list):
        raise ClaimError(f'{path}: expected a top-level "claims" list')
    claims = []
    for i, entry in enumerate(entries):
        missing = [k for k in _REQUIRED if not isinstance(entry, dict) or k not in entry]
        if missing:
            raise ClaimError(f'{path}: claim {i} lacks {missing}')
        unknown = set(entry) - set(Claim.__dataclass_fields__)
        if unknown:
            raise ClaimError(f'{path}: claim {entry["id"]!r} has unknown keys {sorted(unknown)}')
        claims.append(Claim(**{'source': '', 'unit': '', **entry}))
    return claims


def _matches(row: Mapping, claim: Claim) -> bool:
    if claim.scenario not in (row.get('scenario'), row.get('run')):
        return False
    if claim.strategy is not None and claim.strategy not in (row.get('strategy'),
                                                             row.get('label')):
        return False
    return claim.segment is None or row.get('segment') == claim.segment


def evaluate_claims(claims: Iterable[Claim], rows: Sequence[Mapping]) -> List[ClaimResult]:
    """Look up each claim's metric in the metric rows and check the optional bounds."""
    results = []
    for claim in claims:
        row = next((r for r in rows if _matches(r, claim)), None)
        value = None if row is None else row.get(claim.metric)
        if value is None:
            results.append(ClaimResult(claim, None, 'not measured'))
            continue
        if isinstance(value, float) and math.isnan(value):
            results.append(ClaimResult(claim, value, 'undefined (NaN)'))
            continue
        if claim.min is None and claim.max is None:
            verdict = ''
        else:
            inside = ((claim.min is None or value >= claim.min)
                      and (claim.max is None or value <= claim.max))
            verdict = 'within bounds' if inside else 'outside bounds'
        results.append(ClaimResult(claim, value, verdict))
    return results
