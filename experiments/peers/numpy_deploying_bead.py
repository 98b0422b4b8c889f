"""jtether's variable-length bead model (jtether/_models/_deploying_bead.py, `DeployingBead`) in vectorised numpy,
driven by scipy's `solve_ivp` with terminal events for the insertions and removals and a restart after each.

Same physics term by term, for a prescribed length profile L(t) and a fixed platform at the origin:

- n active segments of natural length ℓ = L_max/n_segments, the last one (next to the deployer) of natural length
  η = L(t) − (n − 1)ℓ; node masses split each segment equally between its two nodes (+M at the end body);
- segment tension from the scene's law (Hooke, Kelvin–Voigt while taut, Dashpot) with the strain rate of the
  deployer segment corrected for its growing natural length: ε̇ = ℓ̇/η − (1 + ε)L̇/η;
- the field acceleration (Hill/Clohessy–Wiltshire or uniform gravity);
- a bead inserted when η > 1.5ℓ, at natural distance ℓ from the last bead on the straight deployer segment,
  r_new = f r_last, v_new = f v_last + L̇ (ℓ/η²) r_last with f = (η − ℓ)/η; the last bead removed when η < 0.4ℓ
  (its two segments merge).

State: physical y = (r, v) of the n active free nodes (end body first), flattened, positions first; n changes
only at the restarts. The energy bookkeeping of jtether's state (dissipation, deployer work) is not integrated.
L(t), L̇(t) come from a numpy version of the scene's profile (SmoothProfile: de Casteljau for the Bernstein
polynomial and its derivative; UniformRate; Exponential), checked against the jtether deployer's `rates` in tests/test_peers.py.
"""

import math
import time

import numpy as np
import scipy.integrate
import scipy.sparse as sp

import jtether as jt
from experiments.peers.numpy_bead import add_field_acceleration, law_and_field


class NumpyProfile:
    """L(t) and L̇(t) of a jtether profile deployer, in numpy."""

    def __init__(self, deployer, initial_length):
        self.L0 = float(initial_length)
        if isinstance(deployer, jt.SmoothProfile):
            self.kind = "smooth"
            self.duration = float(deployer.duration)
            self.L1 = float(deployer.final_length)
            self.c = np.concatenate([np.zeros(2), np.asarray(deployer.coefficients, float), np.ones(2)])
            self.c = [float(x) for x in self.c]
        elif isinstance(deployer, jt.UniformRate):
            self.kind = "uniform"
            self.rate = float(deployer.rate)
            self.end = (float(deployer.final_length) - self.L0) / self.rate
        elif isinstance(deployer, jt.Exponential):
            self.kind = "exponential"
            self.kappa = float(deployer.kappa)
            self.end = math.log(float(deployer.final_length) / self.L0) / self.kappa
        else:
            raise ValueError(f"deployer {type(deployer).__name__} not in the numpy peer")

    @staticmethod
    def _bezier(c, tau):
        """s(τ) and s'(τ) by de Casteljau's algorithm, as jtether evaluates s and its forward-mode derivative, in
        plain floats (numpy on arrays of 8 costs more than the rest of the right-hand side)."""
        dc = [0.0] * len(c)
        while len(c) > 1:
            dc = [(1.0 - tau) * da - a + tau * db + b for a, b, da, db in zip(c[:-1], c[1:], dc[:-1], dc[1:])]
            c = [(1.0 - tau) * a + tau * b for a, b in zip(c[:-1], c[1:])]
        return c[0], dc[0]

    def rates(self, t):
        """(L [m], L̇ [m/s]) at time t [s]."""
        if self.kind == "smooth":
            tau = t / self.duration
            inside = 0.0 <= tau <= 1.0
            tau_h = min(max(tau, 0.0), 1.0)
            span = self.L1 - self.L0
            shape, slope = self._bezier(self.c, tau_h)
            length = self.L0 + span * shape
            rate = span * slope / self.duration if inside else 0.0
            return length, rate
        if self.kind == "uniform":
            th = min(max(t, 0.0), self.end)
            return self.L0 + self.rate * th, (self.rate if 0.0 <= t <= self.end else 0.0)
        th = min(max(t, 0.0), self.end)
        length = self.L0 * math.exp(self.kappa * th)
        return length, (self.kappa * length if 0.0 <= t <= self.end else 0.0)


