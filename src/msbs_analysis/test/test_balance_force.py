"""The balance's force law is the core's pair force on whole arrays, and analysis stays quiet."""

from pathlib import Path
import sys
import warnings

import numpy as np
import pytest

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE), str(HERE.parent)]

import synthetic_bag as syn  # noqa: E402
from msbs_analysis.balance import core_force_function  # noqa: E402
from msbs_analysis.evaluate import run_metrics  # noqa: E402
from msbs_analysis.report import balance_config_from_params, write_report  # noqa: E402
from msbs_analysis.run import load_run  # noqa: E402
from msbs_core.params import load_params  # noqa: E402
from msbs_core.physics import pair_g  # noqa: E402


@pytest.fixture(scope='module')
def params():
    return load_params()


def _poses(params):
    """Return end heights over the stops' range and beyond the coil gaps, and currents."""
    z_min, z_max = params.stops.z_min, params.stops.z_max
    heights = np.linspace(z_min - 2e-3, z_max + 2e-3, 13)   # inside and slightly past the stops
    # past a coil face: the coil distance is floored at MIN_DISTANCE there
    heights = np.append(heights, [-params.coils.gap_lower - 5e-4, params.coils.gap_upper + 5e-4])
    z_front, z_rear = (a.ravel() for a in np.meshgrid(heights, heights))
    rng = np.random.default_rng(7)
    i_front = rng.uniform(-params.coils.i_max, params.coils.i_max, z_front.size)
    i_rear = rng.uniform(-params.coils.i_max, params.coils.i_max, z_front.size)
    return z_front, z_rear, i_front, i_rear


def test_vectorised_force_law_equals_the_scalar_pair_force_at_every_pose(params):
    z_front, z_rear, i_front, i_rear = _poses(params)
    f_front, f_rear = core_force_function(params)(z_front, z_rear, i_front, i_rear)
    k_m, length = params.coils.k_m, params.model.magnet_length
    expected_front, expected_rear = [], []
    for zf, zr, i_f, i_r in zip(z_front, z_rear, i_front, i_rear):   # Eq. 13, then Eq. 6/9/10
        theta = np.arcsin(np.clip((zf - zr) / length, -1.0, 1.0))
        expected_front.append(k_m * i_f * pair_g(params, 'front', zf, theta))
        expected_rear.append(k_m * i_r * pair_g(params, 'rear', zr, theta))
    assert f_front.shape == f_rear.shape == z_front.shape
    np.testing.assert_allclose(f_front, expected_front, rtol=1e-12, atol=0.0)
    np.testing.assert_allclose(f_rear, expected_rear, rtol=1e-12, atol=0.0)
    assert np.ptp(f_front) > 0 and np.ptp(f_rear) > 0        # the poses do span the law


def test_force_law_gives_nan_for_an_invalid_height_without_a_warning(params):
    z_front = np.array([0.0, np.nan, 1e-3, 0.0])
    z_rear = np.array([0.0, 0.0, np.nan, 2e-3])
    currents = np.full(4, 2.0)
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        f_front, f_rear = core_force_function(params)(z_front, z_rear, currents, currents)
    # an invalid end leaves the pitch unknown: both forces of that sample are NaN
    assert np.isnan(f_front[1:3]).all() and np.isnan(f_rear[1:3]).all()
    assert np.isfinite(f_front[[0, 3]]).all() and np.isfinite(f_rear[[0, 3]]).all()


def test_analysing_a_bag_with_invalid_readings_raises_no_warning(tmp_path, params):
    bag = syn.write_synthetic_bag(tmp_path / 'lossy', invalid_every=50)
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        run = load_run(bag)
        assert not np.asarray(run.measurement['z_front_valid'], dtype=bool).all()
        run_metrics(run)
        report = write_report([run], tmp_path / 'out', plots_enabled=False,
                              balance=balance_config_from_params(params))
    assert len(report.balance_rows) == 2
