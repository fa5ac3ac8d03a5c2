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

    ``step(L)`` advances one step under the velocity gradient L (2, 2). Energies (with ``track_energy``;
    they cost about a tenth of a step): ``kinetic_energy``,
    ``elastic_energy`` and the cumulated ``dissipated_viscous``, ``dissipated_friction`` and
    ``boundary_work`` (the work of the cell on the sample, ``S sigma : L dt`` summed, sigma tension
    positive), so that ``kinetic + elastic + dissipated - boundary_work`` stays constant.
    """

    def __init__(self, sample: Sample, model: ContactModel, *, track_energy: bool = True) -> None:
        s = sample.copy()
        self.model = model
        self.track_energy = track_energy
        self.radius, self.mass, self.inertia = s.radius, s.mass, s.inertia
        n = s.n
        self.r_max = float(s.radius.max())
        self.h, self.F = s.h, s.F
        self.x, self.theta = s.x, s.theta
        dt = model.dt
        # Gear's scaled derivatives r1, r2, r3 of the generalised fluctuation (u_x, u_y, theta), (3, n, 3).
        self.r = np.zeros((3, n, 3))
        self.r[0, :, :2] = dt * s.w
        self.r[0, :, 2] = dt * s.omega
        self._half_dt2_over_m = 0.5 * dt * dt / np.stack([s.mass, s.mass, s.inertia], axis=1)
        self.time, self.iteration = s.time, s.iteration
        self.dissipated_viscous = self.dissipated_friction = self.boundary_work = 0.0
        self.rebuilds = 0
        # The configuration of the last force evaluation: tangential increments are measured from it.
        self.x_eval, self.h_eval, self.theta_eval = self.x.copy(), self.h.copy(), self.theta.copy()
        self._build(s.i, s.j, s.k, s.ft)
        self.forces = self._contact_forces(np.zeros((2, 2)), self.r[0] / dt, commit=False)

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
        self.r_sum = self.radius[self.i] + self.radius[self.j]
        # One bincount scatters (f_x, f_y, torque) of every pair onto both discs.
        self._scatter = np.concatenate([self.j, self.i, self.j + n, self.i + n, self.i + 2 * n, self.j + 2 * n])

    # -- one step -----------------------------------------------------------------------------------------
    def step(self, L: np.ndarray) -> None:
        """Advance one time step under the velocity gradient L (2, 2)."""
        dt = self.model.dt
        moving = bool(np.any(L))
        work = moving and self.track_energy
        power_old = self.area * float(np.sum(self._raw_stress() * L)) if work else 0.0
        r = self.r
        du = r[0] + r[1] + r[2]
        r[0] += 2.0 * r[1] + 3.0 * r[2]  # Gear's predictor (Pascal's triangle), in place
        r[1] += 3.0 * r[2]
        if moving:
            A = np.eye(2) + L * dt
            self.h = A @ self.h
            self.F = A @ self.F
            self.x = self.x @ A.T + du[:, :2]
        else:
            self.x = self.x + du[:, :2]
        self.theta = self.theta + du[:, 2]
        if neighbours.needs_rebuild(self.x, self.h, self.x_built, self.h_built, self.model.skin, self.r_max):
            keep = self.ft != 0.0
            self._build(self.i[keep], self.j[keep], self.k[keep], self.ft[keep])
        self.forces = self._contact_forces(L, r[0] / dt, commit=True)
        c0, c1, c2, c3 = GEAR
        corr = self.force * self._half_dt2_over_m - r[1]
        self.x += c0 * corr[:, :2]
        self.theta += c0 * corr[:, 2]
        r[0] += c1 * corr
        r[1] += c2 * corr
        r[2] += c3 * corr
        if work:  # trapezoidal rule for the work the cell does on the sample (sigma tension positive)
            self.boundary_work += 0.5 * dt * (power_old + self.area * float(np.sum(self._raw_stress() * L)))
        self.time += dt
        self.iteration += 1

    def _contact_forces(self, L: np.ndarray, v: np.ndarray, *, commit: bool) -> Forces:
        """Forces and torques (``self.force`` (n, 3): f_x, f_y, torque) at the current configuration.

        ``v`` (n, 3) the generalised fluctuating velocities (w_x, w_y, omega) for the viscous force.
        """
        model = self.model
        i, j = self.i, self.j
        d = self.x[j] - self.x[i] + self.k @ self.h.T
        dist = np.sqrt(d[:, 0] ** 2 + d[:, 1] ** 2)
        nrm = d / dist[:, None]
        overlap = self.r_sum - dist
        touching = overlap > 0.0
        a_i = self.radius[i] - 0.5 * overlap
        a_j = self.radius[j] - 0.5 * overlap
        dv = d @ L.T + v[j, :2] - v[i, :2]
        v_n = dv[:, 0] * nrm[:, 0] + dv[:, 1] * nrm[:, 1]
        # The tangential increment from the configurations (Gear's positions are not the integral of
        # its predicted velocities): relative displacement of the contact point since the last evaluation.
        dx = self.x - self.x_eval
        dd = dx[j] - dx[i] + self.k @ (self.h - self.h_eval).T
        dtheta = self.theta - self.theta_eval
        du_t = dd[:, 1] * nrm[:, 0] - dd[:, 0] * nrm[:, 1] - a_i * dtheta[i] - a_j * dtheta[j]
        fn_el = np.where(touching, model.k_n * overlap, 0.0)
        f_visc = np.where(touching, -self.c_n * v_n, 0.0)
        fn = fn_el + f_visc
        trial = np.where(touching, self.ft - model.k_t * du_t, 0.0)
        limit = model.mu * (fn_el if model.coulomb == "elastic" else np.abs(fn))
        ft = np.clip(trial, -limit, limit)
        if commit:
            if self.track_energy:
                self._account(touching, v_n, du_t, ft)
            self.ft = ft
            self.x_eval, self.h_eval, self.theta_eval = self.x.copy(), self.h.copy(), self.theta.copy()
        fx = fn * nrm[:, 0] - ft * nrm[:, 1]
        fy = fn * nrm[:, 1] + ft * nrm[:, 0]
        weights = np.concatenate([fx, -fx, fy, -fy, -a_i * ft, -a_j * ft])
        self.force = np.bincount(self._scatter, weights, 3 * len(self.radius)).reshape(3, -1).T
        return Forces(touching, d, nrm, overlap, fn, fn_el, ft)

    def _account(self, touching: np.ndarray, v_n: np.ndarray, du_t: np.ndarray, ft: np.ndarray) -> None:
        """Dissipation of the step: viscous, and friction (the tangential spring's work minus its energy
        change; a contact that opens loses its spring's energy too)."""
        dt, k_t = self.model.dt, self.model.k_t
        self.dissipated_viscous += float(np.sum(self.c_n * v_n * v_n * touching)) * dt
        ft_old = np.where(touching, self.ft, 0.0)
        work = -0.5 * (ft_old + ft) * du_t * touching
        lost = 0.5 * float(np.sum(np.where(touching, 0.0, self.ft) ** 2)) / k_t
        self.dissipated_friction += float(np.sum(work - 0.5 * (ft * ft - ft_old * ft_old) / k_t)) + lost

    @property
    def torque(self) -> np.ndarray:
        return self.force[:, 2]

    # -- observables -----------------------------------------------------------------------------------
    @property
    def area(self) -> float:
        h = self.h
        return float(abs(h[0, 0] * h[1, 1] - h[0, 1] * h[1, 0]))

    @property
    def w(self) -> np.ndarray:
        """(n, 2) fluctuating velocities (Gear's first derivative; corrected)."""
        return self.r[0, :, :2] / self.model.dt

    @property
    def omega(self) -> np.ndarray:
        return self.r[0, :, 2] / self.model.dt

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
        return float(np.mean(np.linalg.norm(self.force[:, :2], axis=1))) / mean_contact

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
