"""The run file, ``run.h5``: its schema, its one writer (:func:`write_run`) and its one reader (:func:`read_run`).

Everything a two-scale run produces goes to this one HDF5 file, rewritten atomically (a temporary
file in the same folder, then a rename) after every converged step and at the end. Format 2:

- attributes ``format`` (2), ``config`` (JSON, sorted keys), ``status`` ("running", "complete",
  "stopped": the solver could not converge a step, the steps before it stand, or "failed": an error),
  ``message`` (the reason of "stopped" or "failed");
- attribute ``provenance`` (JSON, optional): who made the run (code commit and version, the versions of
  YADE, NumPy and SciPy, the command line, host and start time; one entry more per resume);
- ``mesh/``: ``nodes`` (n_nodes, 2), ``elements`` (n_elements, n_per_element), attribute ``element_type``,
  and (optional) ``node_sets/<set>`` (n_set_nodes,) and ``edge_sets/<set>`` (n_edges, n_per_edge): the
  mesh whole, so that a run folder draws without its case's mesh file;
- ``history/``: one row per record; row 0 is the reference state (F = I, the initial stress), row k the
  k-th converged step: ``step``, ``load_factor``, ``iterations``, ``residual``, ``energy`` (NaN in row 0),
  ``wall_time``, ``rev_runs``, ``saved_runs``, ``dem_steps``, ``yade_time``, ``switch_time``, ``cuts``,
  ``settled`` (REV states that ran on at rest, coupling.DemSettings' settle_drift; NaN in files before it),
  ``noise_floor`` (accepted at its best iterate, see fem.NewtonSettings.acceptable_residual),
  ``residual_floor`` (the floor the REVs' measured stress noise makes, fem.acceptance; NaN in files before
  it), ``floor_converged`` (converged at that floor, fem.NewtonSettings.floor_multiple),
  ``stabilising``, ``stabilising_work``, ``work`` (a stabilised step's relative stabilising force and its work,
  0 for the others, and every step's work f_int . du: fem.StepRecord, fem.NewtonSettings.stabilisation; NaN
  in files before them),
  ``mean_cauchy`` (n, 2, 2) (row 0: the initial stress), ``worker_runs`` (n, n_workers; a run resumed with
  more workers has zeros in the columns its earlier rows lacked), and
  ``boundary_forces/<set>`` (n, 2), one row per record like every column (NaN in row 0: the reference
  state has no solve; older files hold n - 1 rows from row 1, the reader puts the NaN row back);
- ``fields/``: ``u`` (n, n_nodes, 2), ``F``, ``P``, ``cauchy`` (n, n_gp, 2, 2), ``void_ratio`` (n, n_gp), and
  the other micro measures of each committed REV state (yade_rev.micro, docs/user-guide/outputs.md):
  ``coordination``, ``fabric_anisotropy``, ``fabric_direction``, ``rotation``, ``sliding_fraction`` (n, n_gp),
  ``fabric`` (n, n_gp, 2, 2) (absent in files before them; row 0, the reference, is NaN);
- ``checkpoint/`` (optional): the last checkpoint: attribute ``step``, ``solver/`` (fem's SolverState as
  arrays), ``committed_F`` (n_gp, 2, 2), ``gauss_points`` (n_gp,) and ``keys`` (n_gp,) (each point's
  committed REV state key), ``states/<key>`` (each distinct committed state's bytes), ``material/`` (the
  material's step-to-step memory, e.g. a held tangent; absent in older files). A run resumed from it
  continues bitwise-identically.

Format 1 (before 2026-12-16) is the same layout with NaN in row 0 of ``history/mean_cauchy``; the reader
fills that row from ``fields/cauchy`` row 0 (the initial stress at every Gauss point), so every RunData
it returns has the format-2 meaning.
"""

from __future__ import annotations

import io
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from coupling.errors import RunFileError
from yade_rev import micro

FORMAT = 2
READABLE_FORMATS = (1, 2)
STATUSES = ("running", "complete", "stopped", "interrupted", "failed")
MICRO_FIELDS = tuple(micro.FIELDS)
FIELDS = ("u", "F", "P", "cauchy", *MICRO_FIELDS)


