"""Measure the tension transient at bead insertions (issue: variable length).

Exponential deployment 100 m → 2 km (κ = 0.3ω, bead:10, 9 insertions), saved at 4001 times. For each save window
of ±20 samples the tension is fitted by a quadratic in time; the largest deviation from that local trend, relative
to the mean tension, is compared between windows centred on insertions and windows midway between them. An
insertion spike would show as a larger deviation at insertions. Writes experiments/results/insertion_transient.json.
"""

import json
import os
import tempfile
from pathlib import Path

import numpy as np

import jtether as jt


def local_deviation(t, x, i, half=20):
    window = slice(max(i - half, 0), min(i + half, len(t)))
    fit = np.polyfit(t[window], x[window], 2)
    return float(np.max(np.abs(x[window] - np.polyval(fit, t[window]))) / np.mean(x[window]))


def main():
    omega = float(jt.HillFrame.from_altitude(400e3).mean_motion)
    kappa = 0.3 * omega
    theta_star = 0.5 * np.arcsin(4 * kappa / (3 * omega))
    scene = jt.Scene(jt.HillFrame(omega), jt.Tether(100.0, 1e-4, 1e4, jt.KelvinVoigt(1.0)), jt.EndBody(100.0),
                     initial=jt.Equilibrium(theta_star), deployer=jt.Exponential(kappa, 2000.0))
    t1 = 0.999 * np.log(20.0) / kappa
    traj = jt.simulate(scene, "bead:10", t1=t1, n_saves=4001, rtol=1e-9, atol=1e-9)
    t = np.asarray(traj.t)
    n_active = np.asarray(traj.active.sum(-1)) - 1
    insertions = np.nonzero(np.diff(n_active) > 0)[0]
    midway = [(a + b) // 2 for a, b in zip(insertions[:-1], insertions[1:])]
    results = {}
    for name, series in (("platform", np.asarray(traj.tension_platform)), ("end_body", np.asarray(traj.tensions)[:, 0])):
        at = [local_deviation(t, series, i) for i in insertions]
        away = [local_deviation(t, series, i) for i in midway]
        results[name] = dict(at_insertions_max=max(at), at_insertions_median=float(np.median(at)),
                             midway_max=max(away), midway_median=float(np.median(away)))
        print(f"{name:9s} tension, deviation from local trend: at insertions max {max(at):.2e} "
              f"(median {np.median(at):.2e}); midway max {max(away):.2e} (median {np.median(away):.2e})")
    out = dict(scene=traj.scene_toml, settings=traj.settings, stats=traj.stats, insertions=int(len(insertions)),
               results=results)
    path = Path(__file__).parent / "results" / "insertion_transient.json"
    path.parent.mkdir(exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        json.dump(out, f, indent=1)
    os.replace(tmp, path)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
