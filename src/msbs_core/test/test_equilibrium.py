"""Tests of the static equilibrium (msbs_core.equilibrium)."""

from msbs_core.equilibrium import NoEquilibriumError, solve_equilibrium
from msbs_core.params import load_params, override_params
from msbs_core.physics import aero_loads, loads, state_derivative
import numpy as np
import pytest

PARAMS = load_params()


@pytest.mark.parametrize('z_cm, pitch, q', [(0.0, 0.0, 0.0), (0.004, 0.0, 0.0),
                                            (-0.003, 0.0099, 0.0), (0.002, -0.02, 5000.0)])
def test_equilibrium_forces_balance_gravity_and_aero(z_cm, pitch, q):
    eq = solve_equilibrium(PARAMS, z_cm=z_cm, pitch=pitch, dynamic_pressure=q)
    # evaluate the forces again through the physics (independent path)
    ld = loads(eq.state, PARAMS, dynamic_pressure=q)
    weight = PARAMS.model.mass * PARAMS.gravity
    lift, moment = aero_loads(pitch, q, PARAMS)
    assert abs(ld.force_front + ld.force_rear + lift - weight) <= 1e-9 * weight
    half = 0.5 * PARAMS.model.magnet_length
    torque = (ld.force_front - ld.force_rear) * half * np.cos(pitch) + moment
    assert abs(torque) <= 1e-9 * weight * half
    dx = state_derivative(eq.state, eq.voltages, PARAMS, dynamic_pressure=q)
    assert np.max(np.abs(dx)) < 1e-9
    assert np.allclose(eq.forces, [ld.force_front, ld.force_rear], rtol=1e-12)


def test_nominal_bias_current_is_about_five_amperes():
    eq = solve_equilibrium(PARAMS)
    assert np.all(np.abs(eq.currents - 5.0) < 0.1)
    assert np.allclose(eq.voltages, eq.currents * PARAMS.coils.resistance_front)


def test_pose_outside_the_stops_has_no_equilibrium():
    with pytest.raises(NoEquilibriumError, match='stops'):
        solve_equilibrium(PARAMS, z_cm=0.02)


def test_too_heavy_model_exceeds_the_current_limit():
    heavy = override_params(PARAMS, {'model.mass': 10.0})
    with pytest.raises(NoEquilibriumError, match='i_max'):
        solve_equilibrium(heavy)


def test_voltage_limit_is_checked():
    weak = override_params(PARAMS, {'coils.v_max': 1.0})
    with pytest.raises(NoEquilibriumError, match='v_max'):
        solve_equilibrium(weak)
