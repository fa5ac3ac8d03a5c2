"""Shared builders for the fem tests (tolerances carry their reasons beside them)."""

from __future__ import annotations

import dataclasses

import numpy as np

from fem.mesh import Mesh, rectangle


def distorted_rectangle(element: str, nx: int = 3, ny: int = 3, amplitude: float = 0.2, seed: int = 0) -> Mesh:
    """A unit square whose interior nodes are moved randomly by amplitude * element size,
    with a "boundary" node set (all boundary nodes)."""
    mesh = rectangle(1.0, 1.0, nx, ny, element)
    boundary = np.unique(np.concatenate([mesh.node_sets[s] for s in ("left", "right", "bottom", "top")]))
    interior = np.setdiff1d(np.arange(mesh.n_nodes), boundary)
    rng = np.random.default_rng(seed)
    nodes = mesh.nodes.copy()
    nodes[interior] += amplitude / max(nx, ny) * (rng.random((interior.size, 2)) - 0.5)
    return dataclasses.replace(mesh, nodes=nodes, node_sets={**mesh.node_sets, "boundary": boundary})
