"""Microstructure of the live scene: porosity, coordination, fabric, contacts, the force-chain picture."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from yade_rev import micro, scene
from yade_rev._finder import omega
from yade_rev.files import atomic_write

#: A disc with fewer force-carrying contacts than this is a rattler.
RATTLER_CONTACTS = 2


@dataclass(frozen=True, eq=False)
class Contacts:
    """The force-carrying contacts of the live scene (m contacts), 2D.

    ``ids`` (m, 2) body ids; ``normal`` (m, 2) unit normal from disc 1 to disc 2; ``normal_force`` (m,)
    compressive positive (force on disc 2 along ``normal``); ``shear_force`` (m, 2) on disc 2;
    ``force`` (m, 2) total force on disc 2; ``branch`` (m, 2) centre 1 to centre 2 across the periodic
    boundary; ``overlap`` (m,) the penetration depth.
    """

    ids: np.ndarray
    normal: np.ndarray
    normal_force: np.ndarray
    shear_force: np.ndarray
    force: np.ndarray
    branch: np.ndarray
    overlap: np.ndarray

    def __len__(self) -> int:
        return len(self.ids)

    def stress(self, area: float) -> np.ndarray:
        """Love-Weber average -sum(f_i l_j) / S, tension positive (f on disc 2, l from 1 to 2)."""
        return -np.einsum("ci,cj->ij", self.force, self.branch) / area


def discs() -> tuple[np.ndarray, np.ndarray]:
    """Centres (n, 2) wrapped into the cell, radii (n,)."""
    O = omega()
    pos = np.array([[b.state.pos[0], b.state.pos[1]] for b in O.bodies])
    radii = np.array([b.shape.radius for b in O.bodies])
    h = hsize()
    s = np.linalg.solve(h, pos.T).T
    return (s - np.floor(s)) @ h.T, radii


def hsize() -> np.ndarray:
    return scene.from_matrix3(omega().cell.hSize)


def contacts() -> Contacts:
    O = omega()
    h3 = np.array([[O.cell.hSize[i, j] for j in range(3)] for i in range(3)])
    rows = []
    for i in O.interactions:
        if not i.isReal:
            continue
        fn = i.phys.normalForce
        fs = i.phys.shearForce
        n = i.geom.normal
        p1 = O.bodies[i.id1].state.pos
        p2 = O.bodies[i.id2].state.pos
        shift = h3 @ np.array([i.cellDist[0], i.cellDist[1], i.cellDist[2]], dtype=float)
        branch = np.array([p2[0] - p1[0], p2[1] - p1[1]]) + shift[:2]
        # penetrationDepth is not serialised (NaN after a restore): the overlap from the geometry
        overlap = i.geom.refR1 + i.geom.refR2 - float(np.linalg.norm(branch))
        rows.append((i.id1, i.id2, n[0], n[1], fn[0], fn[1], fs[0], fs[1], branch[0], branch[1], overlap))
    a = np.array(rows, dtype=float).reshape(-1, 11)
    normal = a[:, 2:4]
    fn_vec = a[:, 4:6]
    force = fn_vec + a[:, 6:8]
    return Contacts(
        ids=a[:, :2].astype(int),
        normal=normal,
        normal_force=np.einsum("ci,ci->c", fn_vec, normal),
        shear_force=a[:, 6:8],
        force=force,
        branch=a[:, 8:10],
        overlap=a[:, 10],
    )


def _loaded(c: Contacts) -> np.ndarray:
    return np.linalg.norm(c.force, axis=1) > 0


def porosity() -> float:
    _, r = discs()
    return 1.0 - float(np.sum(math.pi * r**2)) / scene.cell_area()


def void_ratio() -> float:
    phi = porosity()
    return phi / (1.0 - phi)


def contacts_per_disc(c: Contacts | None = None) -> np.ndarray:
    c = contacts() if c is None else c
    counts = np.zeros(len(omega().bodies), dtype=int)
    ids = c.ids[_loaded(c)]
    np.add.at(counts, ids.ravel(), 1)
    return counts


def coordination_number(*, exclude_rattlers: bool = False) -> float:
    """2 N_c / N over force-carrying contacts (over non-rattlers with ``exclude_rattlers``)."""
    c = contacts()
    counts = contacts_per_disc(c)
    if exclude_rattlers:
        keep = counts >= RATTLER_CONTACTS
        return float(np.sum(counts[keep]) / max(1, np.count_nonzero(keep)))
    return float(np.sum(counts)) / len(counts)


def rattler_fraction() -> float:
    counts = contacts_per_disc()
    return float(np.mean(counts < RATTLER_CONTACTS))


def fabric_tensor() -> np.ndarray:
    """Contact fabric: mean of n (x) n over force-carrying contacts (trace 1), (2, 2)."""
    c = contacts()
    n = c.normal[_loaded(c)]
    if len(n) == 0:
        return np.zeros((2, 2))
    return np.einsum("ci,cj->ij", n, n) / len(n)


def rotation_angles() -> np.ndarray:
    """(n,) each disc's orientation angle about z (rad, in [-pi, pi)), from its orientation quaternion.

    YADE keeps no accumulated angle: ``state.ori`` is the orientation (discs with blockedDOFs 'zXY' turn
    about z only), so a disc that turned by more than half a turn reads modulo a turn."""
    angles = []
    for b in omega().bodies:
        axis, angle = b.state.ori.toAxisAngle()
        angles.append(angle if axis[2] >= 0 else -angle)
    return micro.wrapped(np.array(angles, dtype=float))


def micro_measures(mu: float, reference_angles: np.ndarray | None) -> np.void:
    """The live scene's micro measures (a yade_rev.micro.MICRO_DTYPE record); the rotation is measured from
    ``reference_angles`` (n,) (rotation_angles() of the reference state), NaN without them."""
    c = contacts()
    rotation = np.nan
    if reference_angles is not None:
        rotation = float(np.mean(micro.wrapped(rotation_angles() - reference_angles)))
    return micro.measures(
        void_ratio=void_ratio(),
        n_discs=len(omega().bodies),
        normal=c.normal,
        force=c.force,
        normal_force=c.normal_force,
        shear_force=np.linalg.norm(c.shear_force, axis=1),
        mu=mu,
        rotation=rotation,
    )


def _frame_cell(ax, h: np.ndarray, periodic_images: bool) -> None:
    """The periodic cell of ``hsize`` h (2, 2) outlined in red, and the view around it (with its images'
    half a cell beyond it)."""
    from matplotlib.patches import Polygon

    corners = np.array([[0, 0], h[:, 0], h[:, 0] + h[:, 1], h[:, 1]])
    ax.add_patch(Polygon(corners, closed=True, fill=False, edgecolor="tab:red", linewidth=1.2))
    lo, hi = corners.min(axis=0), corners.max(axis=0)
    margin = 0.5 * (hi - lo) if periodic_images else 0.05 * (hi - lo)
    ax.set_xlim(lo[0] - margin[0], hi[0] + margin[0])
    ax.set_ylim(lo[1] - margin[1], hi[1] + margin[1])


def plot_force_chains(
    path: Path, *, periodic_images: bool = True, sigma0: float | None = None, heading: str | None = None
) -> Path:
    """PNG of the REV with force chains as lines of width proportional to the normal force (paper Fig. 1);
    ``heading`` is a first title line (e.g. which Gauss point, which step)."""
    # matplotlib here, not at the top: it is slow to import and only this figure needs it.
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection, PatchCollection
    from matplotlib.patches import Circle

    centres, radii = discs()
    c = contacts()
    h = hsize()
    fn = np.clip(c.normal_force, 0.0, None)
    fmax = float(fn.max()) if len(fn) and fn.max() > 0 else 1.0
    starts = centres[c.ids[:, 0]]
    shifts = [(0, 0)]
    if periodic_images:
        shifts = [(i, j) for i in (-1, 0, 1) for j in (-1, 0, 1)]
    fig, ax = plt.subplots(figsize=(7, 7), dpi=120)
    for i, j in shifts:
        off = h @ np.array([i, j], dtype=float)
        main = (i, j) == (0, 0)
        circles = [Circle((x, y), r) for (x, y), r in zip(centres + off, radii, strict=True)]
        ax.add_collection(
            PatchCollection(
                circles,
                facecolors="0.85" if main else "0.93",
                edgecolors="0.6" if main else "0.8",
                linewidths=0.3,
            )
        )
        segs = np.stack([starts + off, starts + off + c.branch], axis=1)
        ax.add_collection(
            LineCollection(segs, linewidths=0.3 + 4.0 * fn / fmax, colors="k" if main else "0.45", capstyle="round")
        )
    _frame_cell(ax, h, periodic_images)
    ax.set_aspect("equal")
    title = f"{len(radii)} discs, {len(c)} contacts; line width ~ normal force (max {fmax:.3g})"
    if sigma0:
        title += f"\nmax force / (sigma0 a) = {fmax / (sigma0 * 2 * radii.max()):.2f}"
    if heading:
        title = f"{heading}\n{title}"
    ax.set_title(title, fontsize=9)
    ax.set_xticks([])
    ax.set_yticks([])
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp, bbox_inches="tight")
    plt.close(fig)
    atomic_write(path, tmp.read_bytes())
    tmp.unlink()
    return path


def affine_stiffness(k_n: float, k_t: float, mu: float) -> np.ndarray:
    """Affine contact stiffness S (2, 2, 2, 2) of the live scene (Kruyt and Rothenburg 1998).

    For an affine increment of the velocity gradient L (every branch vector l moves by L l),
    dsigma_ij = S_ijkl L_kl + (sigma L^T)_ij - tr(L) sigma_ij with
    S_ijkl = (1/S) sum_c (k_n n_i n_k + k_t t_i t_k) l_j l_l, where sliding contacts
    (|f_t| >= mu f_n) carry no tangential stiffness. It is the upper bound of the REV's
    stiffness: no particle rearrangement, no new contacts. Units: stress (2D) per unit L.
    """
    c = contacts()
    n = c.normal
    tangential = np.linalg.norm(c.shear_force, axis=1)
    sticking = tangential < mu * np.maximum(c.normal_force, 0.0) * (1.0 - 1e-9)
    k_tangent = np.where(sticking, k_t, 0.0)
    eye = np.eye(2)
    nn = np.einsum("ci,ck->cik", n, n)
    spring = k_n * nn + k_tangent[:, None, None] * (eye - nn)
    h = hsize()
    area = abs(h[0, 0] * h[1, 1] - h[0, 1] * h[1, 0])
    return np.einsum("cik,cj,cl->ijkl", spring, c.branch, c.branch) / area
