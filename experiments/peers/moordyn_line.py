"""MoorDyn (the `moordyn` v2 package) on jtether's ground-test scenes S4a/S4b, physics matched term by term.

jtether S4 scene                                  MoorDyn input written here
------------------------------------------------  ---------------------------------------------------------------
fixed platform at the origin                      point 1 `Fixed` at (0, 0, 0), line end A
end body, mass M                                  point 2 `Free`, Mass M, Volume 0, CdA 0, Ca 0, line end B
bead:N, ℓ = L/N, node masses ρℓ (ρℓ/2 + M)        NumSegs N, Mass/m ρ: nodes ρℓ, end node ρℓ/2 (+ point mass M)
Dashpot: N = EA·max(ε,0) + EA·α·ε̇               EA; BA = EA·α [N·s] (internal damping BA·ℓ̇/ℓ0, slack or not)
uniform gravity g along +z (z down)               g, along −z (z up): positions map as (x, y, z) → (x, y, −z)
no water                                          WtrDnsty 0 (no buoyancy), Cd = Ca = CdAx = CaAx = 0, EI = 0,
                                                  seabed 1e4 m below the anchor (never reached)
initial: straight line, uniform strain, at rest   Init_NoIC, then the serialised state's node positions
                                                  overwritten with the straight line (Init_NoIC starts a
                                                  non-vertical line on a catenary)

MoorDyn integrates with a fixed step dtM and one of its time schemes; `run` returns the node positions at t1 in
jtether's order (row 0 the end body, the last row the platform) and frame.
"""

import os
import tempfile
import time

import numpy as np

import jtether as jt

SCHEMES = ("euler", "heun", "rk2", "rk4")

_TEMPLATE = """--------------------- MoorDyn Input File ------------------------------------
jtether S4 ground test (written by experiments/peers/moordyn_line.py)
----------------------- LINE TYPES ------------------------------------------
TypeName   Diam    Mass/m     EA     BA/-zeta    EI    Cd     Ca    CdAx    CaAx
(name)     (m)     (kg/m)     (N)    (N-s/-)     (N-m^2) (-)  (-)   (-)     (-)
tether     {diam:.17g}  {w:.17g}  {EA:.17g}  {BA:.17g}  0  0  0  0  0
---------------------------- POINTS -------------------------------------------
ID   Attachment  X      Y     Z     Mass   Volume  CdA    Ca
(#)  (-)         (m)    (m)   (m)   (kg)   (m^3)   (m^2)  (-)
1    Fixed       0      0     0     0      0       0      0
2    Free        {x:.17g}  {y:.17g}  {z:.17g}  {M:.17g}  0  0  0
-------------------------------- LINES ----------------------------------------
ID   LineType   AttachA  AttachB  UnstrLen  NumSegs  Outputs
(#)  (name)     (#)      (#)      (m)       (-)      (-)
1    tether     1        2        {L:.17g}  {n}  -
-------------------------------- OPTIONS --------------------------------------
{dt:.17g}    dtM
{g:.17g}  g
0        WtrDnsty
10000    WtrDpth
{scheme}      tScheme
0        writeLog
--------------------------- need this line -------------------------------------
"""


def _flip(r):
    return np.asarray(r) * np.array([1.0, 1.0, -1.0])


