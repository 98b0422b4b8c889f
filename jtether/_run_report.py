"""What a finished run says about itself, for the command line and the figures: the energy budget against a scale
that cannot vanish, the spells where the line is slack, and the solver's step count. Numpy only: it reads a
`Trajectory` (and its scene), whatever the model."""

import numpy as np

from ._fields import HillFrame, UniformGravity
from ._scene import Scene

# A save is slack when the end body is closer to the platform than the deployed (unstretched) length by more than
# this fraction of it: a taut line's chord is its length times (1 + strain), less a bow far under 1 %.
SLACK_FRACTION = 1e-2


def _a(x) -> np.ndarray:
    return np.asarray(x, dtype=float)


def energy_scale_terms(run, scene: Scene, xp=np) -> dict:
    """The candidate energy scales [J] of `run` (a `Trajectory`, or the dict of arrays a solve returns), by name;
    `xp` is the array module (numpy here, jax.numpy inside a compiled Monte Carlo summary). See
    `energy_scale`."""
    get = (lambda k: run[k]) if isinstance(run, dict) else (lambda k: getattr(run, k))
    nodes = run["nodes"] if isinstance(run, dict) else run
    length = xp.max(get("length"))
    end_mass = xp.asarray(scene.end_body.mass)
    mass = end_mass + xp.max(get("tether_mass"))
    terms = {
        "max |E|": xp.max(xp.abs(get("energy"))),
        "dissipated energy": xp.max(xp.abs(get("dissipated"))),
        "deployer work": xp.max(xp.abs(get("deployer_work"))),
        "external forces' work": xp.max(xp.abs(get("force_work"))),
        "remesh energy": xp.max(xp.abs(get("remesh_energy"))),
    }
    platform_row = xp.sum(nodes.active, -1) - 1
    vel = nodes.velocities
    v_rel = vel[:, 0] - xp.take_along_axis(vel, platform_row[:, None, None], axis=1)[:, 0]
    terms["peak end-body kinetic energy"] = 0.5 * end_mass * xp.max(xp.sum(v_rel**2, -1))
    field = scene.field
    if isinstance(field, UniformGravity):
        terms["(M + m)·g·L"] = mass * field.g * length
    elif isinstance(field, HillFrame):
        terms["(M + m)·3n²L²"] = mass * 3.0 * field.mean_motion**2 * length**2
    return terms


def energy_scale(traj, scene: Scene) -> tuple[float, str]:
    """The energy [J] the budget is measured against, and what it is.

    The largest over the run of |E| (the Jacobi energy), the dissipated energy, |deployer work|, |body forces'
    work|, |remesh energy|,
    the peak kinetic energy of the end body relative to the platform, and a potential-energy scale of the scene:
    (M + m)·g·L for uniform gravity, (M + m)·3n²L² (the gravity-gradient potential) in orbit, where M is the end
    mass, m the tether mass and L the longest deployed length. |E(0)| alone can vanish (a line released level
    with its pivot, at rest, has E(0) = 0), while the potential scale cannot for a scene with a field, and the
    kinetic term covers free space."""
    terms = {k: float(np.asarray(v)) for k, v in energy_scale_terms(traj, scene).items()}
    name = max(terms, key=lambda k: terms[k])
    return terms[name], name


def energy_budget(traj, scene: Scene) -> dict:
    """The budget B = E + dissipated − deployer work − external forces' work − remesh energy [J] (conserved up to
    the solver's error):
    `change` B(t1) − B(0), `worst` the largest |B(t) − B(0)|, both [J] and relative to `scale` [J] (`energy_scale`,
    named by `scale_name`)."""
    budget = _a(traj.budget)
    drift = budget - budget[0]
    scale, name = energy_scale(traj, scene)
    scale = scale if scale > 0 else 1.0  # nothing moves and there is no field: report joules against 1 J
    return dict(change=float(drift[-1]), worst=float(np.max(np.abs(drift))), scale=scale, scale_name=name,
                relative_change=float(drift[-1]) / scale, relative_worst=float(np.max(np.abs(drift))) / scale)


def _spells(t: np.ndarray, flags: np.ndarray) -> list[tuple[float, float]]:
    """(first, last) saved time of each run of consecutive True flags."""
    spells, start = [], None
    for k, f in enumerate(flags):
        if f and start is None:
            start = k
        if start is not None and (not f or k == len(flags) - 1):
            stop = k if f else k - 1
            spells.append((float(t[start]), float(t[stop])))
            start = None
    return spells


def slack(traj) -> dict:
    """Where the line is slack, at the saved times, by two signs that hold for every model:

    - geometry: the end body is closer to the platform than the deployed length L by more than `SLACK_FRACTION`
      of L; `excess` = L − (end-body distance) is the line paid out beyond the distance;
    - tension: a segment at zero or negative tension (a slack segment; compression under a dashpot law or a
      rigid dumbbell).

    Only the saves the run reached count (a failed run's later saves hold inf times and NaN states). Returns the
    saves and spells (first, last saved time) of each, and the save of the largest excess."""
    t = _a(traj.t)
    reached = np.isfinite(t)
    active = np.asarray(traj.active)
    pos = _a(traj.positions)
    platform_row = np.sum(active, -1) - 1
    platform = np.take_along_axis(pos, platform_row[:, None, None], axis=1)[:, 0]
    distance = np.linalg.norm(pos[:, 0] - platform, axis=-1)
    length = _a(traj.length)
    excess = length - distance
    geometric = reached & (excess > SLACK_FRACTION * length)
    segment = active[:, :-1] & active[:, 1:]
    tensions = _a(traj.tensions)
    no_tension = segment & ~(tensions > 0) & reached[:, None]
    n_no_tension = np.sum(no_tension, -1)
    worst = int(np.argmax(np.where(reached, excess, -np.inf)))
    return dict(
        geometric=geometric, geometric_spells=_spells(t, geometric),
        no_tension=n_no_tension > 0, no_tension_spells=_spells(t, n_no_tension > 0),
        most_segments=int(np.max(n_no_tension)) if n_no_tension.size else 0,
        segments=int(np.max(np.sum(segment, -1))) if segment.size else 0,
        worst_time=float(t[worst]), worst_excess=float(excess[worst]), worst_length=float(length[worst]),
        worst_distance=float(distance[worst]),
    )


def solver_steps(stats: dict, settings: dict) -> tuple[int, int, int, str]:
    """(steps, accepted, rejected, note): the solver's own steps. A fixed-step solver (rk4, leapfrog) counts one
    diffrax step a save interval, each of `substeps` RK4 or leapfrog steps: its steps are intervals × substeps."""
    steps, accepted, rejected = stats["num_steps"], stats["num_accepted_steps"], stats["num_rejected_steps"]
    substeps = settings.get("substeps")
    if not substeps:
        return steps, accepted, rejected, ""
    method = "leapfrog" if "leapfrog" in str(settings.get("solver", "")).lower() else "RK4"
    note = f"{method} steps: {steps} save intervals × {substeps} substeps"
    return steps * substeps, accepted * substeps, rejected * substeps, note
