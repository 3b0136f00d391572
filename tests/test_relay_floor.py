"""The relay floor of benchmarks/relay_floor.py, started once and run in windows."""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'benchmarks'))

from relay_floor import RelayFloor  # noqa: E402


def test_a_floor_run_in_windows_times_each_window_and_goes_on_from_the_last_step(
        ros_domain_id):
    steps, warmup, dt = 300, 50, 0.5e-3
    with RelayFloor(domain_id=ros_domain_id, composed=True, with_tap=True, batch=20,
                    record_batch=20, dt=dt) as floor:
        windows = []
        for _ in range(2):
            windows.append(floor.run(steps, warmup=warmup))
            # the loop rests at the step after the window's last answered one
            assert floor.next_step == len(windows) * (warmup + steps + 1)
    for window in windows:
        assert window['steps'] == steps
        assert 0.0 < window['p50_s'] <= window['p99_s'] <= window['max_s']
        assert window['real_time_factor'] == dt / window['wall_per_step_s']