class MoorDynLine:
    """An S4-type scene (uniform gravity, fixed platform, Dashpot law, straight initial line) in MoorDyn."""

    def __init__(self, scene: jt.Scene, n_segments: int):
        if not isinstance(scene.field, jt.UniformGravity) or not scene.platform.fixed:
            raise ValueError("MoorDyn peer: uniform gravity and a fixed platform only")
        if not isinstance(scene.tether.law, jt.Dashpot):
            raise ValueError("MoorDyn peer: its internal damping acts in compression too; use the Dashpot law")
        if not isinstance(scene.initial, jt.StraightLine):
            raise ValueError("MoorDyn peer: straight initial lines only")
        self.scene, self.n = scene, n_segments
        t = scene.tether
        self.L, self.w, self.EA = float(t.length), float(t.density), float(t.EA)
        self.BA = self.EA * float(t.law.alpha)
        self.M, self.g = float(scene.end_body.mass), float(scene.field.g)
        ic = scene.initial
        self.direction, self.strain = np.asarray(ic.direction, float), float(ic.strain)
        if np.any(np.asarray(ic.velocity) != 0):
            raise ValueError("MoorDyn peer: the line must start at rest")

    def initial_nodes(self):
        """Straight initial nodes in MoorDyn's order (node 0 at the anchor) and frame."""
        s = np.linspace(0.0, self.L, self.n + 1) * (1.0 + self.strain)
        return _flip(s[:, None] * self.direction[None])

    def input_text(self, dt, scheme):
        end = self.initial_nodes()[-1]
        return _TEMPLATE.format(diam=0.01, w=self.w, EA=self.EA, BA=self.BA, x=float(end[0]), y=float(end[1]), z=float(end[2]) + 0.0,
                                M=self.M, L=self.L, n=self.n, dt=dt, g=self.g, scheme=scheme)

    def run(self, t1, dt, scheme="rk4"):
        """Integrate to t1 with step dt; return (node positions at t1 in jtether's order and frame, run
        seconds (the Step call only), stats)."""
        import moordyn

        with tempfile.TemporaryDirectory() as tmp:
            path = os.path.join(tmp, "line.txt")
            with open(path, "w") as f:
                f.write(self.input_text(dt, scheme))
            cwd = os.getcwd()
            os.chdir(tmp)  # MoorDyn writes its outputs next to the input
            try:
                system = moordyn.Create(path)
                moordyn.SetVerbosity(system, moordyn.LEVEL_NONE) if hasattr(moordyn, "SetVerbosity") else None
                moordyn.Init_NoIC(system, [], [])
                self._straighten(system)
                start = time.perf_counter()
                moordyn.Step(system, [], [], 0.0, t1)
                seconds = time.perf_counter() - start
                line = moordyn.GetLine(system, 1)
                nodes = np.array([moordyn.GetLineNodePos(line, i) for i in range(self.n + 1)])
                tension = np.linalg.norm(moordyn.GetLineNodeTen(line, 0))
                moordyn.Close(system)
            finally:
                os.chdir(cwd)
        return _flip(nodes[::-1]), seconds, dict(n_steps=int(round(t1 / dt)), dt=dt, scheme=scheme,
                                                  tension_platform=float(tension))

    def _straighten(self, system):
        """Overwrite the catenary that Init_NoIC leaves with the straight initial line, wherever the serialised
        state holds an interior node's position triple: the line object keeps the positions contiguously and the
        time integrator interleaved with the velocities, (r_i, v_i) per node."""
        import moordyn

        line = moordyn.GetLine(system, 1)
        old = np.array([moordyn.GetLineNodePos(line, i) for i in range(1, self.n)])
        new = self.initial_nodes()[1:-1]
        blob = bytearray(moordyn.Serialize(system))
        a = np.frombuffer(blob, dtype=np.float64, count=len(blob) // 8).copy()
        replaced = 0
        for k in range(old.shape[0]):
            if np.array_equal(old[k], new[k]):
                continue
            if np.count_nonzero(old[k]) == 0:
                raise RuntimeError("MoorDyn left an interior node at the origin; cannot locate it in the state")
            for i in np.nonzero(a == old[k, 0])[0]:
                if i + 3 <= a.size and np.array_equal(a[i:i + 3], old[k]):
                    a[i:i + 3] = new[k]
                    replaced += 1
        blob[: a.size * 8] = a.tobytes()
        moordyn.Deserialize(system, bytes(blob))
        self.replaced_triples = replaced
        got = np.array([moordyn.GetLineNodePos(line, i) for i in range(self.n + 1)])
        if not np.allclose(got, self.initial_nodes(), atol=1e-12 * self.L):
            raise RuntimeError("MoorDyn did not take the straight initial line")
