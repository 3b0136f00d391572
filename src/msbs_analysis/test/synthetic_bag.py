"""
Write a small msbs bag with rosbags from known signals (test helper, no ROS processes).

Run layout (``write_synthetic_bag``): control period ``DT``; ``pid`` until ``T_SWITCH`` with a
200 Hz anti-phase oscillation of amplitude ``AMPLITUDE`` around an offset ``OFFSET`` on both
ends; then ``geometric`` with both ends decaying in phase from ``DECAY_START`` with time
constant ``TAU``, and pitch decaying from ``PITCH_START``.

"""

from pathlib import Path

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import get_types_from_msg, get_typestore, Stores

DT = 0.0005
T_SWITCH = 2.0
T_END = 4.0
FREQUENCY = 200.0
AMPLITUDE = 0.002
OFFSET = 0.001
DECAY_START = 0.004
TAU = 0.1
PITCH_START = 0.01
LENGTH = 0.4
LIFT = 0.5
MOMENT = -0.02

MSG_DIR = Path(__file__).resolve().parents[2] / 'msbs_interfaces' / 'msg'


def typestore():
    """Return a Jazzy typestore with the project's messages."""
    types = {}
    for name in ('Measurement', 'VoltageCommand', 'PlantTruth', 'ControllerStatus'):
        types.update(get_types_from_msg((MSG_DIR / f'{name}.msg').read_text(),
                                        f'msbs_interfaces/msg/{name}'))
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(types)
    return store


def signals():
    """Return t and the true ends, pitch and strategy per step."""
    t = np.arange(int(round(T_END / DT)) + 1) * DT
    osc = AMPLITUDE * np.sin(2 * np.pi * FREQUENCY * t)
    decay = DECAY_START * np.exp(-(t - T_SWITCH) / TAU)
    pid = t < T_SWITCH
    z_front = np.where(pid, OFFSET + osc, decay)
    z_rear = np.where(pid, OFFSET - osc, decay)
    pitch = np.where(pid, np.arcsin((z_front - z_rear) / LENGTH),
                     PITCH_START * np.exp(-(t - T_SWITCH) / TAU))
    strategy = np.where(pid, 'pid', 'geometric')
    return t, z_front, z_rear, pitch, strategy


def write_synthetic_bag(path, *, scenario='synthetic', drop_status=False, invalid_every=0):
    """
    Write the synthetic run to the bag directory ``path``; return its Path.

    ``invalid_every`` > 0: every that many steps the measurement reports an invalid front
    height (``z_front`` NaN, ``z_front_valid`` false), as the sensor does for a lost line.
    """
    store = typestore()
    types = store.types
    t, z_front, z_rear, pitch, strategy = signals()
    path = Path(path)
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        writer.set_custom_data('scenario', scenario)
        writer.set_custom_data('git_commit', 'test')
        writer.set_custom_data('seed', '1')
        conns = {name: writer.add_connection(topic, msgtype, typestore=store) for name, topic,
                 msgtype in (
                     ('clock', '/clock', 'rosgraph_msgs/msg/Clock'),
                     ('truth', '/msbs/plant/truth', 'msbs_interfaces/msg/PlantTruth'),
                     ('meas', '/msbs/sensor/measurement', 'msbs_interfaces/msg/Measurement'),
                     ('cmd', '/msbs/controller/command', 'msbs_interfaces/msg/VoltageCommand'),
                     ('status', '/msbs/controller/status',
                      'msbs_interfaces/msg/ControllerStatus'))}
        time_t = types['builtin_interfaces/msg/Time']
        header_t = types['std_msgs/msg/Header']
        switches = 0
        for k, tk in enumerate(t):
            ns = int(round(tk * 1e9))
            stamp = time_t(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
            header = header_t(stamp=stamp, frame_id='')
            z_cm = 0.5 * (z_front[k] + z_rear[k])
            current_f, current_r = 5.0 + 100.0 * z_front[k], 5.1 - 100.0 * z_rear[k]
            volt_f, volt_r = 1.0 + np.sin(tk), 1.0 - np.sin(tk)
            truth = types['msbs_interfaces/msg/PlantTruth'](
                header=header, step=k, variant='nonlinear', z_cm=z_cm, pitch=pitch[k],
                z_cm_rate=0.0, pitch_rate=0.0, z_front=z_front[k], z_rear=z_rear[k],
                z_front_rate=0.0, z_rear_rate=0.0, current_front=current_f,
                current_rear=current_r, voltage_front=volt_f, voltage_rear=volt_r,
                force_front=5.0, force_rear=5.0, contact_force_front=0.0,
                contact_force_rear=0.0, aero_lift=LIFT, aero_pitching_moment=MOMENT,
                dynamic_pressure=100.0, contact_front=False, contact_rear=False,
                voltage_saturated_front=False, voltage_saturated_rear=False,
                current_limited_front=False, current_limited_rear=False, commands_missed=0,
                commands_rejected=0, failsafe_active=False, command_step=max(k - 1, 0),
                command_latency=2.0e-4, late_ticks=0)
            lost = bool(invalid_every) and k % invalid_every == invalid_every - 1
            meas = types['msbs_interfaces/msg/Measurement'](
                header=header, step=k, z_front=float('nan') if lost else z_front[k],
                z_rear=z_rear[k], current_front=current_f, current_rear=current_r,
                z_front_valid=not lost,
                z_rear_valid=True, current_front_valid=True, current_rear_valid=True)
            cmd = types['msbs_interfaces/msg/VoltageCommand'](
                header=header, step=k, voltage_front=volt_f, voltage_rear=volt_r)
            if k and strategy[k] != strategy[k - 1]:
                switches += 1
            status = types['msbs_interfaces/msg/ControllerStatus'](
                header=header, step=k, strategy=str(strategy[k]),
                previous_strategy='pid' if switches else '',
                last_switch_stamp=time_t(sec=2, nanosec=0) if switches else time_t(0, 0),
                switch_count=switches, error_names=['e_front', 'e_rear'],
                errors=np.array([z_front[k], z_rear[k]]), error_units=['m', 'm'],
                current_demand_front=float('nan'), current_demand_rear=float('nan'),
                voltage_front=volt_f, voltage_rear=volt_r, voltage_saturated_front=False,
                voltage_saturated_rear=False, failsafe_active=False, measurement_valid=True,
                invalid_measurements=0, stale_measurements=0, state_estimate=np.zeros(6),
                z_cm_estimate=z_cm, pitch_estimate=pitch[k])
            items = [('clock', types['rosgraph_msgs/msg/Clock'](clock=stamp)),
                     ('truth', truth), ('meas', meas), ('cmd', cmd)]
            if not drop_status:
                items.append(('status', status))
            for name, msg in items:
                writer.write(conns[name], ns, store.serialize_cdr(msg, msg.__msgtype__))
    return path
