import jax
import numpy as np

jax.config.update("jax_enable_x64", True)

import jtether as jt  # noqa: E402

# One orbit at 400 km, used by most scenes so that compiled solves are shared across tests.
OMEGA = float(jt.HillFrame.from_altitude(400e3).mean_motion)


def libration_scene(*, theta_deg=0.0, phi_deg=0.0, EA=1e4, density=1e-4, length=1000.0, mass=100.0, alpha=4.0,
                    law=None):
    """A light, stiff tether with a heavy end mass: ρL/M = 1e-3, end-mass axial frequency Ω ≈ 0.32 rad/s ≈ 290 ω.

    The default Kelvin–Voigt α = 4 s damps that axial mode at ζ = αΩ/2 ≈ 0.6: a line rotated rigidly from its
    equilibrium is over-stretched for its new tension, and undamped it would rebound through slack."""
    law = jt.KelvinVoigt(alpha) if law is None else law
    return jt.Scene(
        field=jt.HillFrame(OMEGA),
        tether=jt.Tether(length, density, EA, law),
        end_body=jt.EndBody(mass),
        initial=jt.Equilibrium(np.radians(theta_deg), np.radians(phi_deg)),
    )


def zero_crossing_period(t, x):
    """Period of an oscillation from its zero crossings, each located by linear interpolation (a sinusoid has
    no curvature at its zeros, so the interpolation error is third order in the save spacing)."""
    t, x = np.asarray(t), np.asarray(x)
    idx = np.nonzero(np.sign(x[:-1]) * np.sign(x[1:]) < 0)[0]
    crossings = t[idx] - x[idx] * (t[idx + 1] - t[idx]) / (x[idx + 1] - x[idx])
    assert len(crossings) >= 3, "need at least three zero crossings"
    return 2.0 * (crossings[-1] - crossings[0]) / (len(crossings) - 1)
