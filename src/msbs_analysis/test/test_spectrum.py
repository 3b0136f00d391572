"""Spectral metrics read known frequencies, amplitudes and phases of synthetic signals."""

import numpy as np
import pytest

from msbs_analysis.spectrum import (
    amplitude_spectrum,
    antiphase_index,
    dominant_vibration,
    phase_difference,
    SpectrumError,
    uniform_samples,
)

DT = 0.0005
T = np.arange(2000) * DT  # 1 s


@pytest.mark.parametrize('frequency, amplitude', [(200.0, 0.002), (66.7, 0.006), (13.3, 1e-4)])
def test_dominant_vibration_reads_frequency_and_amplitude_of_an_off_bin_sinusoid(
        frequency, amplitude):
    y = 0.003 + amplitude * np.sin(2 * np.pi * frequency * T + 0.3)
    vib = dominant_vibration(T, y, threshold=1e-5)
    assert vib.vibrating
    assert vib.frequency == pytest.approx(frequency, abs=0.2)
    assert vib.amplitude == pytest.approx(amplitude, rel=0.01)


def test_amplitude_below_threshold_counts_as_no_vibration_at_zero_hertz():
    y = 1e-6 * np.sin(2 * np.pi * 50 * T)
    vib = dominant_vibration(T, y, threshold=1e-5)
    assert not vib.vibrating
    assert vib.frequency == 0.0
    assert vib.amplitude == pytest.approx(1e-6, rel=0.01)


def test_linear_drift_is_removed_before_the_spectrum():
    y = 0.01 * T + 1e-3 * np.sin(2 * np.pi * 80 * T)
    vib = dominant_vibration(T, y, threshold=1e-5)
    assert vib.frequency == pytest.approx(80, abs=0.2)
    assert vib.amplitude == pytest.approx(1e-3, rel=0.01)


@pytest.mark.parametrize('phase_deg', [0.0, 45.0, 120.0, 180.0, -90.0])
def test_phase_difference_reads_the_phase_between_front_and_rear(phase_deg):
    front = 2e-3 * np.sin(2 * np.pi * 200 * T)
    rear = 1e-3 * np.sin(2 * np.pi * 200 * T - np.radians(phase_deg))
    freq, phase = phase_difference(T, front, rear)
    assert freq == pytest.approx(200, abs=0.2)
    assert phase == pytest.approx(abs(phase_deg), abs=1.0)


def test_antiphase_index_is_one_for_antiphase_zero_for_inphase_half_for_quadrature():
    s = np.sin(2 * np.pi * 200 * T)
    c = np.cos(2 * np.pi * 200 * T)
    assert antiphase_index(0.1 + s, 0.2 - s) == pytest.approx(1.0)
    assert antiphase_index(s, s) == pytest.approx(0.0)
    assert antiphase_index(s, c) == pytest.approx(0.5, abs=1e-3)
    assert np.isnan(antiphase_index(np.ones(10), np.ones(10)))


def test_nonuniform_samples_are_resampled_to_the_median_period():
    t = np.sort(np.concatenate([T, [0.10025]]))
    dt, y = uniform_samples(t, np.sin(2 * np.pi * 10 * t))
    assert dt == pytest.approx(DT)
    assert y.size == T.size
    assert y[400] == pytest.approx(np.sin(2 * np.pi * 10 * T[400]), abs=1e-3)


def test_bad_input_raises_a_spectrum_error():
    with pytest.raises(SpectrumError):
        amplitude_spectrum(T[:4], T[:4])
    with pytest.raises(SpectrumError):
        amplitude_spectrum(T[::-1], T)
    y = np.sin(T)
    y[3] = np.nan
    with pytest.raises(SpectrumError):
        amplitude_spectrum(T, y)


def _definition(y, dt):
    """Return the spectrum of docs/analysis.md written out with numpy, 2 X(f) / sum(w)."""
    k = np.arange(y.size)
    y = y - np.polyval(np.polyfit(k, y, 1), k)
    w = np.hanning(y.size)
    nfft = 8 * (1 << int(np.ceil(np.log2(y.size))))
    return np.fft.rfftfreq(nfft, dt), np.fft.rfft(y * w, nfft) * (2.0 / np.sum(w))


@pytest.mark.parametrize('n', [2000, 777])
def test_scipy_spectra_equal_the_numpy_definition_of_detrend_hann_and_zero_padding(n):
    rng = np.random.default_rng(n)
    t = np.arange(n) * DT
    front = 0.003 + 0.01 * t + 2e-3 * np.sin(2 * np.pi * 66.7 * t) + 1e-4 * rng.normal(size=n)
    rear = -1e-3 * np.sin(2 * np.pi * 66.7 * t - 1.0) + 1e-4 * rng.normal(size=n)
    f, x_front = _definition(front, DT)
    spec = amplitude_spectrum(t, front)
    assert spec.frequency == pytest.approx(f, rel=1e-12, abs=0)
    inner = slice(1, -1)
    scale = np.abs(x_front).max()
    assert np.abs(spec.amplitude[inner] - np.abs(x_front)[inner]).max() < 1e-12 * scale
    _, x_rear = _definition(rear, DT)
    freq, phase = phase_difference(t, front, rear)
    i = int(np.argmin(np.abs(f - freq)))
    assert phase == pytest.approx(abs(np.degrees(np.angle(x_front[i] * np.conj(x_rear[i])))),
                                  abs=1e-9)
