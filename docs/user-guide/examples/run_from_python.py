"""Run a case from Python: check it elastically in a second, run the FEM x DEM with a progress line of
your own, read the run folder back.

    python3 docs/user-guide/examples/run_from_python.py [OUT_FOLDER]     # installed (pip install -e .)
    PYTHONPATH=. python3 docs/user-guide/examples/run_from_python.py     # from the checkout

A tiny run (one Q8 element, 64-disc REVs, 2 load steps, no direct DEM): a minute on 2 cores the first
time (the REV is prepared and cached), seconds after.
"""

import sys
from pathlib import Path

from cases import api

out = Path(sys.argv[1] if len(sys.argv) > 1 else "runs/from-python")

# A shipped case, made tiny with overrides (any key of a case file: docs/reference/settings.md).
tiny = ["mesh.nx=1", "mesh.ny=1", "rev.n_discs=64", "loading.n_steps=2", "loading.axial_strain=0.002"]
case = api.with_workers(api.load_case("oedometer", overrides=tiny), 1)

# 1. The elastic check: the same mesh, boundary conditions and loads with fem's elastic law (no YADE).
check = api.load_case("oedometer", overrides=[*tiny, 'material.kind="elastic"'])
checked = api.run(check, out / "elastic", force=True, plots=False)
print(f"elastic check: {checked.status}, {checked.run.n_records - 1} steps")


# 2. The FEM x DEM run, with a callback after every converged step.
def progress(p):
    print(f"step {p.step}: load factor {p.load_factor:.2f}, {p.iterations} Newton iterations, {p.elapsed:.1f} s")


folder = api.run(case, out / "dem", progress=progress, with_direct=False, force=True)

# 3. The folder read back: status, curves, history columns and where the run came from.
folder = api.read_folder(out / "dem")
fem = folder.curves()["fem"]
history = folder.history()
print(f"status {folder.status}; sigma_yy / sigma0 at the end: {fem.syy[-1] / case.sigma0:.4f}")
print(f"REV runs per record: {history['rev_runs'].tolist()}; top force y: {history['force_top_y'].tolist()}")
print(f"made by commit {folder.provenance['commit']} with YADE {folder.provenance['yade']}")
