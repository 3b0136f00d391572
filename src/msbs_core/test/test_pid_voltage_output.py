"""The pid strategy's voltage-output option (Eq. 38/39 with u the coil voltage)."""

from dataclasses import replace

from msbs_core.control.controller import Controller
from msbs_core.control.gains import default_gains, GainError, PidGains
from msbs_core.equilibrium import solve_equilibrium
from msbs_core.params import load_params
import numpy as np
import pytest

PARAMS = load_params()
VALID = (True, True, True, True)


def _controller(**pid):
    gains = replace(default_gains(), pid=PidGains(**{**dict(kp=1000.0, ki=0.0, kd=0.0,
                                                            n=373.0, output='voltage'), **pid}))
    return Controller(PARAMS, strategy='pid', gains=gains)


def _bias():
    eq = solve_equilibrium(PARAMS)
    return np.asarray(eq.currents, dtype=float)


def test_the_output_is_the_operating_point_voltage_plus_kp_times_the_error():
    controller = _controller()
    bias = _bias()
    u_op = PARAMS.coils.resistance_front * bias              # R I at the equilibrium
    out = controller.update(0, 0.0, (1e-3, -2e-3), bias, VALID)
    np.testing.assert_allclose(out.voltage, u_op + 1000.0 * np.array([-1e-3, 2e-3]),
                               rtol=1e-9)
    assert np.all(np.isnan(out.current_demand))               # no current loop
    assert not out.voltage_saturated.any()


def test_a_voltage_beyond_v_max_is_clipped_and_flagged():
    out = _controller(kp=1e6).update(0, 0.0, (1e-3, -1e-3), _bias(), VALID)
    np.testing.assert_allclose(out.voltage, [-PARAMS.coils.v_max, PARAMS.coils.v_max])
    assert out.voltage_saturated.all()


def test_the_default_output_is_the_current_demand_of_the_current_loop():
    assert default_gains().pid.output == 'current'
    controller = Controller(PARAMS, strategy='pid')
    out = controller.update(0, 0.0, (1e-3, -1e-3), _bias(), VALID)
    assert np.all(np.isfinite(out.current_demand))
    with pytest.raises(GainError, match='output'):
        PidGains(kp=1.0, ki=0.0, kd=0.0, n=1.0, output='force')


def test_switching_the_output_live_continues_from_the_last_voltage():
    controller = Controller(PARAMS, strategy='pid')
    bias = _bias()
    z = (2e-4, -2e-4)
    last = None
    for k in range(20):
        last = controller.update(k, k * PARAMS.timing.control_period, z, bias, VALID)
    controller.set_gains('pid', output='voltage', kp=1000.0, ki=0.0, kd=0.0)
    nxt = controller.update(20, 20 * PARAMS.timing.control_period, z, bias, VALID)
    assert np.max(np.abs(nxt.voltage - last.voltage)) < 1e-6 * PARAMS.coils.v_max
    assert np.all(np.isnan(nxt.current_demand))