class NumpyDeployingBead:
    """The `bead:N` equations of a variable-length `scene` (prescribed profile, fixed platform), in numpy."""

    def __init__(self, scene: jt.Scene, n_segments: int):
        if not scene.variable_length or not scene.platform.fixed:
            raise ValueError("the numpy deploying peer covers profile deployers with a fixed platform")
        self.scene = scene
        self.model = jt.DeployingBead.for_scene(scene, n_segments)
        self.ell = float(self.model.segment_length)
        self.insert_above = float(self.model.insert_above)
        self.remove_below = float(self.model.remove_below)
        self.capacity = int(self.model.capacity)
        tether = scene.tether
        self.rho, self.EA, self.M = float(tether.density), float(tether.EA), float(scene.end_body.mass)
        self.law, self.alpha, self.field, self.w, self.g = law_and_field(scene)
        self.profile = NumpyProfile(scene.deployer, float(tether.length))
        length, time_ = self.model.scales(scene)
        self.length_scale, self.time_scale = float(length), float(time_)
        self.nfev = 0
        (q, p, _), n = self.model.initial_state(scene)
        L, T = self.length_scale, self.time_scale
        self._y0 = (np.concatenate([(np.asarray(q)[:n] * L).ravel(), (np.asarray(p)[:n] * (L / T)).ravel()]), int(n))

    # -- state -------------------------------------------------------------------------------------------------
    def y0(self):
        """(physical initial state, active segments), from jtether's own initial condition."""
        y, n = self._y0
        return y.copy(), n

    @staticmethod
    def split(y, n):
        return y[: 3 * n].reshape(n, 3), y[3 * n:].reshape(n, 3)

    def eta(self, t, n):
        length, rate = self.profile.rates(t)
        return length - (n - 1) * self.ell, rate

    def ell0(self, eta, n):
        out = np.full(n, self.ell)
        out[-1] = eta
        return out

    def masses(self, eta, n):
        ell0 = self.ell0(eta, n)
        before = np.concatenate([[0.0], ell0[:-1]])
        m = 0.5 * self.rho * (before + ell0)
        m[0] += self.M
        return m

    def _segments(self, t, r, v, n):
        eta, rate = self.eta(t, n)
        ell0 = self.ell0(eta, n)
        R = np.concatenate([r, np.zeros((1, 3))])
        V = np.concatenate([v, np.zeros((1, 3))])
        d = R[1:] - R[:-1]
        ell = np.sqrt(np.einsum("ij,ij->i", d, d))
        tangent = d / np.where(ell > 0, ell, 1.0)[:, None]
        strain = ell / ell0 - 1.0
        strain_rate = np.einsum("ij,ij->i", tangent, V[1:] - V[:-1]) / ell0
        strain_rate[-1] -= (1.0 + strain[-1]) * rate / eta
        if self.law == "hooke":
            N = self.EA * np.maximum(strain, 0.0)
        elif self.law == "kelvin_voigt":
            N = np.where(strain >= 0.0, self.EA * (strain + self.alpha * strain_rate), 0.0)
        else:
            N = self.EA * (np.maximum(strain, 0.0) + self.alpha * strain_rate)
        return eta, rate, tangent, strain, strain_rate, N

    def tensions(self, t, y, n):
        r, v = self.split(y, n)
        return self._segments(t, r, v, n)[-1]

    def accel(self, t, r, v, n):
        eta, _, tangent, _, _, N = self._segments(t, r, v, n)
        f = N[:, None] * tangent  # on node k; minus on node k + 1
        force = f.copy()
        force[1:] -= f[:-1]
        a = force / self.masses(eta, n)[:, None]
        return add_field_acceleration(a, self.field, self.w, self.g, r, v)

    def rhs(self, t, y, n):
        self.nfev += 1
        r, v = self.split(y, n)
        return np.concatenate([v.ravel(), self.accel(t, r, v, n).ravel()])

    # -- remeshing ---------------------------------------------------------------------------------------------
    def insert(self, t, y, n):
        eta, rate = self.eta(t, n)
        r, v = self.split(y, n)
        f = (eta - self.ell) / eta
        r_new = f * r[-1]
        v_new = f * v[-1] + rate * (self.ell / eta**2) * r[-1]
        r = np.concatenate([r, r_new[None]])
        v = np.concatenate([v, v_new[None]])
        return np.concatenate([r.ravel(), v.ravel()]), n + 1

    def remove(self, t, y, n):
        r, v = self.split(y, n)
        return np.concatenate([r[:-1].ravel(), v[:-1].ravel()]), n - 1

    def sparsity(self, n):
        """Pattern of ∂rhs/∂y: ṙ = v (identity block), v̇_k depends on r, v of nodes k−1, k, k+1 (3×3 blocks,
        the Hill frame's Coriolis coupling inside each block)."""
        node = sp.eye(n, k=-1) + sp.eye(n) + sp.eye(n, k=1)
        block = sp.kron(node, np.ones((3, 3)), format="csr")
        Z = sp.csr_matrix((3 * n, 3 * n))
        return sp.bmat([[Z, sp.eye(3 * n)], [block, block]], format="csc")

    def atol_vector(self, atol, n):
        """jtether's tolerances act on r/L_max and v·T/L_max: the same in physical units."""
        L, T = self.length_scale, self.time_scale
        return np.concatenate([np.full(3 * n, atol * L), np.full(3 * n, atol * L / T)])

    # -- driver --------------------------------------------------------------------------------------------------
    def solve_ivp(self, method, t1, rtol, atol, *, max_seconds=None, first_step=None):
        """Integrate 0 → t1 with solve_ivp, stopping at each insertion/removal event (terminal, located by
        scipy's root finder on the dense output), remeshing and restarting. Returns (end state, n, run seconds,
        stats). Radau/BDF get the Jacobian's sparsity pattern (finite differences on it); LSODA and DOP853 none."""
        y, n = self.y0()
        t = 0.0
        self.nfev = 0
        stats = dict(n_steps=0, nfev=0, njev=0, nlu=0, inserted=0, removed=0, restarts=0, message="")
        deadline = None if max_seconds is None else time.perf_counter() + max_seconds
        start = time.perf_counter()
        while t < t1:
            n_now = n

            def fun(t_, y_):
                if deadline is not None and time.perf_counter() > deadline:
                    raise TimeoutError(f"{method} over its time budget of {max_seconds} s at t = {t_:g}")
                return self.rhs(t_, y_, n_now)

            def ev_insert(t_, y_):
                return self.eta(t_, n_now)[0] - self.insert_above * self.ell
            ev_insert.terminal, ev_insert.direction = True, 1.0

            def ev_remove(t_, y_):
                return (self.eta(t_, n_now)[0] - self.remove_below * self.ell) if n_now >= 2 else 1.0
            ev_remove.terminal, ev_remove.direction = True, -1.0

            kwargs = {}
            if method in ("Radau", "BDF"):
                kwargs["jac_sparsity"] = self.sparsity(n)
            sol = scipy.integrate.solve_ivp(fun, (t, t1), y, method=method, rtol=rtol, atol=self.atol_vector(atol, n),
                                            events=[ev_insert, ev_remove], **kwargs)
            if sol.status < 0:
                raise RuntimeError(f"{method} failed at t = {sol.t[-1]:g}: {sol.message}")
            stats["n_steps"] += len(sol.t) - 1
            for k in ("nfev", "njev", "nlu"):
                stats[k] += int(getattr(sol, k))
            stats["message"] = str(sol.message)
            if sol.status == 1:  # an event: remesh and restart
                if len(sol.t_events[0]):
                    t, y = float(sol.t_events[0][0]), sol.y_events[0][0]
                    y, n = self.insert(t, y, n)
                    stats["inserted"] += 1
                else:
                    t, y = float(sol.t_events[1][0]), sol.y_events[1][0]
                    y, n = self.remove(t, y, n)
                    stats["removed"] += 1
                if n > self.capacity:
                    raise RuntimeError("capacity exceeded")
                stats["restarts"] += 1
            else:
                t, y = t1, sol.y[:, -1]
        seconds = time.perf_counter() - start
        return y, n, seconds, stats
