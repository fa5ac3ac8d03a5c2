"""The project's foundation: one interpreter, YADE found from plain Python, one-way imports."""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("yade_rev", "fem", "coupling", "cases")
# Who may import whom (cases -> coupling -> {fem, yade_rev}); only yade_rev touches yade.
ALLOWED = {
    "fem": set(),
    "yade_rev": {"yade"},
    "coupling": {"fem", "yade_rev"},
    "cases": {"coupling", "fem", "yade_rev"},
}


def _imported_top_levels(package: str) -> dict[str, set[str]]:
    """Top-level names imported by each module of ``package`` (static, from the AST)."""
    found: dict[str, set[str]] = {}
    for path in sorted((ROOT / package).rglob("*.py")):
        names: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            if isinstance(node, ast.Import):
                names.update(alias.name.split(".")[0] for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split(".")[0])
        found[str(path.relative_to(ROOT))] = names
    return found


@pytest.mark.parametrize("package", PACKAGES)
def test_import_graph_points_one_way(package):
    forbidden = ({"yade", *PACKAGES} - {package}) - ALLOWED[package]
    offenders = {
        module: sorted(names & forbidden)
        for module, names in _imported_top_levels(package).items()
        if names & forbidden
    }
    assert not offenders, f"{package} may import only {sorted(ALLOWED[package])}, found {offenders}"


#: The packages in which no import circle may run: the library's and the benchmarks.
CIRCLE_PACKAGES = (*PACKAGES, "bench")
#: The most lines a library module may hold (one concept a module).
MAX_MODULE_LINES = 400


