"""The classical RK4 with the input held, written out for the tests (not the core's code)."""


def rk4_reference(f, x, dt, substeps, clip):
    """
    Integrate ``f(x) -> 6 floats`` with ``substeps`` RK4 steps of ``dt``, clipping after each.

    The classical scheme in the arithmetic order x + dt/6 (k1 + 2 (k2 + k3) + k4), so that a
    kernel written the same way agrees bit for bit. ``clip`` maps a component index to its
    ``(lo, hi)`` bounds. Returns a list of 6 floats.
    """
    x = [float(v) for v in x]
    for _ in range(substeps):
        k1 = f(x)
        k2 = f([x[j] + 0.5 * dt * k1[j] for j in range(6)])
        k3 = f([x[j] + 0.5 * dt * k2[j] for j in range(6)])
        k4 = f([x[j] + dt * k3[j] for j in range(6)])
        x = [x[j] + dt / 6.0 * (k1[j] + 2.0 * (k2[j] + k3[j]) + k4[j]) for j in range(6)]
        for j, (lo, hi) in clip.items():
            x[j] = min(max(x[j], lo), hi)
    return x
