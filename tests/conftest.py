"""Shared fixtures, and the markers that select tests.

Markers (registered in pyproject.toml):

- ``needs_yade``: the test runs YADE (a REV, a pool of REV workers, ``cases run``, yade-batch).
- ``mpi``: the test runs ``mpiexec``.
- ``slow``: a long check (paper-size REVs, many steps), left out of ``make test``.

Which tests need YADE is decided here, not by each test remembering a marker: every test is marked
``needs_yade`` but those of :data:`YADE_FREE` (tests/fem, whose package never imports YADE, and the listed
modules of case files, settings and structure), and a test of a YADE-free module that does run YADE carries
``@pytest.mark.needs_yade`` itself. A new test module thus counts as needing YADE until it is listed. A
selection that holds no ``needs_yade`` test refuses YADE: importing it, in this process or in any child
(through ``YADE_PY_PATH``), or starting ``yade``/``yade-batch`` fails the test that tried, naming the marker;
likewise a selection without an ``mpi`` test refuses ``mpiexec``. So ``-m "not needs_yade"`` cannot run a
YADE test unmarked: it fails instead (tests/test_markers.py shows it on tests/markers_probe.py).

    pytest -m "not needs_yade" tests     # the fem, case-file and structure tests: seconds, YADE never loaded
    pytest -m "not slow" tests           # make test
    pytest -m "needs_yade and not slow" tests
    pytest -m mpi tests                  # the tests that run mpiexec;  -m "not mpi" without them
"""

from __future__ import annotations

import importlib.abc
import os
import shutil
import sys
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# One YADE thread per process whatever the caller's environment says (determinism, speed).
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")

#: Test folders and modules (relative to tests/) that run no YADE; every other test is marked needs_yade.
YADE_FREE = (
    "fem/",
    "rev/test_spec.py",
    "native/test_native_dem.py",
    "coupling/test_identity.py",
    "coupling/test_recorder.py",
    "coupling/test_tangent.py",
    "cases/test_cases_bad_inputs.py",
    "cases/test_cases_bc_wiring_neohookean.py",
    "cases/test_cases_case_files.py",
    "cases/test_cases_cli.py",
    "cases/test_cases_config_structure.py",
    "cases/test_cases_field_maps.py",
    "cases/test_cases_honest_folders.py",
    "cases/test_cases_install.py",
    "cases/test_cases_python_api.py",
    "cases/test_cases_footing.py",
    "cases/test_cases_meshes.py",
    "cases/test_cases_references.py",
    "cases/test_cases_reference.py",
    "cases/test_cases_resolved_settings.py",
    "cases/test_cases_run_folder.py",
    "cases/test_cases_stabilised.py",
    "cases/test_cases_structure.py",
    "test_docs.py",
    "test_foundation.py",
    "test_markers.py",
    "markers_probe.py",
)
#: What a refused program or import writes, so that the test that tried fails even if it caught the error.
REFUSED_ENV = "FEMXDEM_TEST_REFUSED"


def _yade_free(item: pytest.Item) -> bool:
    where = Path(str(item.path)).resolve().relative_to(Path(__file__).resolve().parent).as_posix()
    return any(where == free or (free.endswith("/") and where.startswith(free)) for free in YADE_FREE)


@pytest.hookimpl(tryfirst=True)  # before -m deselects by marker
def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        if not _yade_free(item) and item.get_closest_marker("needs_yade") is None:
            item.add_marker(pytest.mark.needs_yade)


class _RefuseYade(importlib.abc.MetaPathFinder):
    """Refuses ``import yade`` in this process (a selection without needs_yade tests)."""

    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] == "yade":
            _log_refusal(f"import {name}")
            raise ImportError(_refusal("imported YADE", "needs_yade"))
        return None


def _refusal(what: str, marker: str) -> str:
    return f"a test of a selection without {marker} tests {what}: mark it @pytest.mark.{marker}"


def _log_refusal(what: str) -> None:
    with open(os.environ[REFUSED_ENV], "a", encoding="utf-8") as log:
        log.write(what + "\n")


_REFUSING_IMPORT = """import os
with open(os.environ[{env!r}], "a", encoding="utf-8") as log:
    log.write("import yade in a child process\\n")
raise ImportError({message!r})
"""
_REFUSING_PROGRAM = """#!/bin/sh
echo "$(basename "$0") $*" >> "${env}"
echo {message!r} >&2
exit 1
"""


def _refuse_programs(folder: Path, names: tuple[str, ...], marker: str, what: str) -> None:
    for name in names:
        program = folder / "bin" / name
        program.parent.mkdir(exist_ok=True)
        program.write_text(_REFUSING_PROGRAM.format(env=REFUSED_ENV, message=_refusal(what, marker)))
        program.chmod(0o755)


def pytest_collection_finish(session: pytest.Session) -> None:
    """Refuse YADE (and mpiexec) to a selection that holds no test marked for it."""
    items = session.items
    refuse_yade = not any(item.get_closest_marker("needs_yade") for item in items)
    refuse_mpi = not any(item.get_closest_marker("mpi") for item in items)
    if not items or not (refuse_yade or refuse_mpi):
        return
    if refuse_yade and "yade" in sys.modules:
        raise pytest.UsageError("collecting the tests imported YADE: a test module imports it at import time")
    folder = Path(tempfile.mkdtemp(prefix="femxdem-refused-"))
    session.config.add_cleanup(lambda: shutil.rmtree(folder, ignore_errors=True))
    os.environ[REFUSED_ENV] = str(folder / "refused.log")
    if refuse_yade:
        sys.meta_path.insert(0, _RefuseYade())
        (folder / "yade").mkdir()
        message = _refusal("imported YADE (in a child process)", "needs_yade")
        (folder / "yade" / "__init__.py").write_text(_REFUSING_IMPORT.format(env=REFUSED_ENV, message=message))
        os.environ["YADE_PY_PATH"] = str(folder)  # yade_rev's finder in every child finds this one
        _refuse_programs(folder, ("yade", "yade-batch"), "needs_yade", "started YADE")
    if refuse_mpi:
        _refuse_programs(folder, ("mpiexec", "mpirun"), "mpi", "ran mpiexec")
    if (folder / "bin").is_dir():
        os.environ["PATH"] = f"{folder / 'bin'}{os.pathsep}{os.environ['PATH']}"


_LOG_SEEN = pytest.StashKey[int]()


def _refusals() -> str:
    log = os.environ.get(REFUSED_ENV)
    return Path(log).read_text(encoding="utf-8") if log and Path(log).exists() else ""


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item: pytest.Item) -> None:
    item.stash[_LOG_SEEN] = len(_refusals())


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo):
    """A test that tried what its selection refuses fails, even when it caught the error."""
    outcome = yield
    report, text = outcome.get_result(), _refusals()
    seen = item.stash.get(_LOG_SEEN, len(text))
    if len(text) > seen:
        tried = ", ".join(sorted(set(text[seen:].splitlines())))
        marker = "mpi" if "mpi" in tried else "needs_yade"
        report.outcome = "failed"
        report.longrepr = (
            f"tried {tried}, which a selection without {marker} tests refuses: mark it @pytest.mark.{marker}"
        )
        item.stash[_LOG_SEEN] = len(text)


@pytest.fixture(scope="session")
def root() -> Path:
    """The project's root folder."""
    return ROOT


@pytest.fixture(scope="session")
def cache_dir(tmp_path_factory) -> Path:
    """A per-session cache folder for prepared REVs (kept apart from the user's cache)."""
    return tmp_path_factory.mktemp("rev-cache")
