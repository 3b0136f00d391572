"""
Plant node: integrates the msbs_core plant and publishes truth, clean measurements and /clock.

Thin ROS shell around :class:`msbs_core.plant.Plant`. Two modes (parameter ``mode``):

* ``lockstep`` (default): publish step k; integrate to k+1 only when the command with
  ``step == k`` arrives, then publish k+1 from the command callback. Until the first command
  arrives, step 0 is re-published every ``republish_period`` (same stamp and step; time does
  not advance). Later, while the command of the current step k is overdue by
  ``republish_period`` (a sensor or controller restarted mid-run: a fresh node never saw
  step k), the clean measurement of step k is re-published (truth and ``/clock`` are not:
  simulated time stays paused and every step appears once in truth). ``start_step``
  (read-only) is the index of the first step, so a plant started in the middle of a run
  continues its simulated time. ``max_steps`` (0 = unlimited, settable live) pauses the plant
  at that absolute step (a step whose truth is published already is refused): it integrates
  to step ``max_steps`` and
  publishes its ``/clock`` (time has advanced; a watcher of ``/clock`` knows the plant is there
  and that the command of the step before was applied; repeated every ``republish_period``
  while paused), but withholds that step's truth and measurement until ``max_steps`` is
  raised. A runner can therefore change parameters of any
  node at an exact step (msbs_bringup.run_scenarios), and a run reproduces exactly.
* ``realtime``: every period of the steady clock (``msbs_ros_common.loop.LoopTick``; a late
  deadline is made up by stepping once per elapsed period, so simulated time keeps pace with
  wall time) the plant integrates one period with the latest command. A
  command older than ``command_timeout`` at a tick is counted in ``commands_missed`` (the last
  command is held); after ``failsafe_timeout`` without a command the fail-safe output (0 V on
  both pairs: the coils de-energise and the model settles on its lower stops) applies and
  ``failsafe_active`` is set, until a command arrives again.

In both modes PlantTruth carries the step of the latest command and its round trip
(``command_latency``: wall time from publishing the measurement of that step to receiving the
command) and, in real time, the tick deadlines served late (``late_ticks``).

Non-finite commands, or commands beyond +-``command_reject_voltage``, are rejected (the
previous command is held, ``commands_rejected`` counts them, one log line per burst).

Every message is packed by the wire layer (:mod:`msbs_ros_common.wire`) from named records:
the core's :class:`~msbs_core.plant.PlantSample` and the node's :class:`TruthStatus` and
:class:`StepStamp`, each message field taken by its name. A field added to ``PlantTruth.msg``
takes its value from the field of the same name of one of them.

``record_batch_steps`` (read-only, default 20): every ``/clock``, measurement and truth also
goes, as the same bytes, to the plant's record tap on ``msbs/record/plant_node``, that many
steps per ``RecordBatch`` (:mod:`msbs_ros_common.record_tap`), the way they reach the
recorder; the tap is published at a pause before the pause's ``/clock``.

Names, types, ranges and descriptions of the parameters:
:data:`msbs_core.node_parameters.PLANT_NODE_PARAMETERS`.
"""

import math
import time
from typing import NamedTuple

from msbs_core.node_parameters import PLANT_NODE_PARAMETERS
from msbs_core.params import default_params_path, load_params
from msbs_core.plant import Plant, PlantSample
from msbs_interfaces.msg import Measurement, PlantTruth, VoltageCommand
from msbs_ros_common.affinity import declare_cpu_affinity
from msbs_ros_common.loop import LoopTick
from msbs_ros_common.node_main import run_node
from msbs_ros_common.parameters import declare_parameters, rejection
from msbs_ros_common.priority import declare_realtime_priority
from msbs_ros_common.qos import declare_wait_for_reader, LOOP_QOS, PUBLISHER_QOS, ReaderGate
from msbs_ros_common.record_tap import record_tap
from msbs_ros_common.stamps import NS_PER_S
from msbs_ros_common.step_flushes import step_flushes
from msbs_ros_common.wire import installed
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger

__all__ = ['AllValid', 'PlantNode', 'StepStamp', 'TruthStatus', 'main']