@dataclass
class Checkpoint:
    """Everything needed to continue a run: fem's solver state and the committed REV states.

    solver: fem.solver.SolverState.to_arrays(); keys: Gauss point -> committed state key; states: key ->
    the state's bytes; committed_F: (n_gp, 2, 2) the F each point's committed state was reached at;
    material: what the material carries from step to step besides its states (DemMaterial.tangent_memory:
    a held tangent and what its next update starts from), as named arrays; empty for older files.
    """

    step: int
    solver: dict[str, np.ndarray]
    keys: dict[int, str]
    states: dict[str, bytes]
    committed_F: np.ndarray
    material: dict[str, np.ndarray] = field(default_factory=dict)


@dataclass
class RunData:
    """The content of one run file (schema in the module docstring), in memory.

    Rows are kept as lists (one entry per record) so a running run appends in O(1); the accessors
    (:meth:`column`, :meth:`forces`, :meth:`field` and ``u``, ``F``, ``P``, ``cauchy``, ``void_ratio``)
    return them stacked, record axis first, or None when the file has no such entry.
    """

    config: dict
    nodes: np.ndarray
    elements: np.ndarray
    element_type: str
    status: str = "running"
    message: str = ""
    history: dict[str, list[np.ndarray]] = field(default_factory=dict)
    boundary_forces: dict[str, list[np.ndarray]] = field(default_factory=dict)
    fields: dict[str, list[np.ndarray]] = field(default_factory=dict)
    checkpoint: Checkpoint | None = None
    node_sets: dict[str, np.ndarray] = field(default_factory=dict)
    edge_sets: dict[str, np.ndarray] = field(default_factory=dict)
    provenance: dict = field(default_factory=dict)

    @property
    def n_records(self) -> int:
        """Records held: the reference state plus the converged steps."""
        return len(self.history.get("step", []))

    def append(self, row: dict, forces: dict[str, np.ndarray], fields: dict[str, np.ndarray]) -> None:
        """Add one record: history ``row`` (name -> scalar or array), boundary ``forces`` (set -> (2,)),
        Gauss-point and nodal ``fields`` (name -> array, see the module docstring). A column or field the run's
        earlier records lack (a run resumed from an older file) gets NaN (False) in them."""
        before = self.n_records
        for name, value in forces.items():
            rows = self.boundary_forces.setdefault(name, [])
            rows.extend([np.full(2, np.nan)] * (before - len(rows)))  # records without a solve: NaN
            rows.append(np.asarray(value, dtype=float))
        for name, value in row.items():
            value = np.asarray(value)
            if name not in self.history and before:
                self.history[name] = [
                    np.zeros_like(value) if value.dtype == bool else np.full_like(value, np.nan, float)
                ] * before
            self.history.setdefault(name, []).append(value)
        for name, value in fields.items():
            value = np.asarray(value, dtype=float)
            if name not in self.fields and before:  # a micro field an older file lacks: NaN in its records
                self.fields[name] = [np.full_like(value, np.nan)] * before
            self.fields.setdefault(name, []).append(value)

    def truncate(self, n_records: int) -> None:
        """Keep the first ``n_records`` records (resuming drops what came after the checkpoint)."""
        for table in (self.history, self.fields, self.boundary_forces):
            for name in table:
                del table[name][max(n_records, 0) :]

    def column(self, name: str) -> np.ndarray | None:
        """History column ``name`` (n_records, ...) or None."""
        return _stacked(self.history.get(name))

    def forces(self, name: str) -> np.ndarray | None:
        """Boundary force of node set ``name`` (n_records, 2), NaN in the reference record, or None."""
        return _stacked(self.boundary_forces.get(name))

    def field(self, name: str) -> np.ndarray | None:
        """Field ``name`` (n_records, ...) or None."""
        return _stacked(self.fields.get(name))

    @property
    def u(self) -> np.ndarray | None:
        """(n_records, n_nodes, 2) nodal displacements."""
        return self.field("u")

    @property
    def F(self) -> np.ndarray | None:
        """(n_records, n_gp, 2, 2) deformation gradients."""
        return self.field("F")

    @property
    def P(self) -> np.ndarray | None:
        """(n_records, n_gp, 2, 2) first Piola-Kirchhoff stresses."""
        return self.field("P")

    @property
    def cauchy(self) -> np.ndarray | None:
        """(n_records, n_gp, 2, 2) Cauchy stresses."""
        return self.field("cauchy")

    @property
    def void_ratio(self) -> np.ndarray | None:
        """(n_records, n_gp) REV void ratios."""
        return self.field("void_ratio")

    def micro_fields(self) -> dict[str, np.ndarray]:
        """The micro fields the file holds (MICRO_FIELDS), name -> (n_records, n_gp) or (n_records, n_gp, 2, 2);
        a field an older file lacks is left out."""
        stacked = {name: self.field(name) for name in MICRO_FIELDS}
        return {name: values for name, values in stacked.items() if values is not None}


