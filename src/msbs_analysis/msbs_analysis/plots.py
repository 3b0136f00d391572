"""
PNG figures of one run (paper Fig. 6/7/12 style ends with zoom, Fig. 9 pitch, Fig. 10 centroid).

Every figure has axes with units, a legend and the strategy switches as dashed vertical lines.
Long time series are drawn through :func:`envelope` (the smallest and largest sample of each
of 2000 buckets, in time order): the same picture at the figure's 1080 px width, and a 60 s
run at 2 kHz draws in a fraction of the time of its 120000 points (docs/analysis.md).

"""

from pathlib import Path
from typing import Optional, Sequence, Tuple

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .run import Run, Series  # noqa: E402
from .segments import segment_series, split_segments  # noqa: E402
from .spectrum import amplitude_spectrum  # noqa: E402
from .metrics import window_mask  # noqa: E402

__all__ = ['envelope', 'plot_bode', 'plot_centroid', 'plot_ends', 'plot_loads', 'plot_pitch',
           'plot_spectra', 'zoom_window']

_DPI = 120
_BUCKETS = 2000


def envelope(t, y, buckets: int = _BUCKETS) -> Tuple[np.ndarray, np.ndarray]:
    """
    Return the samples that keep the look of a long line: each bucket's min and max.

    Parameters
    ----------
    t, y : array_like, shape (n,)
        Times [s] and values.
    buckets : int
        Number of equal-count buckets; series of at most ``4 * buckets`` samples are
        returned unchanged.

    Returns
    -------
    t, y : numpy.ndarray
        At most ``2 * buckets + n % buckets`` samples, in time order, including the first,
        the last, and every bucket's extremes (so the global min and max).

    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.shape != y.shape or t.ndim != 1:
        raise ValueError(f'envelope needs equal 1-D shapes, got {t.shape} and {y.shape}')
    n = y.size
    if n <= 4 * buckets:
        return t, y
    per = n // buckets
    start = np.arange(buckets) * per
    block = y[:per * buckets].reshape(buckets, per)
    keep = np.concatenate((start + np.argmin(block, axis=1), start + np.argmax(block, axis=1),
                           np.arange(per * buckets, n), [0, n - 1]))
    keep = np.unique(keep)
    return t[keep], y[keep]


def _line(ax, t, y, **style):
    """Plot one long time series through its :func:`envelope`."""
    return ax.plot(*envelope(t, y), **style)


def _positions(run: Run) -> Tuple[Series, str]:
    if run.truth is not None and len(run.truth):
        return run.truth, 'true'
    return run.measurement, 'measured'


def _mark_switches(ax, run: Run, label: bool = True) -> None:
    for i, switch in enumerate(run.switches):
        ax.axvline(switch.t, color='0.3', linestyle='--', linewidth=1.0,
                   label='strategy switch' if (label and i == 0) else None)
        ax.annotate(f'{switch.previous} \u2192 {switch.strategy}', (switch.t, 1.0),
                    xycoords=('data', 'axes fraction'), xytext=(3, -12),
                    textcoords='offset points', fontsize=8, color='0.3')


def _title(run: Run, what: str) -> str:
    strategies = ' \u2192 '.join(s.strategy for s in split_segments(run))
    return f'{run.name}: {what} ({strategies})'


def zoom_window(run: Run, duration: float = 0.05) -> Tuple[float, float]:
    """Return the default zoom interval: the last ``duration`` s of the first segment [s]."""
    first = split_segments(run)[0]
    data, _ = _positions(run)
    t = segment_series(data, first).t
    return float(t[-1] - duration), float(t[-1])


#: Fixed margins of every figure [in]: left (tick labels and y label), right, bottom (tick
#: labels and x label), top (title), and the gap between stacked axes (x label + title).
#: Fixed margins instead of ``tight_layout``: measuring every tick label's extent took 0.6 s of
#: the 1.6 s of a report's four figures (cProfile, docs/performance.md section d).
_MARGINS = dict(left=0.85, right=0.2, bottom=0.55, top=0.35, gap=0.85)


def _layout(fig):
    """Place the axes of ``fig`` (one column) with the fixed :data:`_MARGINS`."""
    width, height = fig.get_size_inches()
    rows = max(1, len(fig.axes))
    m = _MARGINS
    bottom, top = m['bottom'] / height, 1.0 - m['top'] / height
    axes_height = (height * (top - bottom) - (rows - 1) * m['gap']) / rows
    fig.subplots_adjust(left=m['left'] / width, right=1.0 - m['right'] / width,
                        bottom=bottom, top=top, hspace=m['gap'] / axes_height)


def _save(fig, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    # zlib level 1 instead of matplotlib's 6: faster to write, somewhat larger files
    # (docs/performance.md, section d)
    fig.savefig(path, dpi=_DPI, pil_kwargs={'compress_level': 1})
    plt.close(fig)
    return path


def plot_ends(run: Run, path, *, zoom: Optional[Tuple[float, float]] = None) -> Path:
    """Plot front/rear end heights [mm] over the run and in a zoom window."""
    data, kind = _positions(run)
    zoom = zoom or zoom_window(run)
    fig, (ax, axz) = plt.subplots(2, 1, figsize=(9, 6.5), height_ratios=[3, 2])
    for name, colour in (('front', 'tab:blue'), ('rear', 'tab:red')):
        _line(ax, data.t, 1e3 * data[f'z_{name}'], color=colour, linewidth=0.8,
              label=f'{name} end z_e{"1" if name == "front" else "5"} ({kind})')
    ax.axvspan(*zoom, color='tab:orange', alpha=0.2, label='zoom window')
    _mark_switches(ax, run)
    ax.set_xlabel('time t [s]')
    ax.set_ylabel('end height [mm]')
    ax.set_title(_title(run, 'front and rear end heights'))
    ax.grid(True, alpha=0.3)
    ax.legend(loc='best', fontsize=8)
    mask = (data.t >= zoom[0]) & (data.t <= zoom[1])
    for name, colour in (('front', 'tab:blue'), ('rear', 'tab:red')):
        axz.plot(data.t[mask], 1e3 * data[f'z_{name}'][mask], color=colour,
                 linewidth=1.0, marker='.', markersize=2, label=f'{name} end')
    axz.set_xlabel('time t [s]')
    axz.set_ylabel('end height [mm]')
    axz.set_title(f'zoom {zoom[0]:.3f} s to {zoom[1]:.3f} s', fontsize=9)
    axz.grid(True, alpha=0.3)
    axz.legend(loc='best', fontsize=8)
    _layout(fig)
    return _save(fig, Path(path))


def plot_pitch(run: Run, path, *, magnet_length: Optional[float] = None) -> Path:
    """
    Plot the pitch angle [deg] (Fig. 9 style).

    Without a truth topic the pitch follows from the measured ends with Eq. 13, which needs
    ``magnet_length`` [m].

    """
    data, kind = _positions(run)
    fig, ax = plt.subplots(figsize=(9, 4))
    if 'pitch' in data.fields:
        pitch = data['pitch']
    elif magnet_length:
        from msbs_core.physics import pitch_from_ends_array  # the inverse of Eq. 13
        pitch = pitch_from_ends_array(data['z_front'], data['z_rear'], float(magnet_length))
        kind = f'Eq. 13 from measured ends, L = {magnet_length} m'
    else:
        raise ValueError('no pitch in the run and no magnet_length given')
    _line(ax, data.t, np.degrees(pitch), color='tab:purple', linewidth=0.8,
          label=f'pitch \u03b8 ({kind})')
    ax.axhline(0.0, color='0.6', linewidth=0.8)
    _mark_switches(ax, run)
    ax.set_xlabel('time t [s]')
    ax.set_ylabel('pitch angle \u03b8 [deg]')
    ax.set_title(_title(run, 'pitch angle'))
    ax.grid(True, alpha=0.3)
    ax.legend(loc='best', fontsize=8)
    _layout(fig)
    return _save(fig, Path(path))


def plot_centroid(run: Run, path) -> Path:
    """Plot the centre-of-mass height with both end heights [mm] (Fig. 10 style)."""
    data, kind = _positions(run)
    z_cm = data['z_cm'] if 'z_cm' in data.fields else 0.5 * (data['z_front'] + data['z_rear'])
    fig, ax = plt.subplots(figsize=(9, 4))
    _line(ax, data.t, 1e3 * data['z_front'], color='tab:blue', linewidth=0.8,
          label='front end z_e1')
    _line(ax, data.t, 1e3 * data['z_rear'], color='tab:red', linewidth=0.8,
          label='rear end z_e5')
    _line(ax, data.t, 1e3 * z_cm, color='k', linewidth=1.2, label='centre of mass z_o')
    _mark_switches(ax, run)
    ax.set_xlabel('time t [s]')
    ax.set_ylabel(f'height ({kind}) [mm]')
    ax.set_title(_title(run, 'centre of mass and end heights'))
    ax.grid(True, alpha=0.3)
    ax.legend(loc='best', fontsize=8)
    _layout(fig)
    return _save(fig, Path(path))


def plot_spectra(run: Run, path, *, window: float = 1.0) -> Path:
    """Plot amplitude spectra of the ends over the last ``window`` s of each segment."""
    data, kind = _positions(run)
    segments = split_segments(run)
    fig, axes = plt.subplots(len(segments), 1, figsize=(9, 3.2 * len(segments)),
                             squeeze=False)
    for ax, seg in zip(axes[:, 0], segments):
        part = segment_series(data, seg)
        mask = window_mask(part.t, window) if len(part) else np.zeros(0, bool)
        if np.count_nonzero(mask) < 8:
            ax.text(0.5, 0.5, 'segment too short for a spectrum', transform=ax.transAxes,
                    ha='center')
            continue
        for name, colour, style in (('front', 'tab:blue', '-'), ('rear', 'tab:red', '--')):
            spec = amplitude_spectrum(part.t[mask], part[f'z_{name}'][mask])
            ax.semilogy(spec.frequency, np.maximum(1e3 * spec.amplitude, 1e-9), color=colour,
                        linestyle=style, linewidth=0.8, label=f'{name} end')
        ax.set_xlim(0, min(1000.0, spec.frequency[-1]))
        ax.set_xlabel('frequency [Hz]')
        ax.set_ylabel('amplitude [mm]')
        ax.set_title(f'{run.name}, segment {seg.index} ({seg.strategy}): spectrum of the '
                     f'last {min(window, seg.duration):.2f} s ({kind}, Hann)', fontsize=9)
        ax.grid(True, which='both', alpha=0.3)
        ax.legend(loc='best', fontsize=8)
    _layout(fig)
    return _save(fig, Path(path))


def plot_loads(t, estimate_lift, estimate_moment, true_lift, true_moment, path, *,
               title: str = '', switches: Sequence[float] = ()) -> Path:
    """Plot estimated against true aerodynamic lift [N] and pitching moment [N m]."""
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    _line(ax1, t, estimate_lift, color='tab:blue', linewidth=0.8, label='balance estimate')
    _line(ax2, t, estimate_moment, color='tab:blue', linewidth=0.8, label='balance estimate')
    if true_lift is not None:
        _line(ax1, t, true_lift, color='k', linewidth=1.2, label='plant truth')
        _line(ax2, t, true_moment, color='k', linewidth=1.2, label='plant truth')
    for ax in (ax1, ax2):
        for i, ts in enumerate(switches):
            ax.axvline(ts, color='0.3', linestyle='--', linewidth=1.0,
                       label='strategy switch' if i == 0 else None)
        ax.grid(True, alpha=0.3)
        ax.legend(loc='best', fontsize=8)
    ax1.set_ylabel('lift F_L [N]')
    ax2.set_ylabel('pitching moment M [N m]')
    ax2.set_xlabel('time t [s]')
    ax1.set_title(title or 'balance: aerodynamic loads')
    _layout(fig)
    return _save(fig, Path(path))


def plot_bode(loops, path, *, title: str = 'loop transfer L(z) per mode') -> Path:
    """
    Plot the Bode diagram of several loops: abs(L) [dB] and phase [deg] over frequency [Hz].

    Parameters
    ----------
    loops : sequence of (str, omega, magnitude, phase_deg)
        Label, frequencies [rad/s], abs(L) [-] and unwrapped phase [deg] of each loop.
    path : str or pathlib.Path
        PNG file.
    title : str
        Figure title.

    """
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(9, 7), sharex=True)
    styles = ('-', '--')
    for k, (label, omega, magnitude, phase) in enumerate(loops):
        f = np.asarray(omega) / (2.0 * np.pi)
        colour = f'C{k // 2}'
        style = styles[k % 2]
        ax1.semilogx(f, 20.0 * np.log10(np.maximum(magnitude, 1e-300)), color=colour,
                     linestyle=style, linewidth=1.0, label=label)
        # the phase at the (last) gain crossover shown in (-360, 0]: -180 deg is the
        # instability line of every loop
        phase = np.asarray(phase, dtype=float)
        above = np.flatnonzero(np.asarray(magnitude) >= 1.0)
        ref = phase[above[-1]] if above.size else phase[0]
        wrapped = phase - 360.0 * np.ceil(ref / 360.0)
        ax2.semilogx(f, wrapped, color=colour, linestyle=style, linewidth=1.0, label=label)
    ax1.axhline(0.0, color='k', linewidth=0.8)
    ax2.axhline(-180.0, color='k', linewidth=0.8)
    ax1.set_ylabel('abs(L) [dB]')
    ax2.set_ylabel('phase of L [deg]')
    ax2.set_xlabel('frequency [Hz]')
    ax1.set_ylim(-60.0, 80.0)
    ax1.set_title(title, fontsize=9)
    for ax in (ax1, ax2):
        ax.grid(True, which='both', alpha=0.3)
    ax1.legend(loc='best', fontsize=7, ncol=2)
    _layout(fig)
    return _save(fig, Path(path))
