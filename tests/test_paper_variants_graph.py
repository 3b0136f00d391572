"""
The paper's oscillations measured from bags of the real graph (docs/parameters.md, "Variants").

Each scenario runs through the installed plant, sensor, controller and recorder executables in
lockstep, with its own parameter variant (scenario ``params_file``), as ``make demo`` runs it;
every assertion reads the bag with the analysis (``run_metrics``) or the bag's own topics.
"""

import numpy as np
import pytest

pytest.importorskip('rclpy')

from msbs_analysis.evaluate import run_metrics  # noqa: E402
from msbs_analysis.run import load_run  # noqa: E402
from msbs_analysis.spectrum import dominant_vibration  # noqa: E402
from msbs_bringup.run_scenarios import run_scenario  # noqa: E402
from msbs_bringup.scenario import load_scenarios  # noqa: E402


def _run(name, tmp_path, domain_id):
    result = run_scenario(load_scenarios()[name], out_dir=tmp_path, domain_id=domain_id)
    return load_run(result.bag)


@pytest.mark.graph
def test_the_200_hz_variants_bag_shows_the_anti_phase_oscillation_at_200_hz(tmp_path):
    run = _run('s9_paper_linear_200hz', tmp_path, 171)
    (row,) = run_metrics(run)
    assert row['strategy'] == 'pid'
    assert 180.0 <= row['vibration_frequency_front'] <= 220.0
    assert 180.0 <= row['vibration_frequency_rear'] <= 220.0
    assert 180.0 <= row['phase_frequency'] <= 220.0
    assert row['phase_difference'] >= 165.0                  # front against rear
    assert row['antiphase_index'] > 0.99
    # the bag's own parameter file is the variant: a 0.1 ms step
    assert np.median(np.diff(run.truth.t)) == pytest.approx(1e-4, rel=1e-6)


@pytest.mark.graph
@pytest.mark.slow
def test_the_60_v_variants_bag_limit_cycles_near_the_experiments_66_7_hz(tmp_path):
    run = _run('s10_experiment_60v_pid', tmp_path, 172)
    (row,) = run_metrics(run)
    assert abs(row['phase_frequency'] - 66.7) <= 0.15 * 66.7
    assert row['phase_difference'] >= 165.0


@pytest.mark.graph
@pytest.mark.slow
def test_the_inductance_mismatch_bag_shows_a_sustained_low_amplitude_oscillation(tmp_path):
    run = _run('s3b_feedback_decoupling_sustained_oscillation', tmp_path, 173)
    exact, mismatched = run_metrics(run)
    truth = run.truth
    for row, expect_line in ((exact, False), (mismatched, True)):
        tail = (truth.t >= row['t_end'] - 1.0) & (truth.t < row['t_end'])
        for end in ('front', 'rear'):
            line = dominant_vibration(truth.t[tail], truth['z_' + end][tail], threshold=1e-6,
                                      f_min=50.0)
            if expect_line:
                assert line.amplitude > 5e-6 and 120.0 < line.frequency < 190.0
            else:
                assert line.amplitude < 1e-6
    assert not np.any(truth['contact_front'] | truth['contact_rear'])