def material_fields(material) -> dict[str, np.ndarray]:
    """The micro fields (MICRO_FIELDS) of a material's committed states, for a record: its ``micro`` records
    (yade_rev.micro) when it has them, else its ``void_ratio`` (n_gp,) alone, else none (a material without
    a microstructure)."""
    records = getattr(material, "micro", None)
    if records is not None:
        return micro.fields(records)
    void_ratio = getattr(material, "void_ratio", None)
    return {} if void_ratio is None else {"void_ratio": void_ratio}


def _stacked(values: list | None) -> np.ndarray | None:
    return None if values is None else np.stack(values) if values else None


def _stack_rows(values: list) -> np.ndarray:
    """The rows of a history column stacked; 1-D rows of different lengths (``worker_runs`` of a run resumed
    with another number of workers) padded with zeros to the longest."""
    shapes = {np.shape(v) for v in values}
    if len(shapes) > 1 and all(len(shape) == 1 for shape in shapes):
        width = max(shape[0] for shape in shapes)
        values = [np.pad(np.asarray(v), (0, width - len(v))) for v in values]
    return np.stack(values)


def write_run(path: Path, data: RunData) -> None:
    """Write ``data`` (with its status, message and checkpoint) to ``path`` atomically.

    The file is made in memory and then written with plain file I/O: a write that fails (a full disk)
    raises one RunFileError naming ``path`` and leaves HDF5 sound (its own I/O errors corrupt the library's
    state, and the next file it opens crashes the process)."""
    if data.status not in STATUSES:
        raise RunFileError(f"status {data.status!r}: expected one of {STATUSES}")
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    image = io.BytesIO()
    with h5py.File(image, "w") as h5:
        _write_content(h5, data)
    try:
        with open(tmp, "wb") as handle:
            handle.write(image.getbuffer())
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except OSError as error:  # a full disk, a folder gone: one line naming the file, not a traceback
        tmp.unlink(missing_ok=True)
        reason = error.strerror or " ".join(str(error).split()) or type(error).__name__
        raise RunFileError(f"{path}: cannot write the run file ({reason})") from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _write_content(h5, data: RunData) -> None:
    """Everything of ``data`` into the open HDF5 file ``h5`` (the schema in the module docstring)."""
    h5.attrs["format"] = FORMAT
    h5.attrs["config"] = json.dumps(data.config, sort_keys=True)
    h5.attrs["status"] = data.status
    h5.attrs["message"] = data.message
    if data.provenance:
        h5.attrs["provenance"] = json.dumps(data.provenance, sort_keys=True)
    _write_mesh(h5.create_group("mesh"), data)
    history = h5.create_group("history")
    for name, values in data.history.items():
        history[name] = _stack_rows(values)
    forces = history.create_group("boundary_forces")
    for name, values in data.boundary_forces.items():
        forces[name] = np.stack(values)
    fields = h5.create_group("fields")
    for name, values in data.fields.items():
        fields.create_dataset(name, data=np.stack(values), compression="gzip", compression_opts=1)
    if data.checkpoint is not None:
        _write_checkpoint(h5.create_group("checkpoint"), data.checkpoint)


