"""Figures of a run (matplotlib, no display needed)."""

from pathlib import Path

import numpy as np

from ._trajectory import Trajectory


def plot_run(traj: Trajectory, path: str | Path, title: str = "") -> None:
    """Write a four-panel summary of `traj` to `path` (PNG): the tether shape in the orbit plane, the libration
    angles, the tension at the platform, and the energy budget."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.asarray(traj.t)
    hours = t / 3600.0 if t[-1] > 7200 else t
    t_unit = "h" if t[-1] > 7200 else "s"
    pos = np.asarray(traj.positions)
    active = np.asarray(traj.active)
    fig, axes = plt.subplots(2, 2, figsize=(11, 8), constrained_layout=True)

    ax = axes[0, 0]
    for k in np.linspace(0, len(t) - 1, 9).astype(int):
        rows = active[k]
        ax.plot(pos[k, rows, 0] / 1e3, pos[k, rows, 2] / 1e3, "-", lw=1, alpha=0.8, label=f"{hours[k]:.3g} {t_unit}")
    ax.plot(pos[:, 0, 0] / 1e3, pos[:, 0, 2] / 1e3, "k:", lw=0.8, label="end body")
    ax.invert_yaxis()
    ax.set_aspect("equal", adjustable="datalim")
    ax.set(xlabel="x along-track [km]", ylabel="z nadir [km]", title="tether in the orbit plane")
    ax.legend(fontsize=7, ncol=2)

    ax = axes[0, 1]
    ax.plot(hours, np.degrees(np.asarray(traj.theta)), label="θ in-plane")
    ax.plot(hours, np.degrees(np.asarray(traj.phi)), label="φ out-of-plane")
    ax.set(xlabel=f"t [{t_unit}]", ylabel="libration [deg]", title="libration of the end body")
    ax.legend()

    ax = axes[1, 0]
    ax.plot(hours, np.asarray(traj.tension_platform))
    ax.set(xlabel=f"t [{t_unit}]", ylabel="N", title="tension at the platform")

    ax = axes[1, 1]
    energy = np.asarray(traj.energy)
    dissipated = np.asarray(traj.dissipated)
    scale = max(abs(energy[0]), 1e-300)
    ax.plot(hours, (energy - energy[0]) / scale, label="Jacobi energy change")
    ax.plot(hours, (energy + dissipated - energy[0]) / scale, label="+ dissipated (budget)")
    ax.set(xlabel=f"t [{t_unit}]", ylabel="relative to |E(0)|", title="energy budget")
    ax.legend()
    if title:
        fig.suptitle(title)
    fig.savefig(path, dpi=110)
    plt.close(fig)