#: Publication times of this many recent measurements are kept for PlantTruth.command_latency.
LATENCY_SLOTS = 4096
#: The plant's recorded topics, in the order of their index in its record tap.
TAPPED_TOPICS = ('/clock', 'msbs/plant/measurement', 'msbs/plant/truth')
_CLOCK, _MEASUREMENT, _TRUTH = range(3)


class StepStamp(NamedTuple):
    """The header and absolute step of one step's messages."""

    #: ``std_msgs/Header`` record (simulated time of the step, empty frame_id).
    header: tuple
    #: Absolute step index (``start_step`` on) [-].
    step: int


class TruthStatus(NamedTuple):
    """What PlantTruth carries beyond the core's PlantSample: the node's own counters."""

    header: tuple
    step: int
    #: Commands that did not arrive in time (real-time mode) since start [-].
    commands_missed: int
    #: Commands rejected (non-finite or out of range) since start, the core's included [-].
    commands_rejected: int
    #: The fail-safe output applies [-].
    failsafe_active: bool
    #: Step of the latest command received [-].
    command_step: int
    #: Its round trip [s]; -1 before the first command.
    command_latency: float
    #: Real-time ticks served late since start [-].
    late_ticks: int


class AllValid(NamedTuple):
    """The validity of the plant's clean measurement: every channel valid."""

    z_front_valid: bool = True
    z_rear_valid: bool = True
    current_front_valid: bool = True
    current_rear_valid: bool = True


_ALL_VALID = AllValid()


