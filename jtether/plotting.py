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


def _finish(fig, path):
    import matplotlib.pyplot as plt

    if path is None:
        return fig
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return None


def plot_histograms(result, path: str | Path | None = None, title: str = ""):
    """Histograms of a Monte Carlo sweep's summaries (`jt.MonteCarloResult`): final and peak libration [deg], peak
    and minimum tension [N], deployment time [s] where there is one, energy budget error. Writes a PNG to `path`,
    or returns the figure when `path` is None."""
    import matplotlib

    if path is not None:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [("theta_final", np.degrees, "final θ [deg]"), ("theta_max", np.degrees, "max |θ| [deg]"),
              ("tension_max", None, "peak tension [N]"), ("tension_min", None, "minimum tension [N]"),
              ("deployment_time", None, "deployment time [s]"), ("budget_error", None, "energy budget error")]
    panels = [p for p in panels if np.any(np.isfinite(result.summaries[p[0]]))]
    fig, axes = plt.subplots(2, 3, figsize=(12, 6.5), constrained_layout=True)
    for ax, (name, convert, label) in zip(axes.flat, panels):
        values = result.summaries[name]
        values = values[np.isfinite(values)]
        values = convert(values) if convert else values
        ax.hist(values, bins=max(5, min(40, int(np.sqrt(values.size)) + 1)), color="C0", alpha=0.8)
        for q, style in ((5, ":"), (50, "-"), (95, ":")):
            ax.axvline(np.percentile(values, q), color="k", ls=style, lw=1)
        ax.set(xlabel=label, ylabel="samples")
    for ax in list(axes.flat)[len(panels):]:
        ax.axis("off")
    fig.suptitle((title + ": " if title else "") + f"{result.n} samples, {result.n_failed} failed "
                 "(lines: 5th, 50th, 95th percentile)")
    return _finish(fig, path)


def plot_fan(result, path: str | Path | None = None, title: str = ""):
    """A fan chart of the in-plane libration θ(t) [deg] over a Monte Carlo sweep's successful samples: the median
    and the 25–75 % and 5–95 % bands, with a few samples drawn thin. PNG to `path`, or the figure when None."""
    import matplotlib

    if path is not None:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.asarray(result.t)
    scale, unit = (3600.0, "h") if t[-1] > 7200 else (1.0, "s")
    theta = np.degrees(result.theta[result.ok])
    fig, ax = plt.subplots(figsize=(9, 4.5), constrained_layout=True)
    if theta.shape[0]:
        p = np.percentile(theta, [5, 25, 50, 75, 95], axis=0)
        ax.fill_between(t / scale, p[0], p[4], color="C0", alpha=0.2, label="5–95 %")
        ax.fill_between(t / scale, p[1], p[3], color="C0", alpha=0.4, label="25–75 %")
        ax.plot(t / scale, p[2], color="C0", lw=2, label="median")
        for row in theta[: min(5, theta.shape[0])]:
            ax.plot(t / scale, row, color="k", lw=0.5, alpha=0.5)
    ax.set(xlabel=f"t [{unit}]", ylabel="θ [deg]",
           title=(title + ": " if title else "") + f"in-plane libration over {int(result.ok.sum())} samples")
    ax.legend(loc="best")
    return _finish(fig, path)
