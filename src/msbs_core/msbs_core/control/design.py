"""
Gain design on the discrete loop the controller runs: modes, pole placement, loop shaping.

The outer PIDs of ``pid`` and ``geometric`` act on one mode of the linear model (Eq. 20-22)
each: the heave mode (both ends together, z_c) or the pitch mode (ends opposite,
d = (z_e1 - z_e5)/2 = theta L_per/2 for small angles). Seen from the PID, a mode is the
discrete loop the nodes run (:func:`mode_plant`):

* the mode's rigid body y'' = a y + b i (a, b from the controller's linear model) and the
  coil L di/dt = u - R i, discretised with a zero-order hold at the control period;
* the PI current loop of :mod:`~msbs_core.control.current_loop` (kp = L w_c, ki = R w_c,
  forward-Euler integrator) on the current measured one period late;
* the position measured one period late (the sensor latency).

The PID of Eq. 38 (:mod:`~msbs_core.control.pid`: backward-Euler derivative filter on the
measurement, forward-Euler integrator, proportional action on b r - y) closes it. Its
feedback part C(z) = kp + ki T/(z - 1) + kd N (z - 1)/((1 + N T) z - 1) enters the
characteristic equation 1 + P(z) C(z) = 0 linearly, so three closed-loop poles can be placed
exactly by solving three linear equations (:func:`place_pid`); the remaining poles (current
loop, filter, latency) are checked to be faster. The setpoint weight b puts the zero of the
reference path onto the integral pole, so that the reference response is that of the placed
oscillatory pair alone (:func:`design_geometric`).

Design rules (values in :mod:`~msbs_core.control.gains`, reasoning in ``docs/control.md``):

* ``geometric``: both feature channels get the same closed-loop poles (a pair at
  ``bandwidth`` with ``damping`` and a slow integral pole), so a set-point step of one end
  moves the other end only by what the unplaced poles differ (decoupled tracking);
* ``pid`` (per end, the paper's independent controllers): loop shaping on the heave mode
  alone, the stiffest loop with the textbook minimum margins (:func:`design_pid`); the pitch
  mode sees 2.37 times the heave mode's plant gain with the same PID, which is why it
  oscillates.
"""

import math
from typing import NamedTuple, Tuple

import numpy as np
import scipy.linalg

from ..linearization import analytic_linear_model
from ..params import MsbsParams

__all__ = [
    'GeometricDesign',
    'ModePlant',
    'PidDesign',
    'closed_loop_poles',
    'design_geometric',
    'design_pid',
    'loop_frequency_response',
    'mode_plant',
    'place_pid',
]


class ModePlant(NamedTuple):
    """Discrete loop from the current-deviation demand to the measured mode coordinate."""

    #: State matrix, shape (6, 6): [y, dy/dt, i, y measured, i measured, current-loop integral].
    A: np.ndarray
    #: Input matrix (demand [A]), shape (6, 1).
    B: np.ndarray
    #: Output matrix (measured y [m]), shape (1, 6).
    C: np.ndarray
    #: Control period [s].
    dt: float
    #: Open-loop stiffness a [1/s^2] and input gain b [m/(A s^2)] of y'' = a y + b i.
    a: float
    b: float


def _mode_coefficients(params: MsbsParams, mode: str) -> Tuple[float, float]:
    lin = analytic_linear_model(params)
    A = lin.A
    if mode == 'heave':
        return A[1, 0] + A[1, 3], A[1, 2] + A[1, 5]
    if mode == 'pitch':
        return A[1, 0] - A[1, 3], A[1, 2] - A[1, 5]
    raise ValueError(f"mode must be 'heave' or 'pitch', got {mode!r}")