class PlantNode(Node):
    """ROS node wrapping :class:`msbs_core.plant.Plant` (see the module docstring)."""

    def __init__(self, **kwargs):
        """Declare parameters, load the parameter YAML, build the plant and the interfaces."""
        super().__init__('plant_node', **kwargs)
        self._specs = declare_parameters(self, PLANT_NODE_PARAMETERS)
        declare_realtime_priority(self)
        declare_cpu_affinity(self)
        declare_wait_for_reader(self)

        path = self.get_parameter('params_file').value or str(default_params_path())
        self.params = load_params(path)
        self.mode = self.get_parameter('mode').value
        self.period_ns = int(round(self.params.timing.control_period * 1e9))
        self._step0 = int(self.get_parameter('start_step').value)
        self._withheld = None
        self._cfg = {}
        for name in ('variant', 'initial_z_cm', 'initial_pitch_deg', 'dynamic_pressure',
                     'command_timeout', 'failsafe_timeout', 'republish_period',
                     'command_reject_voltage', 'max_steps'):
            self._cfg[name] = self.get_parameter(name).value
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)

        self.commands_missed = 0
        self.commands_rejected = 0
        self.failsafe_active = False
        self._rejecting = False
        self._stopped_logged = False
        self._plant = None
        self._build_plant()

        messages = installed()
        self._msg_time = messages.record('builtin_interfaces/msg/Time')
        self._msg_header = messages.record('std_msgs/msg/Header')
        self._msg_clock = messages.record('rosgraph_msgs/msg/Clock')
        self._pack_clock = messages.layout('rosgraph_msgs/msg/Clock').packer(self._msg_clock)
        self._pack_measurement = messages.layout('msbs_interfaces/msg/Measurement').packer(
            StepStamp, PlantSample, AllValid)
        self._pack_truth = messages.layout('msbs_interfaces/msg/PlantTruth').packer(
            TruthStatus, PlantSample)
        self._read_command = messages.layout('msbs_interfaces/msg/VoltageCommand').unpacker()
        self.tap = record_tap(self, TAPPED_TOPICS)
        self.clock_pub = self.create_publisher(Clock, '/clock', PUBLISHER_QOS)
        self.truth_pub = self.create_publisher(PlantTruth, 'msbs/plant/truth', PUBLISHER_QOS)
        self.meas_pub = self.create_publisher(Measurement, 'msbs/plant/measurement',
                                              PUBLISHER_QOS)
        self._reader = ReaderGate(self, (self.clock_pub, self.truth_pub, self.meas_pub),
                                  tap=self.tap)
        self.create_subscription(VoltageCommand, 'msbs/controller/command', self._on_command,
                                 LOOP_QOS, raw=True)
        self.loop_tick = None
        self.create_service(Trigger, 'msbs/plant/reset', self._on_reset)

        self._latest_command = None
        self._latest_command_time = None
        # (step, monotonic time) of each measurement published, by step % LATENCY_SLOTS
        self._sent = [(-1, 0.0)] * LATENCY_SLOTS
        self._command_step = 0
        self._command_latency = -1.0            # PlantTruth: no command yet
        self._waiting_first = True
        self._last_advance = self._wall()
        if self.mode == 'lockstep':
            self._republish_timer = self.create_timer(self._cfg['republish_period'],
                                                      self._republish)
        else:
            self._start_time = self._wall()
            self.loop_tick = LoopTick(self.params.timing.control_period, self._tick)
        # real time: the batches of the process's nodes that fall due in a step are published
        # once the plant has taken that step's command (msbs_ros_common.step_flushes)
        self._step_flushes = step_flushes(self.context)
        self._step_flushes.enabled = self.mode == 'realtime'
        if self._reader:
            self._publish(self._plant.sample())
        self.get_logger().info(
            f'plant_node: {self.mode}, variant {self._plant.variant}, dt '
            f'{self.params.timing.control_period} s, parameters {path}')

    # ------------------------------------------------------------------ helpers
    @staticmethod
    def _wall() -> float:
        """Return the steady clock [s] (command ages, time-outs; immune to clock steps)."""
        return time.monotonic()

    def _build_plant(self):
        q = self._cfg['dynamic_pressure']
        self._plant = Plant(self.params, variant=self._cfg['variant'],
                            z_cm0=self._cfg['initial_z_cm'],
                            pitch0=math.radians(self._cfg['initial_pitch_deg']),
                            dynamic_pressure=None if q < 0.0 else q)

    @property
    def plant(self) -> Plant:
        """Return the wrapped plant."""
        return self._plant

    def _validate_parameters(self, parameters):
        refused = rejection(self._specs, parameters)
        if refused is not None:
            return refused
        for p in parameters:
            if p.name == 'max_steps' and p.value and self._behind(p.value):
                return SetParametersResult(
                    successful=False,
                    reason=f'max_steps {p.value} is not ahead of the plant: step '
                           f'{self._step_now} is published already')
            if p.name == 'initial_z_cm' or p.name == 'initial_pitch_deg':
                z0 = p.value if p.name == 'initial_z_cm' else self._cfg['initial_z_cm']
                th = p.value if p.name == 'initial_pitch_deg' else self._cfg['initial_pitch_deg']
                half = 0.5 * self.params.model.magnet_length
                ends = (z0 + half * math.sin(math.radians(th)),
                        z0 - half * math.sin(math.radians(th)))
                s = self.params.stops
                if not all(s.z_min <= e <= s.z_max for e in ends):
                    return SetParametersResult(
                        successful=False,
                        reason=f'initial pose puts an end outside the stops {ends}')
            if p.name == 'dynamic_pressure' and p.value < 0.0 and p.value != -1.0:
                return SetParametersResult(successful=False,
                                           reason='dynamic_pressure must be >= 0 (or -1)')
        return SetParametersResult(successful=True)

    def _apply_parameters(self, parameters):
        for p in parameters:
            if p.name not in self._cfg:
                continue
            self._cfg[p.name] = p.value
            if p.name == 'max_steps':
                self._release_withheld()
            elif p.name == 'dynamic_pressure':
                q = self.params.aero.dynamic_pressure if p.value < 0.0 else p.value
                self._plant.set_dynamic_pressure(float(q))
                self.get_logger().info(f'dynamic pressure set to {q} Pa')
            elif p.name in ('variant', 'initial_z_cm', 'initial_pitch_deg'):
                self.get_logger().info(f'{p.name} = {p.value} (applies at the next reset)')

    def _stamp(self, step):
        """Return the Time record of ``step`` (simulated time ``step * dt``)."""
        return self._msg_time(*divmod(step * self.period_ns, NS_PER_S))

    def _clock_bytes(self, step) -> bytes:
        """Return the serialized /clock of ``step``."""
        return self._pack_clock(self._msg_clock(self._stamp(step)))

    def _publish(self, s, clock_only_if_paused=False):
        step = s.step + self._step0
        if not clock_only_if_paused:
            self._withheld = None
        if clock_only_if_paused and self._paused_at(step):
            clock = self._clock_bytes(step)
            # the recorder holds every step up to the pause before a watcher of /clock sees
            # it (and sets parameters)
            self.tap.add(_CLOCK, clock)
            self.tap.flush()
            self.clock_pub.publish(clock)
            self._withheld = s
            self._log_pause(step)
            return
        self._publish_state(s, with_clock=True)

    def _publish_state(self, s, *, with_clock=False):
        # Every message goes out as CDR bytes packed from named records (msbs_ros_common.wire):
        # converting Python messages cost more than publishing them. The measurement first:
        # it is the only one of the three on the loop's critical path.
        step = s.step + self._step0
        stamp = self._stamp(step)
        header = self._msg_header(stamp, '')
        measurement = self._pack_measurement(StepStamp(header, step), s, _ALL_VALID)
        self._sent[step % LATENCY_SLOTS] = (step, time.monotonic())
        self.meas_pub.publish(measurement)
        tap = self.tap
        tap.add(_MEASUREMENT, measurement)
        if with_clock:
            clock = self._pack_clock(self._msg_clock(stamp))
            self.clock_pub.publish(clock)
            tap.add(_CLOCK, clock)
        truth = self._pack_truth(TruthStatus(
            header=header, step=step, commands_missed=self.commands_missed,
            commands_rejected=self.commands_rejected + s.commands_rejected,
            failsafe_active=self.failsafe_active, command_step=self._command_step,
            command_latency=self._command_latency,
            late_ticks=self.loop_tick.late_ticks if self.loop_tick is not None else 0), s)
        self.truth_pub.publish(truth)
        tap.add(_TRUTH, truth)
        tap.end_step()

    def _measurement(self, s, step) -> bytes:
        """Return the serialized Measurement of the clean values of ``s`` (all valid)."""
        return self._pack_measurement(StepStamp(self._msg_header(self._stamp(step), ''), step), s,
                                      _ALL_VALID)

    def _checked_voltages(self, step, u):
        """Return the command's voltages ``u``, or None (counted, logged once per burst)."""
        limit = self._cfg['command_reject_voltage']
        u_f, u_b = u
        if math.isfinite(u_f) and math.isfinite(u_b) and abs(u_f) <= limit and abs(u_b) <= limit:
            if self._rejecting:
                self.get_logger().info('valid commands again')
            self._rejecting = False
            return u
        self.commands_rejected += 1
        if not self._rejecting:
            self.get_logger().warning(
                f'rejecting command {u} of step {step} (non-finite or |u| > {limit} V); '
                'holding the previous command')
        self._rejecting = True
        return None

    @property
    def _step_now(self) -> int:
        """Return the absolute index of the plant's current step (``start_step`` on)."""
        return self._plant.step_index + self._step0

    def _behind(self, max_steps: int) -> bool:
        """Return whether the plant can no longer pause at ``max_steps`` (its truth is out)."""
        step = self._step_now
        return max_steps < step or (max_steps == step and self._withheld is None)

    def _paused_at(self, step: int) -> bool:
        max_steps = self._cfg['max_steps']
        return bool(max_steps) and step >= max_steps

    def _log_pause(self, step):
        if not self._stopped_logged:
            self.get_logger().info(f'paused at step {step} (max_steps = {self._cfg["max_steps"]})')
            self._stopped_logged = True

    def _limit_reached(self) -> bool:
        step = self._step_now
        if self._paused_at(step):
            self._log_pause(step)
            return True
        return False

    def _release_withheld(self):
        """Publish the truth and measurement held back at a pause, once max_steps allows."""
        if self._withheld is None:
            return
        s = self._withheld
        if not self._paused_at(s.step + self._step0):
            self._withheld = None
            self._stopped_logged = False
            self._publish_state(s)

    def _held_voltages(self):
        s = self._plant.sample()
        return s.voltage_front, s.voltage_rear

    # ------------------------------------------------------------------ callbacks
    def _note_latency(self, step):
        """Record the round trip of the command answering the measurement of ``step``."""
        sent_step, sent_at = self._sent[step % LATENCY_SLOTS]
        if sent_step == step:
            self._command_step = step
            self._command_latency = time.monotonic() - sent_at

    def _on_command(self, data):
        # the VoltageCommand's CDR bytes (a raw subscription): step and the two voltages
        command = self._read_command(data)
        step, u = command.step, (command.voltage_front, command.voltage_rear)
        if self.mode == 'realtime':
            self._note_latency(step)
            u = self._checked_voltages(step, u)
            if u is not None:
                self._latest_command = u
            self._latest_command_time = self._wall()
            self._step_flushes.run()    # the step's loop is closed: its batches go out now
            return
        k = self._step_now
        if step != k:
            self.get_logger().debug(f'ignoring command for step {step} (at step {k})')
            return
        if self._limit_reached():
            return
        self._note_latency(step)
        self._waiting_first = False
        u = self._checked_voltages(step, u)
        if u is None:
            u = self._held_voltages()
        self._last_advance = self._wall()
        self._publish(self._plant.step(u), clock_only_if_paused=True)

    def _republish(self):
        if self._waiting_first:
            if self._reader:
                self._publish(self._plant.sample())
            return
        if self._withheld is not None:
            # paused at max_steps: the /clock of the pause again, for a reader that matched
            # after it (no history is kept for late readers; the recorder drops the repeat)
            clock = self._clock_bytes(self._withheld.step + self._step0)
            self.clock_pub.publish(clock)
            self.tap.add(_CLOCK, clock)
            return
        overdue = self._wall() - self._last_advance >= self._cfg['republish_period']
        if overdue and self._withheld is None and not self._limit_reached():
            # a loop node restarted mid-run waits for a step it never saw: offer it again
            s = self._plant.sample()
            step = s.step + self._step0
            measurement = self._measurement(s, step)
            self.meas_pub.publish(measurement)
            self.tap.add(_MEASUREMENT, measurement)

    def _tick(self):
        if self._limit_reached():
            return
        if not self._reader:
            self._start_time = self._wall()         # the fail-safe counts from the start
            return
        now = self._wall()
        last = self._latest_command_time
        age = now - (last if last is not None else self._start_time)
        if age > self._cfg['failsafe_timeout']:
            if not self.failsafe_active:
                self.get_logger().warning(
                    f'no command for {age:.3f} s: fail-safe output 0 V on both pairs')
            self.failsafe_active = True
            u = (0.0, 0.0)
        else:
            if self.failsafe_active:
                self.get_logger().info('commands again: fail-safe cleared')
            self.failsafe_active = False
            if age > self._cfg['command_timeout']:
                self.commands_missed += 1
            u = self._latest_command if self._latest_command is not None \
                else self._held_voltages()
        self._publish(self._plant.step(u), clock_only_if_paused=True)

    def flush_batches(self):
        """Publish the record tap not yet full (before a stop)."""
        self.tap.flush()

    def _on_reset(self, request, response):
        del request
        self.flush_batches()
        try:
            self._build_plant()
        except ValueError as exc:
            response.success = False
            response.message = f'reset failed: {exc}'
            return response
        self._waiting_first = True
        self._stopped_logged = False
        self.failsafe_active = False
        self._latest_command = None
        self._latest_command_time = None
        if self.mode == 'realtime':
            self._start_time = self._wall()
        self._publish(self._plant.sample())
        response.success = True
        response.message = (f'reset to z_cm={self._cfg["initial_z_cm"]} m, pitch='
                            f'{self._cfg["initial_pitch_deg"]} deg, variant '
                            f'{self._plant.variant}')
        return response


def main(args=None):
    """Run the plant node."""
    return run_node(PlantNode, args, name='plant_node', fatal=(ValueError,))


if __name__ == '__main__':
    main()
