"""The result of a run: node histories and diagnostics, with everything needed to reproduce it."""

import json
import os
import tempfile
from pathlib import Path
from typing import Any

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from ._custom_types import Array, Bool, Float


class Trajectory(eqx.Module):
    """A simulated run, saved at times `t`.

    - `positions`, `velocities`: nodes [m], [m/s], shape (times, capacity + 1, 3), row 0 the end body, the last
      active row the platform (`capacity`: the model's segments).
    - `active`: (times, capacity + 1) which rows hold nodes.
    - `tensions`: (times, capacity) segment tensions [N].
    - `tension_platform`, `tension_end_body`: the tether's tension [N] at the platform (deployer exit) and at the
      end body, as the model has them (a continuum model's tension at its ends, not a segment's mean).
    - `length`: unstretched deployed length [m].
    - `energy`: Jacobi energy [J] (docs/references.md §2); `dissipated`: energy [J] lost to tether damping since t0;
      `deployer_work`: work [J] done by the deployer since t0; `force_work`: work [J] done by the body forces
      (`end_body.force`, `platform.force`) since t0; `remesh_energy`: the sum of the energy jumps [J] at bead
      insertions and removals (a discretisation error, reported rather than hidden). The budget
      `energy + dissipated − deployer_work − force_work − remesh_energy` is conserved.
    - `tether_mass`: deployed tether mass [kg] as the model carries it.
    - `stats`: solver statistics (steps, compile and run times); `settings`: the model, solver and tolerances;
      `scene_toml`: the scene as a TOML scene file.
    """

    t: Float[Array, " times"]
    positions: Float[Array, "times rows 3"]
    velocities: Float[Array, "times rows 3"]
    active: Bool[Array, "times rows"]
    tensions: Float[Array, "times rows-1"]
    tension_platform: Float[Array, " times"]
    tension_end_body: Float[Array, " times"]
    length: Float[Array, " times"]
    energy: Float[Array, " times"]
    dissipated: Float[Array, " times"]
    deployer_work: Float[Array, " times"]
    force_work: Float[Array, " times"]
    remesh_energy: Float[Array, " times"]
    tether_mass: Float[Array, " times"]
    stats: dict[str, Any] = eqx.field(static=True, default_factory=dict)
    settings: dict[str, Any] = eqx.field(static=True, default_factory=dict)
    scene_toml: str = eqx.field(static=True, default="")

    @property
    def platform_index(self) -> Array:
        """Row of the platform node at each time (the last active row)."""
        return jnp.sum(self.active, axis=-1) - 1

    @property
    def end_position(self) -> Float[Array, "times 3"]:
        return self.positions[:, 0]

    @property
    def end_velocity(self) -> Float[Array, "times 3"]:
        return self.velocities[:, 0]

    @property
    def platform_position(self) -> Float[Array, "times 3"]:
        """The platform's position [m] (the last active row: the origin when fixed)."""
        return jnp.take_along_axis(self.positions, self.platform_index[:, None, None], axis=1)[:, 0]

    @property
    def relative_end(self) -> Float[Array, "times 3"]:
        """End body position relative to the platform [m]."""
        return self.end_position - self.platform_position

    @property
    def theta(self) -> Float[Array, " times"]:
        """In-plane libration angle [rad] of the end body about the platform, from nadir toward +x."""
        d = self.relative_end
        return jnp.arctan2(d[:, 0], d[:, 2])

    @property
    def phi(self) -> Float[Array, " times"]:
        """Out-of-plane libration angle [rad], toward +y."""
        d = self.relative_end
        return jnp.arcsin(d[:, 1] / jnp.linalg.norm(d, axis=-1))

    _ARRAYS = ("t", "positions", "velocities", "active", "tensions", "tension_platform", "tension_end_body", "length",
               "energy", "dissipated", "deployer_work", "force_work", "remesh_energy", "tether_mass")

    @property
    def budget(self) -> Float[Array, " times"]:
        """energy + dissipated − deployer_work − force_work − remesh_energy: constant up to the solver's error."""
        return self.energy + self.dissipated - self.deployer_work - self.force_work - self.remesh_energy

    def save(self, path: str | Path) -> None:
        """Write the run to `path` (.npz) atomically: arrays under their names plus `nodes` (= positions),
        `end_position`, `theta`, `phi`, and the scene, settings and stats as text."""
        path = Path(path)
        arrays = {name: np.asarray(getattr(self, name)) for name in self._ARRAYS}
        arrays.update(nodes=arrays["positions"], end_position=np.asarray(self.end_position),
                      theta=np.asarray(self.theta), phi=np.asarray(self.phi),
                      scene_toml=np.asarray(self.scene_toml), settings_json=np.asarray(json.dumps(self.settings)),
                      stats_json=np.asarray(json.dumps(self.stats)))
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
        try:
            with os.fdopen(fd, "wb") as f:
                np.savez(f, **arrays)
            os.replace(tmp, path)
        except BaseException:
            os.unlink(tmp)
            raise

    @classmethod
    def load(cls, path: str | Path) -> "Trajectory":
        with np.load(path) as data:
            # Files written before `tension_end_body` was recorded read it as NaN; before body forces, their work
            # as zero (there were none).
            missing = {"force_work": 0.0}
            arrays = {name: jnp.asarray(data[name]) if name in data.files
                      else jnp.full(data["t"].shape, missing.get(name, jnp.nan)) for name in cls._ARRAYS}
            return cls(**arrays, stats=json.loads(str(data["stats_json"])),
                       settings=json.loads(str(data["settings_json"])), scene_toml=str(data["scene_toml"]))