def mode_plant(params: MsbsParams, mode: str, current_bandwidth: float) -> ModePlant:
    """
    Return the discrete loop of one mode as the PID sees it (module docstring).

    Parameters
    ----------
    params : MsbsParams
        The controller's model (front coil values are used for the coil of the mode).
    mode : {'heave', 'pitch'}
        Heave: y = z_c, i = the current deviation of both pairs. Pitch: y = d = (z_e1 -
        z_e5)/2, i = the differential current (front +i, rear -i).
    current_bandwidth : float
        Bandwidth of the PI current loop [Hz].

    Returns
    -------
    ModePlant

    """
    a, b = _mode_coefficients(params, mode)
    dt = float(params.timing.control_period)
    L = float(params.coils.inductance_front)
    R = float(params.coils.resistance_front)
    ac = np.array([[0.0, 1.0, 0.0], [a, 0.0, b], [0.0, 0.0, -R / L]])
    bc = np.array([[0.0], [0.0], [1.0 / L]])
    m = scipy.linalg.expm(np.block([[ac, bc], [np.zeros((1, 4))]]) * dt)   # ZOH
    ad, bd = m[:3, :3], m[:3, 3]
    omega = 2.0 * math.pi * float(current_bandwidth)
    kpc, kic = L * omega, R * omega
    # u = kpc (v - i_m) + x_c; x_c+ = x_c + dt kic (v - i_m); y_m+ = y; i_m+ = i
    A = np.zeros((6, 6))
    B = np.zeros((6, 1))
    A[:3, :3] = ad
    A[:3, 4] = -kpc * bd
    A[:3, 5] = bd
    B[:3, 0] = kpc * bd
    A[3, 0] = 1.0
    A[4, 2] = 1.0
    A[5, 4] = -dt * kic
    A[5, 5] = 1.0
    B[5, 0] = dt * kic
    C = np.zeros((1, 6))
    C[0, 3] = 1.0
    return ModePlant(A, B, C, dt, float(a), float(b))


def _plant_at(plant: ModePlant, z: complex) -> complex:
    n = plant.A.shape[0]
    return complex((plant.C @ np.linalg.solve(z * np.eye(n) - plant.A, plant.B))[0, 0])


def _pid_terms(z: complex, dt: float, n: float) -> np.ndarray:
    """Return the factors of (kp, ki, kd) in the feedback part C(z) of the PID."""
    return np.array([1.0, dt / (z - 1.0), n * (z - 1.0) / ((1.0 + n * dt) * z - 1.0)])


def place_pid(plant: ModePlant, poles, n: float) -> Tuple[float, float, float]:
    """
    Return (kp, ki, kd) that put three closed-loop poles at ``poles`` [rad/s, s-plane].

    Solves 1 + P(z_i) C(z_i) = 0 at z_i = exp(s_i T) (linear in the gains); a complex pole
    must be given with its conjugate, which adds no equation.

    Parameters
    ----------
    plant : ModePlant
        The discrete loop (:func:`mode_plant`).
    poles : sequence of complex
        Three s-plane poles (a conjugate pair and a real one, or three real ones).
    n : float
        Derivative filter coefficient N [rad/s].

    Raises
    ------
    ValueError
        If the poles are not three, or the solution has a negative gain.

    """
    poles = [complex(p) for p in poles]
    if len(poles) != 3:
        raise ValueError(f'three poles are needed, got {len(poles)}')
    rows, rhs = [], []
    used = []
    for s in poles:
        if any(abs(s - np.conj(u)) < 1e-12 and abs(s.imag) > 0 for u in used):
            continue
        used.append(s)
        z = np.exp(s * plant.dt)
        p = _plant_at(plant, z)
        row = p * _pid_terms(z, plant.dt, n)                   # P C = -1
        rows.append(row.real)
        rhs.append(-1.0)
        if abs(s.imag) > 0:
            rows.append(row.imag)
            rhs.append(0.0)
    gains = np.linalg.solve(np.array(rows), np.array(rhs))
    if np.any(gains < 0.0):
        raise ValueError(f'poles {poles} need negative PID gains {gains}')
    return tuple(float(g) for g in gains)