def _modules(package: str, root: Path) -> dict[str, Path]:
    """Every module of ``package`` (a folder of ``root``) by its dotted name (a package by its ``__init__.py``)."""
    found = {}
    for path in sorted((root / package).rglob("*.py")):
        parts = path.relative_to(root).with_suffix("").parts
        found[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return found


def _imported_modules(name: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """The modules of ``modules`` that ``name`` (at ``path``) imports anywhere in its body, at module level
    or inside a function, by an absolute or a relative import. ``from a import b`` is the module ``a.b``
    when there is one, else ``a``; the parents a module import loads implicitly are not edges."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    targets: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            targets.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                module = ".".join([*base, *([node.module] if node.module else [])])
            else:
                module = node.module or ""
            for alias in node.names:
                submodule = f"{module}.{alias.name}"
                targets.add(submodule if submodule in modules else module)
    return {target for target in targets if target in modules and target != name}


def import_circles(package: str, root: Path = ROOT) -> list[list[str]]:
    """Every import circle among the modules of ``package``: the files of each strongly connected part of
    its import graph that holds more than one module (Tarjan's algorithm), sorted."""
    modules = _modules(package, root)
    graph = {name: sorted(_imported_modules(name, path, modules)) for name, path in modules.items()}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    circles: list[list[str]] = []

    def visit(name: str) -> None:
        index[name] = low[name] = len(index)
        stack.append(name)
        for target in graph[name]:
            if target not in index:
                visit(target)
                low[name] = min(low[name], low[target])
            elif target in stack:
                low[name] = min(low[name], index[target])
        if low[name] == index[name]:
            part = []
            while not part or part[-1] != name:
                part.append(stack.pop())
            if len(part) > 1:
                circles.append(sorted(str(modules[m].relative_to(root)) for m in part))

    for name in graph:
        if name not in index:
            visit(name)
    return sorted(circles)


@pytest.mark.parametrize("package", CIRCLE_PACKAGES)
def test_no_import_circle_inside_a_package(package):
    circles = import_circles(package)
    assert not circles, f"{package}: import circles between " + "; ".join(" <-> ".join(c) for c in circles)


def test_the_circle_finder_finds_a_circle(tmp_path):
    """A circle through a relative import, a function-level import and a ``from package import module``."""
    package = tmp_path / "pkg"
    (package / "sub").mkdir(parents=True)
    (package / "__init__.py").write_text("")
    (package / "a.py").write_text("from pkg.sub import b\n")
    (package / "sub" / "__init__.py").write_text("")
    (package / "sub" / "b.py").write_text("def f():\n    from . import c\n")
    (package / "sub" / "c.py").write_text("import pkg.a\n")
    (package / "d.py").write_text("from pkg import a\n")
    assert import_circles("pkg", tmp_path) == [["pkg/a.py", "pkg/sub/b.py", "pkg/sub/c.py"]]


@pytest.mark.parametrize("package", PACKAGES)
def test_no_library_module_is_over_400_lines(package):
    long = {
        str(path.relative_to(ROOT)): n
        for path in sorted((ROOT / package).rglob("*.py"))
        if (n := len(path.read_text().splitlines())) > MAX_MODULE_LINES
    }
    assert not long, f"modules over {MAX_MODULE_LINES} lines (one concept a module): {long}"


#: The native DEM never imports YADE nor a yade_rev module that does: only these.
NATIVE_ALLOWED = {
    "yade_rev.native",
    "yade_rev.spec",
    "yade_rev.errors",
    "yade_rev.state",
    "yade_rev.signing",
    "yade_rev.files",
    "yade_rev.cache",
    "yade_rev.engine_base",
    "yade_rev.relaxation",
    "yade_rev.micro",
}


def test_native_dem_imports_no_yade():
    offenders = {}
    for path in sorted((ROOT / "yade_rev" / "native").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            names = []
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module] if node.level == 0 else []
            bad = [
                name
                for name in names
                if name.split(".")[0] == "yade"
                or (
                    name.split(".")[0] == "yade_rev"
                    and not any(name == a or name.startswith(a + ".") for a in NATIVE_ALLOWED)
                )
            ]
            if bad:
                offenders[str(path.relative_to(ROOT))] = bad
    assert not offenders, f"yade_rev.native may import only {sorted(NATIVE_ALLOWED)} of yade_rev, found {offenders}"
    probe = _run(
        "import sys, numpy as np, yade_rev.native.rev\n"
        "from yade_rev.native import ContactModel, NativeDem, Sample\n"
        "s = Sample(x=np.array([[0.0, 0.0], [1.9, 0.0]]), w=np.zeros((2, 2)), omega=np.zeros(2), theta=np.zeros(2),\n"
        "           radius=np.ones(2), mass=np.ones(2), inertia=np.ones(2), h=10 * np.eye(2))\n"
        "d = NativeDem(s, ContactModel(k_n=1.0, k_t=1.0, mu=0.5, damping_ratio=0.5, dt=0.01, skin=0.1))\n"
        "[d.step(np.zeros((2, 2))) for _ in range(10)]\n"
        "print('yade' in sys.modules)"
    )
    assert probe.returncode == 0, probe.stderr
    assert probe.stdout.strip().splitlines()[-1] == "False", "running the native DEM loaded YADE"


def _run(code: str, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)


def test_fem_loads_without_yade_or_coupling():
    probe = _run(
        "import sys, fem, fem.mesh, fem.solver, fem.materials\n"
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in {'yade', 'yade_rev', 'coupling', 'cases'})\n"
        "print(','.join(bad))"
    )
    assert probe.returncode == 0, probe.stderr
    assert probe.stdout.strip() == "", f"importing fem loaded {probe.stdout.strip()}"


def test_interpreter_is_debians():
    assert sys.executable.startswith("/usr/bin/python3"), (
        f"tests must run under Debian's /usr/bin/python3 (the one YADE is built for), got {sys.executable}"
    )


@pytest.mark.needs_yade
def test_all_packages_import_under_plain_python():
    probe = _run("import yade_rev, fem, coupling, cases; yade_rev.yade(); print('ok')")
    assert probe.returncode == 0 and probe.stdout.strip().endswith("ok"), probe.stderr


@pytest.mark.needs_yade
def test_missing_yade_names_the_fix(tmp_path):
    env = {**os.environ, "YADE_PY_PATH": str(tmp_path / "nowhere")}
    probe = _run("import yade_rev", env=env)
    assert probe.returncode != 0
    assert "YadeNotFoundError" in probe.stderr
    assert "make deps" in probe.stderr and str(tmp_path / "nowhere") in probe.stderr


@pytest.mark.needs_yade
def test_one_yade_thread_by_default():
    env = {k: v for k, v in os.environ.items() if k not in ("OMP_NUM_THREADS", "YADE_REV_THREADS")}
    probe = _run("import yade_rev; print(yade_rev.yade().Omega().numThreads)", env=env)
    assert probe.returncode == 0, probe.stderr
    assert probe.stdout.strip().splitlines()[-1] == "1"


@pytest.mark.needs_yade
def test_one_yade_thread_even_after_a_library_started_openmp():
    """matplotlib.pyplot starts the OpenMP runtime with one thread per core before YADE loads (the CLI
    imports it for its figures); YADE must still get one thread (the CLI's direct DEM ran on 2 before)."""
    env = {k: v for k, v in os.environ.items() if k not in ("OMP_NUM_THREADS", "YADE_REV_THREADS")}
    code = "import matplotlib.pyplot, yade_rev; print(yade_rev.yade().Omega().numThreads)"
    probe = _run(code, env=env)
    assert probe.returncode == 0, probe.stderr
    assert probe.stdout.strip().splitlines()[-1] == "1"


@pytest.mark.needs_yade
def test_one_blas_thread_once_yade_is_loaded():
    """numpy's OpenBLAS starts one thread per core unless told (measured: a 2 x 2 inverse took 3.8 ms on a
    busy 2-core machine against 2.4 us on one thread); loading YADE sets it to one, the companion without
    YADE shows the default it replaces."""
    env = {
        k: v for k, v in os.environ.items() if k not in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "YADE_REV_THREADS")
    }
    count = "import ctypes; print(ctypes.CDLL('libblas.so.3').openblas_get_num_threads())"
    probe = _run(f"import numpy, yade_rev; yade_rev.yade(); {count}", env=env)
    assert probe.returncode == 0, probe.stderr
    assert probe.stdout.strip().splitlines()[-1] == "1"
    companion = _run(f"import numpy; {count}", env=env)
    assert companion.returncode == 0, companion.stderr
    assert companion.stdout.strip().splitlines()[-1] == str(os.cpu_count())


@pytest.mark.needs_yade
def test_yade_launcher_imports_yade_rev():
    launcher = "/usr/bin/yade"
    if not os.path.exists(launcher):
        pytest.fail("the yade launcher is missing: run `make deps`")
    script = ROOT / ".pytest_cache" / "launcher_probe.py"
    script.parent.mkdir(exist_ok=True)
    script.write_text("import yade_rev, fem, coupling\nprint('launcher-ok', yade_rev.yade().Omega().numThreads)\n")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = subprocess.run(
        [launcher, "-n", "-x", str(script)], cwd=ROOT, env=env, capture_output=True, text=True, timeout=120
    )
    assert "launcher-ok 1" in out.stdout, out.stdout + out.stderr
