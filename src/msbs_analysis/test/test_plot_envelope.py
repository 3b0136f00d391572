"""The plotted envelope of a long series keeps its extremes, its ends and its time order."""

import numpy as np
import pytest

from msbs_analysis.plots import envelope


def test_long_series_keeps_every_bucket_extreme_in_time_order():
    t = np.arange(120_001) * 0.0005
    y = np.sin(2 * np.pi * 35.0 * t) * np.exp(-t) + 1e-3 * np.cos(2 * np.pi * 900 * t)
    y[77_777] = 5.0                                   # a single-sample spike
    te, ye = envelope(t, y, buckets=2000)
    assert te.size <= 2 * 2000 + 120_001 % 2000 + 2
    assert np.all(np.diff(te) > 0)
    assert te[0] == t[0] and te[-1] == t[-1]
    assert ye.max() == y.max() == 5.0 and ye.min() == y.min()
    per = y.size // 2000
    for b in (0, 999, 1999):
        chunk = y[b * per:(b + 1) * per]
        assert chunk.max() in ye and chunk.min() in ye


def test_short_series_is_returned_unchanged():
    t = np.arange(100.0)
    y = t ** 2
    te, ye = envelope(t, y, buckets=50)
    np.testing.assert_array_equal(te, t)
    np.testing.assert_array_equal(ye, y)


def test_mismatched_shapes_are_refused():
    with pytest.raises(ValueError, match='equal 1-D shapes'):
        envelope(np.arange(10.0), np.arange(9.0))