def _closed_loop(plant: ModePlant, kp: float, ki: float, kd: float, n: float):
    """Return (A, B_r) of the loop closed by the PID, input the reference r (weight 1)."""
    dt = plant.dt
    a, b, c = plant.A, plant.B, plant.C
    k = a.shape[0]
    # controller states: integral I, filter D, previous measurement y_prev
    A = np.zeros((k + 3, k + 3))
    B = np.zeros((k + 3, 1))
    ym = c[0]
    # D_k = (D_{k-1} - kd N (y_k - y_{k-1})) / (1 + N dt), evaluated at step k
    d_row = np.zeros(k + 3)
    d_row[k + 1] = 1.0 / (1.0 + n * dt)
    d_row[:k] -= kd * n * ym / (1.0 + n * dt)
    d_row[k + 2] += kd * n / (1.0 + n * dt)
    u_row = d_row.copy()
    u_row[:k] -= kp * ym
    u_row[k] += 1.0                                           # v = kp (r - y) + I + D
    A[:k, :] = b @ u_row[None, :]
    A[:k, :k] += a
    B[:k, 0] = b[:, 0] * kp
    A[k, :k] -= dt * ki * ym
    A[k, k] += 1.0
    B[k, 0] = dt * ki
    A[k + 1, :] = d_row
    A[k + 2, :k] = ym
    return A, B


def closed_loop_poles(plant: ModePlant, kp: float, ki: float, kd: float, n: float
                      ) -> np.ndarray:
    """Return the closed-loop eigenvalues (z-plane) of the mode under a PID."""
    return np.linalg.eigvals(_closed_loop(plant, kp, ki, kd, n)[0])


def loop_frequency_response(plant: ModePlant, kp: float, ki: float, kd: float, n: float,
                            omega) -> np.ndarray:
    """
    Return the loop gain P(e^{jwT}) C(e^{jwT}) (broken at the demand) at ``omega`` [rad/s].

    The negative-feedback loop transfer function whose margins are the mode's margins.
    """
    omega = np.atleast_1d(np.asarray(omega, dtype=float))
    out = np.empty(omega.shape, dtype=complex)
    for k, w in enumerate(omega):
        z = np.exp(1j * w * plant.dt)
        out[k] = _plant_at(plant, z) * (np.array([kp, ki, kd]) @ _pid_terms(z, plant.dt, n))
    return out


def _margins(plant, kp, ki, kd, n):
    """Return (crossover [rad/s], PM [deg], GM [-]) of the discrete loop (numerical)."""
    w = np.logspace(0.5, math.log10(math.pi / plant.dt * 0.999), 4000)
    resp = loop_frequency_response(plant, kp, ki, kd, n, w)
    mag = np.abs(resp)
    down = np.nonzero((mag[:-1] >= 1.0) & (mag[1:] < 1.0))[0]
    if down.size == 0:
        return math.nan, math.nan, math.nan
    k = down[-1]
    pm = (math.degrees(np.angle(resp[k])) + 360.0) % 360.0 - 180.0
    im = np.imag(resp)
    cross = [j for j in np.nonzero(np.sign(im[:-1]) != np.sign(im[1:]))[0]
             if np.real(resp[j]) < 0 and w[j] > w[k]]
    gm = 1.0 / mag[cross[0]] if cross else math.inf
    return float(w[k]), float(pm), float(gm)


class GeometricDesign(NamedTuple):
    """Gains of both geometric channels and the poles they were placed at."""

    kp_z: float
    ki_z: float
    kd_z: float
    b_z: float
    kp_theta: float
    ki_theta: float
    kd_theta: float
    b_theta: float
    n: float
    #: Placed s-plane poles [rad/s].
    poles: Tuple[complex, complex, complex]
    #: Largest |z| of the closed-loop poles not placed, per channel (z_c, theta); 0.990 is the
    #: coil pole exp(-R T / L), cancelled by the PI current loop's zero (not excited).
    other_pole_radius: Tuple[float, float]


