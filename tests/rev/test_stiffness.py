"""The affine contact stiffness against YADE's own getStressAndTangent (Kruyt and Rothenburg)."""

from __future__ import annotations

import numpy as np

import yade_rev
from yade_rev import omega

VOIGT_2D = {0: (0, 0), 1: (1, 1), 5: (0, 1)}  # YADE's Voigt order xx, yy, zz, yz, zx, xy


def test_symmetric_part_equals_yade_get_stress_and_tangent(rev100):
    rev100.restore(rev100.reference)
    spec = rev100.spec
    # YADE's formula keeps k_t on every contact: compare with sliding ignored (mu = inf).
    S = yade_rev.inspection.affine_stiffness(spec.k_n, spec.k_t, mu=np.inf)
    _, tangent = yade_rev.yade().utils.getStressAndTangent(symmetry=True)
    depth = omega().cell.hSize[2, 2]
    symmetric = 0.25 * (S + S.transpose(1, 0, 2, 3) + S.transpose(0, 1, 3, 2) + S.transpose(1, 0, 3, 2))
    scale = np.abs(S).max()
    # YADE 2023.02a fills the xy row of its Voigt matrix with the diagonal entry only (the xx and yy
    # rows carry the xy coupling): compare the rows it fills.
    pairs = [(I, K) for I in (0, 1) for K in VOIGT_2D] + [(5, 5)]
    for I, K in pairs:
        (i, j), (k, l) = VOIGT_2D[I], VOIGT_2D[K]
        assert abs(tangent[I, K] * depth - symmetric[i, j, k, l]) < 1e-12 * scale, (I, K)
    # k_t = k_n: n n + t t = I, so the normal-normal coupling vanishes (YADE-NOTES).
    assert abs(S[0, 0, 1, 1]) < 1e-12 * scale


def test_sliding_contacts_lose_their_tangential_stiffness(rev100, dF_shear):
    rev100.advance(rev100.reference, 20 * dF_shear, keep_state=False)
    contacts = rev100.contacts()
    spec = rev100.spec
    sliding = np.linalg.norm(contacts.shear_force, axis=1) >= spec.mu * contacts.normal_force * (1 - 1e-9)
    assert sliding.any(), "a large shear increment makes some contacts slide"
    full = yade_rev.inspection.affine_stiffness(spec.k_n, spec.k_t, mu=np.inf)
    assert np.abs(rev100.affine_stiffness()).sum() < np.abs(full).sum()
