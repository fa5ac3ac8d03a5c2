"""Moving one REV between YADE and the native DEM as plain arrays (``yade_rev.native.Sample``).

:func:`sample_from_scene` reads YADE's live scene (discs, cell, velocities relative to the affine
field, and each contact's tangential force as its history); :func:`scene_from_sample` builds the live
scene from a native sample (discs, cell and contacts with their forces) so that YADE's own readers and
the force-chain picture (:mod:`yade_rev.inspection`) work on a native state, and YADE can go on from it.
This module is YADE's side of the bridge: the native package itself never imports YADE.
"""

from __future__ import annotations

import numpy as np

from yade_rev import scene
from yade_rev._finder import omega, yade
from yade_rev.errors import StateError
from yade_rev.native.sample import Sample
from yade_rev.spec import RevSpec


def sample_from_scene() -> Sample:
    """The live YADE scene as a native :class:`Sample` (contacts in canonical order i < j)."""
    O = omega()
    h = scene.from_matrix3(O.cell.hSize)
    L_prev = scene.from_matrix3(O.cell.prevVelGrad)
    rows = [
        (
            b.state.pos[0],
            b.state.pos[1],
            b.state.vel[0],
            b.state.vel[1],
            b.state.angVel[2],
            _angle(b.state.ori),
            b.shape.radius,
            b.state.mass,
            b.state.inertia[2],
        )
        for b in O.bodies
    ]
    a = np.array(rows, dtype=float)
    x = a[:, 0:2]
    # YADE's velocities include the affine field of the velocity gradient in effect (bodyFluctuationVel).
    w = a[:, 2:4] - x @ L_prev.T
    contacts = []
    for inter in O.interactions:
        if not inter.isReal:
            continue
        n = inter.geom.normal
        fs = inter.phys.shearForce
        ft = -n[1] * fs[0] + n[0] * fs[1]  # along t = (-n_y, n_x), the force on body 2
        contacts.append((inter.id1, inter.id2, inter.cellDist[0], inter.cellDist[1], ft))
    c = np.array(contacts, dtype=float).reshape(-1, 5)
    i, j, k = c[:, 0].astype(np.int64), c[:, 1].astype(np.int64), c[:, 2:4].astype(np.int64)
    swap = i > j  # (j, i, -k) is the same contact; f_t along the reversed t is the same number
    i, j, k = np.where(swap, j, i), np.where(swap, i, j), np.where(swap[:, None], -k, k)
    order = np.lexsort((k[:, 1], k[:, 0], j, i))
    return Sample(
        x=x,
        w=w,
        omega=a[:, 4],
        theta=a[:, 5],
        radius=a[:, 6],
        mass=a[:, 7],
        inertia=a[:, 8],
        h=h,
        F=scene.deformation_gradient(),
        i=i[order],
        j=j[order],
        k=k[order],
        ft=c[order, 4],
        time=float(O.time),
        iteration=int(O.iter),
    )


def _angle(q) -> float:
    """The rotation angle about z of a YADE quaternion (discs rotate about z only)."""
    axis, angle = q.toAxisAngle()
    return float(angle * (1.0 if axis[2] >= 0 else -1.0))


def scene_from_sample(spec: RevSpec, sample: Sample) -> None:
    """Make the live scene the REV of ``sample``: discs, cell, velocities and contacts with their forces.

    The contacts are created by one step at ``dt = 0`` (nothing moves; the collider and the contact
    law set the geometry and the normal forces), then each gets the sample's tangential force.
    """
    y = yade()
    scene.reset()
    O = omega()
    O.periodic = True
    h3 = np.diag([1.0, 1.0, spec.cell_depth])
    h3[:2, :2] = sample.h
    O.cell.hSize = y.Matrix3(*h3.ravel().tolist())
    O.cell.trsf = scene.to_matrix3(sample.F)
    mat = scene.make_material(spec, float(sample.radius[0]), spec.mu)
    O.materials.append(mat)
    z = 0.5 * spec.cell_depth
    for p, w, om, r, m, inertia in zip(
        sample.x, sample.w, sample.omega, sample.radius, sample.mass, sample.inertia, strict=True
    ):
        b = y.utils.sphere(y.Vector3(float(p[0]), float(p[1]), z), float(r), material=mat)
        b.state.blockedDOFs = "zXY"
        b.state.mass = float(m)
        b.state.inertia = y.Vector3(float(inertia), float(inertia), float(inertia))
        b.state.vel = y.Vector3(float(w[0]), float(w[1]), 0.0)
        b.state.angVel = y.Vector3(0.0, 0.0, float(om))
        O.bodies.append(b)
    O.engines = scene.engines_for(spec)
    O.dt = 0.0
    O.step()
    O.dt = spec.timestep
    history = {
        (int(a), int(b), int(k0), int(k1)): float(f)
        for a, b, (k0, k1), f in zip(sample.i, sample.j, sample.k, sample.ft, strict=True)
    }
    for inter in O.interactions:
        if not inter.isReal:
            continue
        key = (inter.id1, inter.id2, inter.cellDist[0], inter.cellDist[1])
        if inter.id1 > inter.id2:  # the same contact seen from the other disc, the same f_t
            key = (inter.id2, inter.id1, -inter.cellDist[0], -inter.cellDist[1])
        ft = history.pop(key, 0.0)
        n = inter.geom.normal
        inter.phys.shearForce = y.Vector3(-n[1] * ft, n[0] * ft, 0.0)
    missing = [k for k, f in history.items() if f != 0.0]
    if missing:
        raise StateError(f"{len(missing)} contacts of the sample do not touch in YADE's scene, e.g. {missing[0]}")
