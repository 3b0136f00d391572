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

``batch_steps`` (read-only, default 1) above 1: the truth goes out ``batch_steps`` steps per
PlantTruthBatch on ``msbs/plant/truth_batch`` instead of one PlantTruth per step on
``msbs/plant/truth`` (``msbs_ros_common.batch.BatchPublisher``; docs/qos.md); the
measurement and ``/clock`` stay per step.

``record_batch_steps`` (read-only, default 20; 0: none): every ``/clock``, measurement and truth
also goes, as the same bytes, to the plant's record tap on ``msbs/record/plant_node``, that
many steps per ``RecordBatch`` (:mod:`msbs_ros_common.record_tap`), for a recorder that reads
the taps; the tap is published at a pause before the pause's ``/clock``.

Names, types, ranges and descriptions of the parameters:
:data:`msbs_core.node_parameters.PLANT_NODE_PARAMETERS`.
"""

import math
import time

from msbs_core.node_parameters import PLANT_NODE_PARAMETERS
from msbs_core.params import default_params_path, load_params
from msbs_core.plant import Plant, PlantSample
from msbs_interfaces.msg import Measurement, PlantTruth, PlantTruthBatch, VoltageCommand
from msbs_ros_common.affinity import declare_cpu_affinity
from msbs_ros_common.batch import BatchPublisher
from msbs_ros_common.cdr import (
    CLOCK, ENCAPSULATION, MEASUREMENT, read_command, string_values, truth_layout)
from msbs_ros_common.loop import LoopTick
from msbs_ros_common.node_main import run_node
from msbs_ros_common.parameters import declare_parameters, rejection
from msbs_ros_common.priority import declare_realtime_priority
from msbs_ros_common.qos import declare_wait_for_reader, LOOP_QOS, PUBLISHER_QOS, ReaderGate
from msbs_ros_common.record_tap import record_tap
from msbs_ros_common.stamps import NS_PER_S
from msbs_ros_common.step_flushes import step_flushes
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger

__all__ = ['PlantNode', 'main']

#: Publication times of this many recent measurements are kept for PlantTruth.command_latency.
LATENCY_SLOTS = 4096
#: PlantTruth fields copied from msbs_core.plant.PlantSample (same names), floats and flags.
TRUTH_FLOATS = ('z_cm', 'pitch', 'z_cm_rate', 'pitch_rate', 'z_front', 'z_rear',
                'z_front_rate', 'z_rear_rate', 'current_front', 'current_rear',
                'voltage_front', 'voltage_rear', 'force_front', 'force_rear',
                'contact_force_front', 'contact_force_rear', 'aero_lift',
                'aero_pitching_moment', 'dynamic_pressure')
TRUTH_FLAGS = ('contact_front', 'contact_rear', 'voltage_saturated_front',
               'voltage_saturated_rear', 'current_limited_front', 'current_limited_rear')
#: Where those fields are in a PlantSample: one run of fields, in PlantTruth's order.
TRUTH_FIELDS = slice(PlantSample._fields.index(TRUTH_FLOATS[0]),
                     PlantSample._fields.index(TRUTH_FLAGS[-1]) + 1)
if PlantSample._fields[TRUTH_FIELDS] != TRUTH_FLOATS + TRUTH_FLAGS:    # pragma: no cover
    raise ImportError('PlantSample no longer holds the PlantTruth fields in their order')
#: The plant's recorded topics, in the order of their index in its record tap.
TAPPED_TOPICS = ('/clock', 'msbs/plant/measurement', 'msbs/plant/truth')
_CLOCK, _MEASUREMENT, _TRUTH = range(3)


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

        self._variant_values = {}
        self.tap = record_tap(self, TAPPED_TOPICS)
        self.clock_pub = self.create_publisher(Clock, '/clock', PUBLISHER_QOS)
        self._batch = BatchPublisher(
            self, sample_type=PlantTruth, batch_type=PlantTruthBatch, topic='msbs/plant/truth',
            batch_topic='msbs/plant/truth_batch',
            batch_steps=int(self.get_parameter('batch_steps').value), layout=truth_layout,
            tap=self.tap, tap_index=_TRUTH)
        self.truth_pub = self._batch.publisher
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

    def _clock_bytes(self, step) -> bytes:
        """Return the serialized /clock of ``step``."""
        return CLOCK.pack(ENCAPSULATION, *divmod(step * self.period_ns, NS_PER_S))

    def _tapped(self, index, data):
        """Append a message published on recorded topic ``index`` to the record tap."""
        if self.tap is not None:
            self.tap.add(index, data)

    def _publish(self, s, clock_only_if_paused=False):
        step = s.step + self._step0
        if not clock_only_if_paused:
            self._withheld = None
        if clock_only_if_paused and self._paused_at(step):
            clock = self._clock_bytes(step)
            self._batch.flush()                 # the truth up to the pause, at the pause
            if self.tap is not None:
                # the recorder holds every step up to the pause before a watcher of /clock
                # sees it (and sets parameters)
                self.tap.add(_CLOCK, clock)
                self.tap.flush()
            self.clock_pub.publish(clock)
            self._withheld = s
            self._log_pause(step)
            return
        self._publish_state(s, with_clock=True)

    def _publish_state(self, s, *, with_clock=False):
        # Every message goes out as CDR bytes packed from the sample (msbs_ros_common.cdr):
        # converting Python messages cost more than publishing them. The measurement first:
        # it is the only one of the three on the loop's critical path.
        step = s.step + self._step0
        sec, nanosec = divmod(step * self.period_ns, NS_PER_S)
        measurement = self._measurement(s, step, sec, nanosec)
        self._sent[step % LATENCY_SLOTS] = (step, time.monotonic())
        self.meas_pub.publish(measurement)
        tap = self.tap
        if tap is not None:
            tap.add(_MEASUREMENT, measurement)
        if with_clock:
            clock = CLOCK.pack(ENCAPSULATION, sec, nanosec)
            self.clock_pub.publish(clock)
            if tap is not None:
                tap.add(_CLOCK, clock)
        variant = s.variant
        variant_values = self._variant_values.get(variant)
        if variant_values is None:
            variant_values = self._variant_values[variant] = string_values(variant)
        self._batch.publish(
            (variant,), sec, nanosec, 1, b'', step, *variant_values, *s[TRUTH_FIELDS],
            self.commands_missed,
            self.commands_rejected + s.commands_rejected, self.failsafe_active,
            self._command_step, self._command_latency,
            self.loop_tick.late_ticks if self.loop_tick is not None else 0)
        if tap is not None:
            tap.end_step()

    @staticmethod
    def _measurement(s, step, sec, nanosec) -> bytes:
        """Return the serialized Measurement of the clean values of ``s`` (all valid)."""
        return MEASUREMENT.pack(ENCAPSULATION, sec, nanosec, 1, b'', step, s.z_front, s.z_rear,
                                s.current_front, s.current_rear, True, True, True, True)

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
        fields = read_command(data)
        step, u = fields[5], fields[6:8]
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
            self._tapped(_CLOCK, clock)
            return
        overdue = self._wall() - self._last_advance >= self._cfg['republish_period']
        if overdue and self._withheld is None and not self._limit_reached():
            # a loop node restarted mid-run waits for a step it never saw: offer it again
            s = self._plant.sample()
            step = s.step + self._step0
            measurement = self._measurement(s, step, *divmod(step * self.period_ns, NS_PER_S))
            self.meas_pub.publish(measurement)
            self._tapped(_MEASUREMENT, measurement)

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
        """Publish the truth samples of a batch and the tap not yet full (before a stop)."""
        self._batch.flush()
        if self.tap is not None:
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
