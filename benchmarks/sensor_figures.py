"""
Measure the figures quoted in docs/sensor.md: error statistics and speed of the sensor model.

Run ``python benchmarks/sensor_figures.py`` (ROS-free). The clean input is 1e5 steps of end
positions uniform in +-20 mm and currents uniform in +-15 A (seeded), latency 0.
"""

import time

import numpy as np

from msbs_core.sensor import SensorModel, SensorParams, simulate_sensor

__all__ = ['measure', 'main']

CONTROL_PERIOD = 0.5e-3


def _truth(count, seed=1):
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(-0.02, 0.02, count), rng.uniform(-0.02, 0.02, count),
                            rng.uniform(-15.0, 15.0, count), rng.uniform(-15.0, 15.0, count)])


def _errors(params, truth):
    trace = simulate_sensor(params, truth, control_period=CONTROL_PERIOD)
    return trace.values - truth


def measure(count=100_000):
    """
    Return the figures of docs/sensor.md as a dict of name -> value (SI units).

    Parameters
    ----------
    count : int
        Number of control steps simulated.

    Returns
    -------
    dict
        Maximum and standard deviation of the position / current errors for quantization
        only, noise only and the defaults, plus the run time per step of both model forms.

    """
    truth = _truth(count)
    figures = {}
    quiet = SensorParams(position_noise_std=0.0, current_noise_std=0.0, latency_samples=0)
    error = _errors(quiet, truth)
    figures['quantization_max_position_error'] = float(np.abs(error[:, :2]).max())
    figures['quantization_std_position_error'] = float(error[:, :2].std())
    figures['quantization_max_current_error'] = float(np.abs(error[:, 2:]).max())
    noise = SensorParams(pixel_size=0.0, current_adc_bits=0, latency_samples=0)
    error = _errors(noise, truth)
    figures['noise_std_position_error'] = float(error[:, :2].std())
    figures['noise_std_current_error'] = float(error[:, 2:].std())
    defaults = SensorParams(latency_samples=0)
    error = _errors(defaults, truth)
    figures['default_std_position_error'] = float(error[:, :2].std())
    figures['default_std_current_error'] = float(error[:, 2:].std())
    start = time.perf_counter()
    simulate_sensor(SensorParams(), truth, control_period=CONTROL_PERIOD)
    figures['simulate_sensor_time_per_step'] = (time.perf_counter() - start) / count
    model = SensorModel(SensorParams(), control_period=CONTROL_PERIOD)
    steps = min(count, 20_000)
    start = time.perf_counter()
    for k in range(steps):
        model.sample(k, k * CONTROL_PERIOD, *truth[k])
    figures['sample_time_per_step'] = (time.perf_counter() - start) / steps
    return figures


def main():
    """Print the figures, positions in um, currents in mA, times in us."""
    scale = {'position': 1e6, 'current': 1e3, 'time': 1e6}
    unit = {'position': 'um', 'current': 'mA', 'time': 'us'}
    for name, value in measure().items():
        kind = next(key for key in scale if key in name)
        print('%-34s %10.3f %s' % (name, value * scale[kind], unit[kind]))


if __name__ == '__main__':
    main()
