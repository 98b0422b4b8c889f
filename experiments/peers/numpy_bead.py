"""jtether's fixed-length bead equations (jtether/_models/_bead.py, _chain.py) in vectorised numpy, with an
analytic sparse Jacobian, driven by scipy's `solve_ivp` and by a fixed-step classic RK4.

Same physics term by term: node masses ρℓ/2 + M at the end body and ρℓ at every bead (a fixed platform at the
origin absorbs its half segment), segment tension from the scene's law (Hooke, Kelvin–Voigt while taut, Dashpot),
and the field acceleration (Hill/Clohessy–Wiltshire or uniform gravity). The state is physical: y = (r, v) of the
free nodes, flattened, positions first. Only fixed platforms are supported (all benchmark scenes).
"""

import time

import numpy as np
import scipy.integrate
import scipy.sparse as sp

import jtether as jt



def law_and_field(scene):
    """(law name, α [s], field name, ω [rad/s], g [m/s²]) of a jtether scene, for the numpy peers; ω and g are 0
    where the field has none. Raises for laws the peers do not implement."""
    law, field = scene.tether.law, scene.field
    if isinstance(law, jt.Hooke):
        name, alpha = "hooke", 0.0
    elif isinstance(law, jt.KelvinVoigt):
        name, alpha = "kelvin_voigt", float(law.alpha)
    elif isinstance(law, jt.Dashpot):
        name, alpha = "dashpot", float(law.alpha)
    else:
        raise ValueError(f"law {type(law).__name__} not in the numpy peer")
    if isinstance(field, jt.HillFrame):
        return name, alpha, "hill", float(field.mean_motion), 0.0
    if isinstance(field, jt.UniformGravity):
        return name, alpha, "gravity", 0.0, float(field.g)
    return name, alpha, "free", 0.0, 0.0


def add_field_acceleration(a, field, w, g, r, v):
    """Add to `a` (in place, as the peers did inline) the field's acceleration of free points at r with velocities
    v: the Hill/CW terms, or gravity along +z. Returns `a`."""
    if field == "hill":
        a[:, 0] += 2 * w * v[:, 2]
        a[:, 1] -= w * w * r[:, 1]
        a[:, 2] += -2 * w * v[:, 0] + 3 * w * w * r[:, 2]
    elif field == "gravity":
        a[:, 2] += g
    return a

