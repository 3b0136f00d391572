"""
Write small msbs bags with rosbags from known signals (test helper, no ROS processes).

Run layout (``write_synthetic_bag``): control period ``DT``; ``pid`` until ``T_SWITCH`` with a
200 Hz anti-phase oscillation of amplitude ``AMPLITUDE`` around an offset ``OFFSET`` on both
ends; then ``geometric`` with both ends decaying in phase from ``DECAY_START`` with time
constant ``TAU``, and pitch decaying from ``PITCH_START``.

The messages are built by field name (:func:`message`): a field the signals do not set is
zero (empty for strings and sequences), so that a field added to a definition needs no change
here. :func:`write_bag` writes given serialized messages under connections of any typestore
(the definitions a bag declares need not be those its messages were packed with).
"""

from pathlib import Path

from msbs_ros_common.wire import project_typestore
import numpy as np
from rosbags.interfaces import Nodetype
from rosbags.rosbag2 import StoragePlugin, Writer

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
#: Topic -> type of the bag's connections.
TOPICS = {
    '/clock': 'rosgraph_msgs/msg/Clock',
    '/msbs/plant/truth': 'msbs_interfaces/msg/PlantTruth',
    '/msbs/sensor/measurement': 'msbs_interfaces/msg/Measurement',
    '/msbs/controller/command': 'msbs_interfaces/msg/VoltageCommand',
    '/msbs/controller/status': 'msbs_interfaces/msg/ControllerStatus',
}


def typestore(msg_dir=MSG_DIR):
    """Return a Jazzy typestore with the project's messages (of ``msg_dir``)."""
    return project_typestore(msg_dir)


def _zero(store, node, detail):
    if node == Nodetype.NAME:
        return message(store, detail)
    if node == Nodetype.BASE:
        return '' if detail[0] == 'string' else False if detail[0] == 'bool' else 0
    (_, inner), count = detail
    if inner[0] == 'string':
        return [''] * (count if node == Nodetype.ARRAY else 0)
    dtype = np.uint8 if inner[0] in ('char', 'byte') else np.dtype(
        'bool' if inner[0] == 'bool' else inner[0])
    return np.zeros(count if node == Nodetype.ARRAY else 0, dtype=dtype)


def message(store, typename, **values):
    """Return a rosbags message of ``typename``: ``values`` by name, every other field zero."""
    fields = {name: values.pop(name) if name in values else _zero(store, node, detail)
              for name, (node, detail) in store.fielddefs[typename][1]}
    if values:
        raise TypeError(f'{typename} has no field {", ".join(sorted(values))}')
    return store.types[typename](**fields)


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


def write_bag(path, store, topics, messages, *, custom=None):
    """
    Write serialized messages to the rosbag2 MCAP bag directory ``path``; return its Path.

    Parameters
    ----------
    path : str or pathlib.Path
        Bag directory to create.
    store : rosbags Typestore
        The definitions the connections declare (``metadata.yaml`` and the MCAP schemas).
    topics : mapping of str to str
        Topic -> type name of each connection.
    messages : iterable of (str, int, bytes)
        Topic, log time [ns] and CDR bytes of each message, in order.
    custom : mapping of str to str, optional
        Custom metadata.

    """
    path = Path(path)
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        for key, value in (custom or {}).items():
            writer.set_custom_data(key, value)
        conns = {topic: writer.add_connection(topic, msgtype, typestore=store)
                 for topic, msgtype in topics.items()}
        for topic, stamp_ns, data in messages:
            writer.write(conns[topic], stamp_ns, data)
    return path


def _synthetic_messages(store, *, drop_status, invalid_every):
    t, z_front, z_rear, pitch, strategy = signals()
    switches = 0
    for k, tk in enumerate(t):
        ns = int(round(tk * 1e9))
        stamp = message(store, 'builtin_interfaces/msg/Time', sec=ns // 1_000_000_000,
                        nanosec=ns % 1_000_000_000)
        header = message(store, 'std_msgs/msg/Header', stamp=stamp)
        z_cm = 0.5 * (z_front[k] + z_rear[k])
        current_f, current_r = 5.0 + 100.0 * z_front[k], 5.1 - 100.0 * z_rear[k]
        volt_f, volt_r = 1.0 + np.sin(tk), 1.0 - np.sin(tk)
        truth = message(
            store, 'msbs_interfaces/msg/PlantTruth', header=header, step=k,
            variant='nonlinear', z_cm=z_cm, pitch=pitch[k], z_front=z_front[k],
            z_rear=z_rear[k], current_front=current_f, current_rear=current_r,
            voltage_front=volt_f, voltage_rear=volt_r, force_front=5.0, force_rear=5.0,
            aero_lift=LIFT, aero_pitching_moment=MOMENT, dynamic_pressure=100.0,
            command_step=max(k - 1, 0), command_latency=2.0e-4)
        lost = bool(invalid_every) and k % invalid_every == invalid_every - 1
        meas = message(
            store, 'msbs_interfaces/msg/Measurement', header=header, step=k,
            z_front=float('nan') if lost else z_front[k], z_rear=z_rear[k],
            current_front=current_f, current_rear=current_r, z_front_valid=not lost,
            z_rear_valid=True, current_front_valid=True, current_rear_valid=True)
        cmd = message(store, 'msbs_interfaces/msg/VoltageCommand', header=header, step=k,
                      voltage_front=volt_f, voltage_rear=volt_r)
        if k and strategy[k] != strategy[k - 1]:
            switches += 1
        status = message(
            store, 'msbs_interfaces/msg/ControllerStatus', header=header, step=k,
            strategy=str(strategy[k]), previous_strategy='pid' if switches else '',
            last_switch_stamp=message(store, 'builtin_interfaces/msg/Time',
                                      sec=2 if switches else 0),
            switch_count=switches, error_names=['e_front', 'e_rear'],
            errors=np.array([z_front[k], z_rear[k]]), error_units=['m', 'm'],
            current_demand_front=float('nan'), current_demand_rear=float('nan'),
            voltage_front=volt_f, voltage_rear=volt_r, measurement_valid=True,
            state_estimate=np.zeros(6), z_cm_estimate=z_cm, pitch_estimate=pitch[k])
        items = [('/clock', message(store, 'rosgraph_msgs/msg/Clock', clock=stamp)),
                 ('/msbs/plant/truth', truth), ('/msbs/sensor/measurement', meas),
                 ('/msbs/controller/command', cmd)]
        if not drop_status:
            items.append(('/msbs/controller/status', status))
        for topic, msg in items:
            yield topic, ns, store.serialize_cdr(msg, msg.__msgtype__)


def write_synthetic_bag(path, *, scenario='synthetic', drop_status=False, invalid_every=0):
    """
    Write the synthetic run to the bag directory ``path``; return its Path.

    ``invalid_every`` > 0: every that many steps the measurement reports an invalid front
    height (``z_front`` NaN, ``z_front_valid`` false), as the sensor does for a lost line.
    """
    store = typestore()
    return write_bag(path, store, TOPICS,
                     _synthetic_messages(store, drop_status=drop_status,
                                         invalid_every=invalid_every),
                     custom={'scenario': scenario, 'git_commit': 'test', 'seed': '1'})
