"""
Static equilibrium of the suspended model (Eq. 11, generalised to any heave and pitch).

At rest (zero rates, dI/dt = 0) the end forces must carry the weight and the aerodynamic
loads (Eq. 5 with exact kinematics, Eq. 13):

    F_f + F_b = m g - F_L,        (F_f - F_b) (L/2) cos(theta) = -M,

a linear system for the two pair forces. Each force gives its pair current through Eq. 6
(F = k_m I G) and its voltage through Eq. 15/16 at steady state (u = R I).
"""

import math
from typing import NamedTuple, Optional

import numpy as np

from .params import MsbsParams
from .physics import aero_loads, fast_model

__all__ = ['Equilibrium', 'NoEquilibriumError', 'solve_equilibrium']


class NoEquilibriumError(ValueError):
    """No equilibrium exists within the stops and the amplifier limits."""


class Equilibrium(NamedTuple):
    """
    Equilibrium (operating point) of the nonlinear plant.

    Attributes
    ----------
    currents : numpy.ndarray, shape (2,)
        Pair currents ``[I_vf, I_vb]`` [A].
    voltages : numpy.ndarray, shape (2,)
        Pair voltages ``[u_vf, u_vb]`` = R I [V].
    forces : numpy.ndarray, shape (2,)
        Electromagnetic pair forces ``[F_f, F_b]`` [N], up positive.
    state : numpy.ndarray, shape (6,)
        ``[z_o, theta, 0, 0, I_vf, I_vb]``.
    z_cm : float
        Heave [m].
    pitch : float
        Pitch [rad].
    dynamic_pressure : float
        q used [Pa].

    """

    currents: np.ndarray
    voltages: np.ndarray
    forces: np.ndarray
    state: np.ndarray
    z_cm: float
    pitch: float
    dynamic_pressure: float


def solve_equilibrium(params: MsbsParams, *, z_cm: float = 0.0, pitch: float = 0.0,
                      dynamic_pressure: Optional[float] = None) -> Equilibrium:
    """
    Solve for the bias currents and voltages that hold the model at (z_cm, pitch).

    Parameters
    ----------
    params : MsbsParams
        Parameter set.
    z_cm : float
        Centre-of-mass height z_o [m].
    pitch : float
        Pitch theta [rad].
    dynamic_pressure : float, optional
        q [Pa]; default ``params.aero.dynamic_pressure``.

    Returns
    -------
    Equilibrium

    Raises
    ------
    NoEquilibriumError
        If an end lies outside the stops, a required current exceeds i_max, or the required
        voltage exceeds v_max.

    """
    z_cm = float(z_cm)
    pitch = float(pitch)
    if not (math.isfinite(z_cm) and math.isfinite(pitch)) or abs(pitch) >= 0.5 * math.pi:
        raise NoEquilibriumError(f'invalid pose z_cm={z_cm!r}, pitch={pitch!r}')
    q = params.aero.dynamic_pressure if dynamic_pressure is None else float(dynamic_pressure)
    if not math.isfinite(q) or q < 0.0:
        raise NoEquilibriumError(f'invalid dynamic pressure {dynamic_pressure!r}')
    fm = fast_model(params)
    h = fm.config.half_length
    ze1 = z_cm + h * math.sin(pitch)
    ze5 = z_cm - h * math.sin(pitch)
    s = params.stops
    for name, ze in (('front', ze1), ('rear', ze5)):
        if not s.z_min < ze < s.z_max:
            raise NoEquilibriumError(
                f'{name} end height {ze:.6g} m is outside the stops '
                f'({s.z_min:.6g} m, {s.z_max:.6g} m)')
    lift, moment = aero_loads(pitch, q, params)
    hc = h * math.cos(pitch)
    total = fm.config.mass * fm.config.gravity - lift          # F_f + F_b (Eq. 5, first row)
    diff = -moment / hc                    # F_f - F_b (Eq. 5, second row)
    forces = np.array([0.5 * (total + diff), 0.5 * (total - diff)])
    g_f = fm._g(hc, ze1, fm.config.x_front)
    g_b = -fm._g(hc, ze5, fm.config.x_rear)
    gains = np.array([fm.config.k_m * g_f, fm.config.k_m * g_b])  # k_vfi, k_vbi (Eq. 9/10) [N/A]
    if np.any(gains <= 0.0):
        raise NoEquilibriumError('a coil pair has no lifting authority at this pose')
    currents = forces / gains
    c = params.coils
    if np.any(np.abs(currents) > c.i_max):
        raise NoEquilibriumError(
            f'required currents {currents.tolist()} A exceed i_max = {c.i_max} A')
    voltages = currents * np.array([c.resistance_front, c.resistance_rear])
    if np.any(np.abs(voltages) > c.v_max):
        raise NoEquilibriumError(
            f'required voltages {voltages.tolist()} V exceed v_max = {c.v_max} V')
    state = np.array([z_cm, pitch, 0.0, 0.0, currents[0], currents[1]])
    return Equilibrium(currents=currents, voltages=voltages, forces=forces, state=state,
                       z_cm=z_cm, pitch=pitch, dynamic_pressure=q)