def design_geometric(params: MsbsParams, *, bandwidth: float, damping: float,
                     integral_pole: float, n: float, current_bandwidth: float
                     ) -> GeometricDesign:
    """
    Place the same closed-loop poles in the z_c and theta channels of ``geometric``.

    Poles: the pair bandwidth (-damping +- j sqrt(1 - damping^2)) and -integral_pole
    [rad/s]. The theta channel acts on theta = 2 d / L_per, so its gains are the pitch-mode
    gains times L_per/2. The setpoint weight b = (ki T / (1 - exp(-integral_pole T)) + a/b)
    / kp cancels the integral pole in the reference response, which also contains the bias
    feed-forward -(a/b) r of the re-linearised setpoints.

    Parameters
    ----------
    params : MsbsParams
        The controller's model.
    bandwidth : float
        Natural frequency of the placed pair [rad/s].
    damping : float
        Its damping ratio, 0 < damping < 1.
    integral_pole : float
        The slow real pole [rad/s], > 0.
    n : float
        Derivative filter coefficient N [rad/s].
    current_bandwidth : float
        Current-loop bandwidth [Hz].

    Returns
    -------
    GeometricDesign

    """
    if not 0.0 < damping < 1.0:
        raise ValueError(f'damping must be in (0, 1), got {damping!r}')
    w = float(bandwidth)
    wd = w * math.sqrt(1.0 - damping ** 2)
    poles = (complex(-damping * w, wd), complex(-damping * w, -wd), complex(-integral_pole))
    half = 0.5 * float(params.model.magnet_length)
    out = {}
    radius = []
    for name, mode, scale in (('z', 'heave', 1.0), ('theta', 'pitch', half)):
        plant = mode_plant(params, mode, current_bandwidth)
        kp, ki, kd = place_pid(plant, poles, n)
        eig = closed_loop_poles(plant, kp, ki, kd, n)
        placed = np.exp(np.array(poles) * plant.dt)
        rest = [e for e in eig if np.min(np.abs(placed - e)) > 1e-6]
        radius.append(float(max(abs(e) for e in rest)))
        dt = plant.dt
        # the reference path: kp b r + ki T/(z - 1) r plus the bias feed-forward of the new
        # setpoints, -(a/b) r (the controller re-linearises at them): its zero is put on the
        # integral pole
        weight = (ki * dt / (1.0 - math.exp(-integral_pole * dt)) + plant.a / plant.b) / kp
        out.update({f'kp_{name}': kp * scale, f'ki_{name}': ki * scale,
                    f'kd_{name}': kd * scale, f'b_{name}': weight})
    return GeometricDesign(**out, n=float(n), poles=poles,
                           other_pole_radius=tuple(radius))


class PidDesign(NamedTuple):
    """Per-end PID designed on the heave mode, with its margins on both modes."""

    kp: float
    ki: float
    kd: float
    n: float
    #: Heave-mode crossover [rad/s], phase margin [deg], gain margin [-].
    heave_margins: Tuple[float, float, float]
    #: The same PID on the pitch mode.
    pitch_margins: Tuple[float, float, float]


def design_pid(params: MsbsParams, *, crossover: float, derivative_ratio: float,
               integral_ratio: float, n: float, current_bandwidth: float) -> PidDesign:
    """
    Loop-shape the per-end PID on the heave mode for a stated crossover.

    The PID's zeros sit at fixed fractions of the crossover w_x: the PD zero at
    w_x / ``derivative_ratio`` (kd = kp derivative_ratio / w_x), the integral zero at
    w_x / ``integral_ratio`` (ki = kp w_x / integral_ratio), and kp makes |P C| = 1 at w_x
    on the discrete heave loop. The margins of the result on both modes are returned
    (the pitch mode sees the same PID with 2.37 times the plant gain).

    Parameters
    ----------
    params : MsbsParams
        The controller's model.
    crossover : float
        Heave-loop crossover w_x [rad/s].
    derivative_ratio, integral_ratio : float
        w_x over the PD zero and over the integral zero [-].
    n : float
        Derivative filter coefficient N [rad/s].
    current_bandwidth : float
        Current-loop bandwidth [Hz].

    Returns
    -------
    PidDesign

    """
    heave = mode_plant(params, 'heave', current_bandwidth)
    pitch = mode_plant(params, 'pitch', current_bandwidth)
    wx = float(crossover)
    z = np.exp(1j * wx * heave.dt)
    kd_per_kp = derivative_ratio / wx
    ki_per_kp = wx / integral_ratio
    shape = np.array([1.0, ki_per_kp, kd_per_kp]) @ _pid_terms(z, heave.dt, n)
    kp = 1.0 / abs(_plant_at(heave, z) * shape)
    ki, kd = kp * ki_per_kp, kp * kd_per_kp
    return PidDesign(float(kp), float(ki), float(kd), float(n),
                     _margins(heave, kp, ki, kd, n), _margins(pitch, kp, ki, kd, n))
