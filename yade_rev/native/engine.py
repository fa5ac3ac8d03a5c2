"""The native 2D DEM: discs, linear spring-dashpot contacts with Coulomb friction, a deforming periodic
cell, and the third-order Gear predictor-corrector (Allen and Tildesley 1987, section 3.6).

Kinematics of the cell. The cell ``h`` follows an imposed velocity gradient L: each step
``h <- (I + L dt) h`` (as YADE's ``Cell.velGrad``, but applied in the step it is given). A disc moves
with the affine field plus its own fluctuation, ``dx/dt = L x + w`` with ``m dw/dt = f`` (in the
continuum this is exactly what YADE's homothetic velocity update gives for ``w = v - L x``). Each step
``x <- (I + L dt) x + du``, ``du`` the Gear increment of the fluctuating displacement. The relative
velocity of a contact is ``L d + w_j - w_i`` (d the branch vector), so a purely affine motion
deforms the contacts exactly like the cell.

Contact law (paper section 3, with YADE FrictViscoMat's viscous form). For overlap ``delta > 0``:
``f_n = k_n delta - c_n v_n`` with ``c_n = beta 2 sqrt(m_i m_j / (m_i + m_j) k_n)`` (not clipped: the
viscous part may pull when discs separate fast, as in YADE); the tangential force is a scalar along
``t = (-n_y, n_x)`` incremented by ``-k_t du_t`` (so it turns with the normal exactly) and clipped at
``mu k_n delta`` (``coulomb="elastic"``: the paper's ``|f_t| <= mu f_n``) or at ``mu |f_n|``
(``coulomb="total"``: YADE's FrictViscoMat, which includes the viscous part). A contact that opens
forgets its tangential force. Torques act at the contact point, ``r - delta / 2`` from each centre.
``du_t`` is the tangential displacement of the contact point since the last force evaluation, taken
from the two configurations (with Gear's scheme the positions are not the integral of the predicted
velocities: a velocity-based increment made the tangential spring lose energy at first order in dt).

Gear predictor-corrector, scaled derivatives r1 = dt w, r2 = dt^2 a / 2, r3 = dt^3 b / 6 for
translations (and the same for rotations): predict with the Pascal triangle, evaluate forces at the
predicted positions and velocities, correct with (1/6, 5/6, 1, 1/3) times ``dt^2 a / 2 - r2_predicted``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from yade_rev.errors import SpecError
from yade_rev.native import neighbours
from yade_rev.native.sample import Sample

#: Gear's corrector for second-order equations with four values (Allen and Tildesley, table E.2).
GEAR = (1.0 / 6.0, 5.0 / 6.0, 1.0, 1.0 / 3.0)
COULOMB_LIMITS = ("elastic", "total")


@dataclass(frozen=True)
class ContactModel:
    """Contact law and numerics of the native DEM.

    ``k_n``, ``k_t`` stiffnesses; ``mu`` Coulomb coefficient; ``damping_ratio`` beta, the fraction of
    critical damping of the two-disc normal oscillation; ``coulomb`` which normal force bounds f_t
    (see the module docstring); ``dt`` the time step; ``skin`` the neighbour-list margin (a length).
    """

    k_n: float
    k_t: float
    mu: float
    damping_ratio: float
    dt: float
    skin: float
    coulomb: str = "elastic"

    def __post_init__(self) -> None:
        for name in ("k_n", "k_t", "dt", "skin"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise SpecError(f"ContactModel.{name} = {value!r}: expected a positive finite number")
        for name in ("mu", "damping_ratio"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
                raise SpecError(f"ContactModel.{name} = {value!r}: expected a finite number >= 0")
        if self.coulomb not in COULOMB_LIMITS:
            raise SpecError(f"ContactModel.coulomb = {self.coulomb!r}: expected one of {COULOMB_LIMITS}")


@dataclass
class Forces:
    """Contact forces of the last step over the candidate pairs (m,): ``touching`` marks real contacts.

    ``d`` (m, 2) branch vectors, ``n`` (m, 2) normals, ``overlap`` (m,), ``fn`` (m,) total normal force
    (elastic plus viscous) on j along n, ``fn_elastic`` (m,), ``ft`` (m,) tangential force on j along t.
    """

    touching: np.ndarray
    d: np.ndarray
    n: np.ndarray
    overlap: np.ndarray
    fn: np.ndarray
    fn_elastic: np.ndarray
    ft: np.ndarray

    @property
    def vector(self) -> np.ndarray:
        """(m, 2) total force on j (zero for pairs not touching)."""
        t = np.stack([-self.n[:, 1], self.n[:, 0]], axis=1)
        return (self.fn * self.touching)[:, None] * self.n + (self.ft * self.touching)[:, None] * t


class NativeDem:
    """A periodic 2D disc assembly advanced by the Gear predictor-corrector; arrays of the whole REV.

    ``step(L)`` advances one step under the velocity gradient L (2, 2). Energies: ``kinetic_energy``,
    ``elastic_energy`` and the cumulated ``dissipated_viscous``, ``dissipated_friction`` and
    ``boundary_work`` (the work of the cell on the sample, ``S sigma : L dt`` summed, sigma tension
    positive), so that ``kinetic + elastic + dissipated - boundary_work`` stays constant.
    """

    def __init__(self, sample: Sample, model: ContactModel) -> None:
        s = sample.copy()
        self.model = model
        self.radius, self.mass, self.inertia = s.radius, s.mass, s.inertia
        self.r_max = float(s.radius.max())
        self.h, self.F = s.h, s.F
        self.x, self.theta = s.x, s.theta
        n = s.n
        dt = model.dt
        # Gear's scaled derivatives of the fluctuating displacement and of the rotation.
        self.r = np.zeros((3, n, 2))
        self.r[0] = dt * s.w
        self.q = np.zeros((3, n))
        self.q[0] = dt * s.omega
        self.time, self.iteration = s.time, s.iteration
        self.dissipated_viscous = self.dissipated_friction = self.boundary_work = 0.0
        self.rebuilds = 0
        # The configuration of the last force evaluation: tangential increments are measured from it.
        self.x_eval, self.h_eval, self.theta_eval = self.x.copy(), self.h.copy(), self.theta.copy()
        self._build(s.i, s.j, s.k, s.ft)
        self.force = np.zeros((n, 2))
        self.torque = np.zeros(n)
        self.forces = self._contact_forces(np.zeros((2, 2)), self.r[0] / dt, self.q[0] / dt, commit=False)

    # -- neighbour list ---------------------------------------------------------------------------------
    def _build(self, i_old: np.ndarray, j_old: np.ndarray, k_old: np.ndarray, ft_old: np.ndarray) -> None:
        """Wrap the centres, rebuild the candidate pairs and carry the tangential history over."""
        n = len(self.radius)
        self.x, shift = neighbours.wrap(self.x, self.h)
        self.x_eval = self.x_eval - shift @ self.h_eval.T
        k_old = k_old + shift[j_old] - shift[i_old]  # the same images after wrapping
        self.i, self.j, self.k = neighbours.build(self.x, self.radius, self.h, self.model.skin)
        # A pair's tangential force is zero unless it touched in the last step: it is its history.
        self.ft = np.zeros(len(self.i))
        if len(i_old):
            new_keys = neighbours.contact_keys(self.i, self.j, self.k, n)
            old_keys = neighbours.contact_keys(i_old, j_old, k_old, n)
            pos = np.clip(np.searchsorted(new_keys, old_keys), 0, max(len(new_keys) - 1, 0))
            found = (new_keys[pos] == old_keys) if len(new_keys) else np.zeros(len(old_keys), dtype=bool)
            self.ft[pos[found]] = ft_old[found]
        self.x_built, self.h_built = self.x.copy(), self.h.copy()
        self.rebuilds += 1
        m_i, m_j = self.mass[self.i], self.mass[self.j]
        self.c_n = self.model.damping_ratio * 2.0 * np.sqrt(m_i * m_j / (m_i + m_j) * self.model.k_n)

    # -- one step -----------------------------------------------------------------------------------------
    def step(self, L: np.ndarray) -> None:
        """Advance one time step under the velocity gradient L (2, 2)."""
        dt = self.model.dt
        A = np.eye(2) + L * dt
        r, q = self.r, self.q
        du = r[0] + r[1] + r[2]
        r_p = np.stack([r[0] + 2.0 * r[1] + 3.0 * r[2], r[1] + 3.0 * r[2], r[2]])
        dtheta = q[0] + q[1] + q[2]
        q_p = np.stack([q[0] + 2.0 * q[1] + 3.0 * q[2], q[1] + 3.0 * q[2], q[2]])
        sigma_old = self._raw_stress()
        area_old = self.area
        self.h = A @ self.h
        self.F = A @ self.F
        self.x = self.x @ A.T + du
        self.theta = self.theta + dtheta
        if neighbours.needs_rebuild(self.x, self.h, self.x_built, self.h_built, self.model.skin, self.r_max):
            keep = self.ft != 0.0
            self._build(self.i[keep], self.j[keep], self.k[keep], self.ft[keep])
        self.forces = self._contact_forces(L, r_p[0] / dt, q_p[0] / dt, commit=True)
        c0, c1, c2, c3 = GEAR
        corr = 0.5 * dt * dt * self.force / self.mass[:, None] - r_p[1]
        self.x = self.x + c0 * corr
        self.r = np.stack([r_p[0] + c1 * corr, r_p[1] + c2 * corr, r_p[2] + c3 * corr])
        corr_q = 0.5 * dt * dt * self.torque / self.inertia - q_p[1]
        self.theta = self.theta + c0 * corr_q
        self.q = np.stack([q_p[0] + c1 * corr_q, q_p[1] + c2 * corr_q, q_p[2] + c3 * corr_q])
        # Trapezoidal rule for the work the cell does on the sample (sigma tension positive).
        power_old = area_old * float(np.sum(sigma_old * L))
        self.boundary_work += 0.5 * dt * (power_old + self.area * float(np.sum(self._raw_stress() * L)))
        self.time += dt
        self.iteration += 1

    def _contact_forces(self, L: np.ndarray, w: np.ndarray, omega: np.ndarray, *, commit: bool) -> Forces:
        """Forces and torques on the discs from every touching pair, at positions x, velocities w, omega."""
        model, dt = self.model, self.model.dt
        i, j = self.i, self.j
        d = self.x[j] + self.k @ self.h.T - self.x[i]
        dist = np.sqrt(np.einsum("ci,ci->c", d, d))
        nrm = d / dist[:, None]
        t = np.stack([-nrm[:, 1], nrm[:, 0]], axis=1)
        overlap = self.radius[i] + self.radius[j] - dist
        touching = overlap > 0.0
        v = d @ L.T + w[j] - w[i]
        a_i = self.radius[i] - 0.5 * overlap
        a_j = self.radius[j] - 0.5 * overlap
        v_n = np.einsum("ci,ci->c", v, nrm)
        # The tangential increment from the configurations (Gear's positions are not the integral of
        # its predicted velocities): relative displacement of the contact point since the last evaluation.
        dx = self.x - self.x_eval
        dd = dx[j] - dx[i] + self.k @ (self.h - self.h_eval).T
        dtheta = self.theta - self.theta_eval
        du_t = np.einsum("ci,ci->c", dd, t) - a_i * dtheta[i] - a_j * dtheta[j]
        fn_el = np.where(touching, model.k_n * overlap, 0.0)
        f_visc = np.where(touching, -self.c_n * v_n, 0.0)
        fn = fn_el + f_visc
        trial = np.where(touching, self.ft - model.k_t * du_t, 0.0)
        limit = model.mu * (fn_el if model.coulomb == "elastic" else np.abs(fn))
        ft = np.clip(trial, -limit, limit)
        if commit:
            self.dissipated_viscous += float(np.sum(self.c_n * v_n * v_n * touching)) * dt
            # Work of the step's tangential displacement on the spring minus its elastic energy change.
            # A contact that opens loses its tangential spring's energy: friction's too.
            ft_old = np.where(touching, self.ft, 0.0)
            work = -0.5 * (ft_old + ft) * du_t * touching
            lost = 0.5 * float(np.sum(np.where(touching, 0.0, self.ft) ** 2)) / model.k_t
            self.dissipated_friction += float(np.sum(work - 0.5 * (ft * ft - ft_old * ft_old) / model.k_t)) + lost
            self.ft = ft
            self.x_eval, self.h_eval, self.theta_eval = self.x.copy(), self.h.copy(), self.theta.copy()
        f = fn[:, None] * nrm + ft[:, None] * t
        n = len(self.radius)
        self.force = np.stack(
            [np.bincount(j, f[:, c], n) - np.bincount(i, f[:, c], n) for c in (0, 1)], axis=1
        )
        self.torque = -np.bincount(i, a_i * ft, n) - np.bincount(j, a_j * ft, n)
        return Forces(touching, d, nrm, overlap, fn, fn_el, ft)

    # -- observables -----------------------------------------------------------------------------------
    @property
    def area(self) -> float:
        return float(abs(np.linalg.det(self.h)))

    @property
    def w(self) -> np.ndarray:
        """(n, 2) fluctuating velocities (Gear's first derivative; corrected)."""
        return self.r[0] / self.model.dt

    @property
    def omega(self) -> np.ndarray:
        return self.q[0] / self.model.dt

    def _raw_stress(self) -> np.ndarray:
        c = self.forces
        return -np.einsum("ci,cj->ij", c.vector, c.d) / self.area

    def stress(self) -> np.ndarray:
        """2D Cauchy stress (2, 2), tension positive: -sum(f_c (x) l_c) / S, symmetrised (as YADE's reader)."""
        s = self._raw_stress()
        return 0.5 * (s + s.T)

    def unbalanced(self) -> float:
        """Mean resultant force on the discs over the mean contact force (YADE's ``unbalancedForce``)."""
        c = self.forces
        n_contacts = int(np.count_nonzero(c.touching))
        if n_contacts == 0:
            return float("inf")
        mean_contact = float(np.sum(np.linalg.norm(c.vector, axis=1))) / n_contacts
        return float(np.mean(np.linalg.norm(self.force, axis=1))) / mean_contact

    def kinetic_energy(self) -> float:
        w, om = self.w, self.omega
        return 0.5 * float(np.sum(self.mass * np.einsum("ci,ci->c", w, w)) + np.sum(self.inertia * om * om))

    def elastic_energy(self) -> float:
        c = self.forces
        el = c.fn_elastic**2 / self.model.k_n + np.where(c.touching, c.ft, 0.0) ** 2 / self.model.k_t
        return 0.5 * float(np.sum(el))

    def momentum(self) -> np.ndarray:
        """(2,) total fluctuating momentum."""
        return np.sum(self.mass[:, None] * self.w, axis=0)

    def sample(self) -> Sample:
        """The current state as a plain :class:`Sample` (touching contacts and their history only)."""
        keep = self.ft != 0.0
        return Sample(
            x=self.x.copy(),
            w=self.w.copy(),
            omega=self.omega.copy(),
            theta=self.theta.copy(),
            radius=self.radius.copy(),
            mass=self.mass.copy(),
            inertia=self.inertia.copy(),
            h=self.h.copy(),
            F=self.F.copy(),
            i=self.i[keep].copy(),
            j=self.j[keep].copy(),
            k=self.k[keep].copy(),
            ft=self.ft[keep].copy(),
            time=self.time,
            iteration=self.iteration,
        )
