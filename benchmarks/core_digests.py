"""
Fingerprint the offline closed loop: sha256 of every array of a set of ``simulate`` runs.

A change of the core that is meant to be a refactoring (same arithmetic, new data layout)
must leave every digest unchanged. The runs: each strategy from 0.57 deg, live switches
(immediate, deferred and staged), sensor dropouts/faults driving the fail-safe, a mismatched
controller under a load step, both engines, the linear plant, and offline counterparts of the
demo's scenarios (each group of segments up to a ``reset`` a run; later segments of a group as
live switches, dynamic pressure events as the aero step, controller mismatch as
``controller_params``, sensor and pid/estimator settings as given; node-only settings such as
the plant's command rejection are not modelled offline).

Usage::

    python benchmarks/core_digests.py --save digests.json     # record
    python benchmarks/core_digests.py --check digests.json    # compare, list the differences
"""

import argparse
import hashlib
import json
import sys

import numpy as np

from msbs_core.control.gains import default_gains
from msbs_core.params import load_params, override_params
from msbs_core.sensor import SensorParams, StuckFault
from msbs_core.simulation import simulate

FIELDS = ('t', 'truth', 'z_true', 'measured', 'measured_valid', 'voltage', 'current_demand',
          'voltage_saturated', 'failsafe', 'strategy', 'state_estimate', 'pitch_estimate',
          'contact')


def _digest(result):
    out = {}
    for name in FIELDS:
        a = np.ascontiguousarray(getattr(result, name))
        if a.dtype.kind == 'U':
            a = np.array([s.encode() for s in a.tolist()])
        h = hashlib.sha256(str(a.dtype).encode() + str(a.shape).encode())
        h.update(a.tobytes())
        out[name] = h.hexdigest()[:16]
    out['switches'] = hashlib.sha256(repr([
        (s.t, s.from_strategy, s.to_strategy, s.step, np.asarray(s.voltage_jump).tobytes())
        for s in result.switches]).encode()).hexdigest()[:16]
    return out


def _runs():
    params = load_params()
    for engine in ('compiled', 'python'):
        for strategy in ('pid', 'geometric', 'feedback_decoupling'):
            yield f'{engine}/{strategy}', lambda s=strategy, e=engine: simulate(
                params, strategy=s, duration=0.5, pitch0_deg=0.57, seed=3, engine=e)
        yield f'{engine}/switches', lambda e=engine: simulate(
            params, strategy='pid', duration=0.6, pitch0_deg=0.57, seed=1, engine=e,
            switch_at=[(0.2, 'geometric'), (0.35, 'feedback_decoupling'), (0.5, 'pid')])
        yield f'{engine}/deferred_switch', lambda e=engine: simulate(
            params, strategy='pid', duration=2.5, pitch0_deg=0.57, seed=1, engine=e,
            switch_at=[(2.006, 'feedback_decoupling')])
        sensor = SensorParams(dropout_probability=0.3, latency_samples=2,
                              stuck_at=(StuckFault('off'), StuckFault('hold', start_time=0.3),
                                        StuckFault('off'), StuckFault('off')))
        yield f'{engine}/faults_failsafe', lambda e=engine, s=sensor: simulate(
            params, strategy='geometric', duration=0.4, pitch0_deg=0.57, seed=2, engine=e,
            sensor_params=s, max_measurement_age=0.0015)
        plant = override_params(params, {'aero.step_time': 0.1,
                                         'aero.dynamic_pressure_after': 2000.0})
        wrong = params.mismatched(mass=1.1, inertia=0.9, current_gain=0.95, resistance=1.1,
                                  inductance=0.9)
        yield f'{engine}/mismatch_load_step', lambda e=engine: simulate(
            plant, strategy='feedback_decoupling', duration=0.3, controller_params=wrong,
            pitch0_deg=0.3, seed=4, engine=e)
    for strategy in ('pid', 'feedback_decoupling'):
        yield f'linear/{strategy}', lambda s=strategy: simulate(
            params, strategy=s, variant='linear', duration=0.5, z_cm0=-0.002, seed=1)
    yield from _scenario_runs(params)


def _scenario_runs(params):
    """Offline counterparts of the demo's scenarios (module docstring)."""
    from msbs_bringup.scenario import load_scenarios, resolve_params_file
    for name, sc in load_scenarios().items():
        base = params if sc.params_file is None else load_params(
            resolve_params_file(sc.params_file))
        plant_cfg = dict(sc.plant)
        variant = plant_cfg.get('variant', 'nonlinear')
        sensor = SensorParams(**{k: v for k, v in sc.sensor.items()}) if sc.sensor else None
        gains = default_gains()
        ctrl_over = dict(sc.controller)
        pid = {k.split('.', 1)[1]: v for k, v in ctrl_over.items() if k.startswith('pid.')}
        if pid:
            gains = gains.with_strategy_gains('pid', pid)
        est = {}
        if 'estimator.latency_steps' in ctrl_over:
            from msbs_core.control.controller import EstimatorSettings
            est = {'estimator': EstimatorSettings(
                latency_steps=int(ctrl_over['estimator.latency_steps']))}
        groups = []
        for seg in sc.segments:
            if seg.reset or not groups:
                groups.append([])
            groups[-1].append(seg)
        for i, group in enumerate(groups):
            plant = base
            t0, switches = 0.0, []
            mismatch = {}
            for j, seg in enumerate(group):
                if j:
                    switches.append((t0, seg.strategy))
                for ev in seg.events:
                    if 'dynamic_pressure' in (ev.plant or {}):
                        plant = override_params(plant, {
                            'aero.step_time': t0 + ev.at,
                            'aero.dynamic_pressure_after': ev.plant['dynamic_pressure']})
                for k, v in (seg.controller or {}).items():
                    if k.startswith('model_mismatch.'):
                        mismatch[k.split('.', 1)[1]] = v
                t0 += seg.duration
            controller_params = plant.mismatched(**mismatch) if mismatch else None
            kw = dict(strategy=group[0].strategy, duration=t0, variant=variant,
                      pitch0_deg=plant_cfg.get('initial_pitch_deg', 0.0),
                      z_cm0=plant_cfg.get('initial_z_cm', 0.0), seed=sc.seed,
                      switch_at=switches or None, sensor_params=sensor, gains=gains,
                      controller_params=controller_params, **est)
            yield f'scenario/{name}/{i}', lambda p=plant, kw=kw: simulate(p, **kw)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument('--save')
    group.add_argument('--check')
    args = parser.parse_args(argv)
    digests = {}
    for name, run in _runs():
        try:
            digests[name] = _digest(run())
        except Exception as error:      # a run that fails is a fingerprint too
            digests[name] = {'error': f'{type(error).__name__}: {error}'}
        print(name, 'ok' if 'error' not in digests[name] else digests[name]['error'],
              flush=True)
    if args.save:
        with open(args.save, 'w') as f:
            json.dump(digests, f, indent=1, sort_keys=True)
        return 0
    with open(args.check) as f:
        reference = json.load(f)
    differ = 0
    for name in sorted(set(reference) | set(digests)):
        a, b = reference.get(name), digests.get(name)
        if a != b:
            differ += 1
            fields = sorted(k for k in set(a or {}) | set(b or {})
                            if (a or {}).get(k) != (b or {}).get(k))
            print(f'DIFFERS {name}: {", ".join(fields)}')
    print(f'{len(digests)} runs, {differ} differ')
    return 1 if differ else 0


if __name__ == '__main__':
    sys.exit(main())
