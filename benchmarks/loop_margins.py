"""
Loop margins of the default current-demand PIDs on the heave and pitch modes (docs/control.md).

Run from the repository root:

    PYTHONPATH=src/msbs_core .venv/bin/python benchmarks/loop_margins.py

Discrete-time loop at the control period, as implemented: mode plant (ZOH of the linear model
of Eq. 20-22 restricted to the heave or pitch mode), one-sample sensor latency on position and
current, the PI current loop on the measured current, the PID of Eq. 38 (backward-Euler
derivative filter on the measurement, forward-Euler integrator). The loop is broken at the
current demand. Prints the crossover frequency, phase margin, gain margin (at the first phase
crossover above the crossover) and the largest closed-loop eigenvalue modulus per step.
"""

import math

import numpy as np
import scipy.linalg

from msbs_core.control.gains import default_gains
from msbs_core.linearization import analytic_linear_model
from msbs_core.params import load_params


def _mode_matrices(b, w2, inductance, resistance, dt):
    a = np.array([[0, 1, 0], [w2, 0, b], [0, 0, -resistance / inductance]])
    bb = np.array([[0], [0], [1 / inductance]])
    m = scipy.linalg.expm(np.block([[a, bb], [np.zeros((1, 4))]]) * dt)
    return m[:3, :3], m[:3, 3]


def _loop(b, w2, gains, omega_c, inductance, resistance, dt):
    ad, bd = _mode_matrices(b, w2, inductance, resistance, dt)
    kpc, kic = inductance * omega_c, resistance * omega_c
    kp, ki, kd, n = gains

    def f(x, v):
        z, zd, i, zm, im, xi, dp, ypm, xc = x
        d = (dp - kd * n * (zm - ypm)) / (1 + n * dt)
        pid_out = kp * (-zm) + xi + d
        u = kpc * (v - im) + xc
        xp = ad @ np.array([z, zd, i]) + bd * u
        return np.array([*xp, z, i, xi + dt * ki * (-zm), d, zm, xc + dt * kic * (v - im)]), \
            pid_out

    eye = np.eye(9)
    a = np.column_stack([f(eye[k], 0.0)[0] for k in range(9)])
    bb = f(np.zeros(9), 1.0)[0][:, None]
    c = np.array([f(eye[k], 0.0)[1] for k in range(9)])[None, :]
    return a, bb, c


def margins(b, w2, gains, omega_c, inductance, resistance, dt):
    """Return (crossover [rad/s], PM [deg], GM [-], phase crossover [Hz], max |eig| closed)."""
    a, bb, c = _loop(b, w2, gains, omega_c, inductance, resistance, dt)
    w = np.logspace(0, math.log10(math.pi / dt * 0.99), 8000)
    resp = np.array([-(c @ np.linalg.solve(np.exp(1j * x * dt) * np.eye(9) - a, bb))[0, 0]
                     for x in w])
    mag = np.abs(resp)
    down = np.nonzero((mag[:-1] >= 1) & (mag[1:] < 1))[0][-1]
    pm = (math.degrees(np.angle(resp[down])) + 360.0) % 360.0 - 180.0
    im = np.imag(resp)
    cross = [k for k in np.nonzero(np.sign(im[:-1]) != np.sign(im[1:]))[0]
             if np.real(resp[k]) < 0 and w[k] > w[down]]
    gm = 1.0 / mag[cross[0]] if cross else math.inf
    f180 = w[cross[0]] / (2 * math.pi) if cross else math.nan
    closed = a + bb @ c                                  # v = pid_out closes the loop
    return w[down], pm, gm, f180, float(np.max(np.abs(np.linalg.eigvals(closed))))


def main():
    """Print the margins of the default pid and geometric gains on both modes."""
    params = load_params()
    lin = analytic_linear_model(params)
    dt = params.timing.control_period
    inductance, resistance = params.coils.inductance_front, params.coils.resistance_front
    heave = (lin.A[1, 2] + lin.A[1, 5], lin.A[1, 0] + lin.A[1, 3])
    pitch = (lin.A[1, 2] - lin.A[1, 5], lin.A[1, 0] - lin.A[1, 3])
    g = default_gains()
    omega_c = 2 * math.pi * g.current_loop.bandwidth
    half = 0.5 * params.model.magnet_length
    geo = g.geometric
    cases = [
        ('pid, heave mode', heave, (g.pid.kp, g.pid.ki, g.pid.kd, g.pid.n)),
        ('pid, pitch mode', pitch, (g.pid.kp, g.pid.ki, g.pid.kd, g.pid.n)),
        ('geometric z_c', heave, (geo.kp_z, geo.ki_z, geo.kd_z, geo.n_z)),
        # theta = (z1 - z5) / L_per for small angles: the theta PID acts on 2 d / L_per
        ('geometric theta', pitch, (geo.kp_theta / half, geo.ki_theta / half,
                                    geo.kd_theta / half, geo.n_theta)),
    ]
    print('| loop | crossover [rad/s] | phase margin [deg] | gain margin [dB] | '
          'phase crossover [Hz] | max closed-loop abs(eig) per step |')
    print('|---|---|---|---|---|---|')
    for name, (b, w2), gains in cases:
        wx, pm, gm, f180, rho = margins(b, w2, gains, omega_c, inductance, resistance, dt)
        print(f'| {name} | {wx:.0f} | {pm:.0f} | {20 * math.log10(gm):.1f} | {f180:.0f} | '
              f'{rho:.4f} |')


if __name__ == '__main__':
    main()