class NumpyBead:
    """The bead:N equations of a fixed-length `scene` with a fixed platform, in numpy."""

    def __init__(self, scene: jt.Scene, n_segments: int):
        if scene.variable_length or not scene.platform.fixed:
            raise ValueError("the numpy peer covers fixed-length scenes with a fixed platform")
        self.scene = scene
        self.model = jt.Bead(n_segments)
        self.n = n_segments  # free nodes: 0 .. n-1 (end body first); node n is the platform at the origin
        tether = scene.tether
        self.length = float(tether.length)
        self.ell0 = self.length / n_segments
        self.EA = float(tether.EA)
        self.masses = np.asarray(self.model.node_masses(scene))[: self.n].astype(float)
        self.law, self.alpha, self.field, self.w, self.g = law_and_field(scene)
        if self.field == "hill":
            self.time_scale = 1.0 / self.w
        elif self.field == "gravity":
            self.time_scale = float(np.sqrt(self.length / self.g))
        else:
            self.time_scale = float(np.sqrt((float(scene.end_body.mass) + float(tether.density) * self.length)
                                            * self.length / self.EA))
        self.nfev = 0
        self.njev = 0

    # -- state ---------------------------------------------------------------------------------------------
    def y0(self) -> np.ndarray:
        """The initial state, from jtether's own initial condition (so both start from the same numbers)."""
        y = self.model.initial_state(self.scene)
        L, T = self.length, self.time_scale
        return np.concatenate([np.asarray(y[0]).ravel() * L, np.asarray(y[1]).ravel() * (L / T)])

    def split(self, y):
        n = self.n
        return y[: 3 * n].reshape(n, 3), y[3 * n:].reshape(n, 3)

    def _full(self, r, v):
        z = np.zeros((1, 3))
        return np.concatenate([r, z]), np.concatenate([v, z])

    def _segments(self, r, v):
        R, V = self._full(r, v)
        d = R[1:] - R[:-1]
        dv = V[1:] - V[:-1]
        ell = np.sqrt(np.einsum("ij,ij->i", d, d))
        t = d / np.where(ell > 0, ell, 1.0)[:, None]
        strain = ell / self.ell0 - 1.0
        rate = np.einsum("ij,ij->i", t, dv) / self.ell0
        taut = strain >= 0.0
        if self.law == "hooke":
            N = self.EA * np.maximum(strain, 0.0)
        elif self.law == "kelvin_voigt":
            N = np.where(taut, self.EA * (strain + self.alpha * rate), 0.0)
        else:
            N = self.EA * (np.maximum(strain, 0.0) + self.alpha * rate)
        return d, dv, ell, t, strain, rate, taut, N

    def tensions(self, y):
        return self._segments(*self.split(y))[-1]

    def accel(self, r, v):
        *_, t, _, _, _, N = self._segments(r, v)
        f = N[:, None] * t  # on node k; minus on node k + 1
        force = f[: self.n].copy()
        force[1:] -= f[: self.n - 1]
        a = force / self.masses[:, None]
        return add_field_acceleration(a, self.field, self.w, self.g, r, v)

    def rhs(self, t, y):
        self.nfev += 1
        r, v = self.split(y)
        return np.concatenate([v.ravel(), self.accel(r, v).ravel()])

    # -- analytic Jacobian -----------------------------------------------------------------------------------
    def _blocks(self, y):
        """∂f_k/∂d_k (A) and ∂f_k/∂Δv_k (B) of every segment's force f_k = N t on node k, d = r_{k+1} − r_k."""
        d, dv, ell, t, strain, rate, taut, N = self._segments(*self.split(y))
        eye = np.eye(3)
        P = (eye[None] - t[:, :, None] * t[:, None, :]) / np.where(ell > 0, ell, 1.0)[:, None, None]  # ∂t/∂d
        EA, a, l0 = self.EA, self.alpha, self.ell0
        elastic_slope = np.where(taut, EA / l0, 0.0)  # ∂N_el/∂ℓ
        dN_dd = elastic_slope[:, None] * t + EA * a / l0 * np.einsum("kij,kj->ki", P, dv)
        dN_ddv = EA * a / l0 * t
        if self.law == "kelvin_voigt":
            dN_dd = np.where(taut[:, None], dN_dd, 0.0)
            dN_ddv = np.where(taut[:, None], dN_ddv, 0.0)
        elif self.law == "hooke":
            dN_ddv = 0.0 * dN_ddv
        A = t[:, :, None] * dN_dd[:, None, :] + N[:, None, None] * P
        B = t[:, :, None] * dN_ddv[:, None, :]
        return A, B

    def _chain_matrix(self, blocks):
        """Sparse ∂(force/m)/∂x of the free nodes for per-segment blocks (segment k between nodes k, k+1)."""
        n = self.n
        rows, cols, vals = [], [], []
        ii, jj = np.meshgrid(np.arange(3), np.arange(3), indexing="ij")
        for k in range(n):  # segments 0..n-1; segment n-1 ends at the platform
            Bk = blocks[k]
            # f_k acts +on node k, −on node k+1, and depends on x_{k+1} − x_k
            for node, sign_f in ((k, 1.0), (k + 1, -1.0)):
                if node >= n:
                    continue
                for other, sign_x in ((k + 1, 1.0), (k, -1.0)):
                    if other >= n:
                        continue
                    rows.append((3 * node + ii).ravel())
                    cols.append((3 * other + jj).ravel())
                    vals.append((sign_f * sign_x * Bk / self.masses[node]).ravel())
        return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                             shape=(3 * n, 3 * n))

    def jac(self, t, y):
        """The analytic Jacobian of `rhs`, as a sparse CSC matrix (block tridiagonal in node order)."""
        self.njev += 1
        n = self.n
        A, B = self._blocks(y)
        K = self._chain_matrix(A)
        C = self._chain_matrix(B)
        if self.field == "hill":
            w = self.w
            gr = np.diag([0.0, -w * w, 3 * w * w])
            gv = np.array([[0, 0, 2 * w], [0, 0, 0], [-2 * w, 0, 0]], float)
            K = K + sp.kron(sp.eye(n), gr)
            C = C + sp.kron(sp.eye(n), gv)
        Z = sp.csr_matrix((3 * n, 3 * n))
        return sp.bmat([[Z, sp.eye(3 * n)], [K, C]], format="csc")

    def max_frequency(self):
        return 2.0 * np.sqrt(self.EA / (self.ell0 * self.masses.min()))

    # -- drivers -------------------------------------------------------------------------------------------------
    def atol_vector(self, atol):
        """jtether's tolerances act on positions/L and velocities·T/L: the same in physical units."""
        n, L, T = self.n, self.length, self.time_scale
        return np.concatenate([np.full(3 * n, atol * L), np.full(3 * n, atol * L / T)])

    def solve_ivp(self, method, t1, rtol, atol, *, analytic_jac=True, t_eval=None, max_seconds=None):
        """scipy's solve_ivp; returns (end state, run seconds, stats). Radau/BDF get the analytic sparse Jacobian,
        LSODA the same Jacobian dense (scipy's LSODA takes no sparse matrix)."""
        self.nfev = self.njev = 0
        kwargs = {}
        if method in ("Radau", "BDF") and analytic_jac:
            kwargs["jac"] = self.jac
        elif method == "LSODA" and analytic_jac:
            kwargs["jac"] = lambda t, y: self.jac(t, y).toarray()
        fun = self.rhs
        if max_seconds is not None:
            deadline = time.perf_counter() + max_seconds

            def fun(t, y):
                if time.perf_counter() > deadline:
                    raise TimeoutError(f"{method} over its time budget of {max_seconds} s at t = {t:g}")
                return self.rhs(t, y)
        start = time.perf_counter()
        sol = scipy.integrate.solve_ivp(fun, (0.0, t1), self.y0(), method=method, rtol=rtol,
                                        atol=self.atol_vector(atol), t_eval=t_eval, **kwargs)
        seconds = time.perf_counter() - start
        stats = dict(nfev=int(sol.nfev), njev=int(sol.njev), nlu=int(sol.nlu), status=int(sol.status),
                     message=str(sol.message), n_steps=int(len(sol.t) - 1) if t_eval is None else None)
        return sol.y[:, -1], seconds, stats

    def rk4(self, t1, h):
        """Classic fixed-step RK4 with step h (the last step shortened to land on t1); returns (end state, run
        seconds, stats). Stops early, returning NaN, once the state leaves 100 tether lengths (unstable)."""
        y = self.y0()
        n_steps = int(np.ceil(t1 / h - 1e-9))
        hs = np.full(n_steps, t1 / n_steps)
        f = self.rhs
        start = time.perf_counter()
        bound = 100.0 * self.length
        t = 0.0
        for i, dt in enumerate(hs):
            k1 = f(t, y)
            k2 = f(t + dt / 2, y + dt / 2 * k1)
            k3 = f(t + dt / 2, y + dt / 2 * k2)
            k4 = f(t + dt, y + dt * k3)
            y = y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            t += dt
            if i % 256 == 0 and not (np.all(np.isfinite(y)) and np.max(np.abs(y[: 3 * self.n])) < bound):
                y = np.full_like(y, np.nan)
                break
        if not (np.all(np.isfinite(y)) and np.max(np.abs(y[: 3 * self.n])) < bound):
            y = np.full_like(y, np.nan)
        return y, time.perf_counter() - start, dict(n_steps=n_steps, h=float(t1 / n_steps), nfev=4 * n_steps)

    def rk4_largest_stable_step(self, t1, *, iterations=8, span=None):
        """Bisection (in log h) for the largest step at which RK4 stays bounded over [0, span or t1]. The bracket
        starts at the linear estimate 2.785/ω_max (RK4's stability limit on the imaginary axis) ×[0.5, 2]."""
        span = t1 if span is None else span
        h_est = 2.785 / self.max_frequency()
        lo, hi = 0.5 * h_est, 2.0 * h_est
        while not np.all(np.isfinite(self.rk4(span, lo)[0])):
            lo, hi = lo / 2, lo
        while np.all(np.isfinite(self.rk4(span, hi)[0])):
            lo, hi = hi, 2 * hi
        for _ in range(iterations):
            mid = np.sqrt(lo * hi)
            if np.all(np.isfinite(self.rk4(span, mid)[0])):
                lo = mid
            else:
                hi = mid
        return lo