def _write_mesh(group, data: RunData) -> None:
    group["nodes"], group["elements"] = data.nodes, data.elements
    group.attrs["element_type"] = data.element_type
    for kind, sets in (("node_sets", data.node_sets), ("edge_sets", data.edge_sets)):
        if sets:
            named = group.create_group(kind)
            for name, members in sets.items():
                named[name] = np.asarray(members)


def _write_checkpoint(group, checkpoint: Checkpoint) -> None:
    group.attrs["step"] = checkpoint.step
    solver = group.create_group("solver")
    for name, value in checkpoint.solver.items():
        solver[name] = np.asarray(value)
    group["committed_F"] = checkpoint.committed_F
    points = np.array(sorted(checkpoint.keys), dtype=np.int64)
    group["gauss_points"] = points
    group["keys"] = np.array([checkpoint.keys[g] for g in points], dtype="S32")
    states = group.create_group("states")
    for key, blob in checkpoint.states.items():
        states[key] = np.frombuffer(blob, dtype=np.uint8)
    material = group.create_group("material")
    for name, value in checkpoint.material.items():
        material[name] = np.asarray(value)


def read_run(path: Path, *, checkpoint: bool = True) -> RunData:
    """Read ``run.h5`` (format 1 or 2) into a RunData; ``checkpoint=False`` skips the REV states
    (reports and figures need none). Raises RunFileError for a missing, unreadable or foreign file."""
    path = Path(path)
    if not path.is_file():
        raise RunFileError(f"{path}: no run file")
    try:
        with h5py.File(path, "r") as h5:
            version = h5.attrs.get("format")
            if version not in READABLE_FORMATS:
                raise RunFileError(f"{path}: run file format {version!r}, expected one of {READABLE_FORMATS}")
            data = RunData(
                config=json.loads(_text(h5.attrs["config"])),
                nodes=h5["mesh/nodes"][()],
                elements=h5["mesh/elements"][()],
                element_type=_text(h5["mesh"].attrs["element_type"]),
                status=_text(h5.attrs["status"]),
                message=_text(h5.attrs.get("message", "")),
            )
            for name, values in h5["history"].items():
                if isinstance(values, h5py.Dataset):
                    data.history[name] = list(values[()])
            for name, values in h5["history/boundary_forces"].items():
                rows = list(values[()])
                # Files before one row per record: their forces start at record 1.
                data.boundary_forces[name] = [np.full(2, np.nan)] * (data.n_records - len(rows)) + rows
            for kind in ("node_sets", "edge_sets"):
                for name, members in h5["mesh"].get(kind, {}).items():
                    getattr(data, kind)[name] = members[()]
            data.provenance = json.loads(_text(h5.attrs.get("provenance", "{}")))
            for name, values in h5["fields"].items():
                data.fields[name] = list(values[()])
            if checkpoint and "checkpoint" in h5:
                data.checkpoint = _read_checkpoint(h5["checkpoint"])
    except (OSError, KeyError, ValueError) as error:
        raise RunFileError(f"{path}: unreadable run file ({error})") from error
    if version == 1:
        _reference_stress_from_fields(data)
    return data


def _text(value) -> str:
    return value.decode() if isinstance(value, bytes) else str(value)


def _read_checkpoint(group) -> Checkpoint:
    keys = [k.decode() for k in group["keys"][()]]
    return Checkpoint(
        step=int(group.attrs["step"]),
        solver={name: value[()] for name, value in group["solver"].items()},
        keys=dict(zip((int(g) for g in group["gauss_points"][()]), keys, strict=True)),
        states={key: value[()].tobytes() for key, value in group["states"].items()},
        committed_F=group["committed_F"][()],
        material={name: value[()] for name, value in group["material"].items()} if "material" in group else {},
    )


def _reference_stress_from_fields(data: RunData) -> None:
    """Format 1 wrote NaN in row 0 of mean_cauchy; its fields row 0 holds the initial stress at every point."""
    rows, cauchy = data.history.get("mean_cauchy"), data.fields.get("cauchy")
    if rows and cauchy and not np.all(np.isfinite(rows[0])):
        rows[0] = np.array(cauchy[0][0], dtype=float)
