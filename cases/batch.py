"""yade-batch: run a table of cases (``cases/paper.table``), keeping every port on loopback.

The table is yade's own format (``yade.utils.TableParamReader``): the first line names the
columns, each further line is one run. Columns: ``description`` (the run folder's name),
``case`` (a case name or file), ``preset`` (a preset name or ``'none'``), ``direct_only``
(True: only the direct-DEM reference) and any dotted case override (``rev.n_discs``,
``loading.n_steps``, ...). Values are Python literals, as yade reads them: strings in quotes.

:func:`run_batch` starts ``yade-batch TABLE cases/batch_job.py`` with this package's
``loopback/`` folder first on PYTHONPATH: its sitecustomize rebinds the wildcard addresses that
yade-batch (HTTP summary, 9080+) and each job (Python prompt 9000+, XML-RPC 21000+) bind to
127.0.0.1. yade's reader drops every line's last character (it takes it for the newline): a table
whose last line has no newline would run other values than the ones written, so yade-batch is given
:func:`table_text` (the table with a final newline), written to ``OUT/batch.table``, and
:func:`check_table` validates that text read exactly as yade reads it. Each job runs :func:`job_main`
under the ``yade`` launcher: it reads its line with ``readParamsFromTable`` (through yade_rev), turns
``yade.params.table`` into a typed :class:`BatchLine` at once, runs the case into ``OUT/<description>``,
then ``waitIfBatch``.
"""

from __future__ import annotations

import ast
import io
import logging
import os
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yade_rev
from cases.config import load_case
from cases.errors import CaseError

logger = logging.getLogger(__name__)
ROOT = Path(__file__).resolve().parents[1]
LOOPBACK_DIR = Path(__file__).resolve().parent / "loopback"
JOB_SCRIPT = Path(__file__).resolve().parent / "batch_job.py"
ENV_OUT = "CASES_BATCH_OUT"
#: The copy of the table that yade-batch runs (in the batch folder): what was validated, byte for byte.
RAN_TABLE = "batch.table"
RESERVED = ("description", "case", "preset", "direct_only")


@dataclass(frozen=True)
class BatchLine:
    """One table line, typed: the case, its preset and its overrides."""

    description: str
    case: str
    preset: str | None
    direct_only: bool
    overrides: tuple[tuple[str, Any], ...]

    @classmethod
    def from_params(cls, params: dict, description: str) -> BatchLine:
        case = params.get("case")
        if not isinstance(case, str):
            raise CaseError(f"batch column case = {case!r}: expected a quoted case name, e.g. 'oedometer'")
        preset = params.get("preset", "none")
        if not isinstance(preset, str):
            raise CaseError(f"batch column preset = {preset!r}: expected a quoted preset name or 'none'")
        direct_only = params.get("direct_only", False)
        if not isinstance(direct_only, bool):
            raise CaseError(f"batch column direct_only = {direct_only!r}: expected True or False")
        overrides = tuple(sorted((k, v) for k, v in params.items() if k not in RESERVED and not k.startswith("_")))
        return cls(description, case, None if preset == "none" else preset, direct_only, overrides)


def loopback_env(env: dict | None = None) -> dict:
    """The environment for yade-batch: loopback sitecustomize first, the project next, one thread."""
    env = dict(os.environ if env is None else env)
    parts = [str(LOOPBACK_DIR), str(ROOT)] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p]
    env["PYTHONPATH"] = os.pathsep.join(parts)
    env.setdefault("OMP_NUM_THREADS", "1")
    env.setdefault("MPLBACKEND", "Agg")
    return env


def batch_command(
    table: Path, out: Path, *, jobs: int = 1, job_threads: int = 1, lines: str | None = None
) -> list[str]:
    exe = shutil.which("yade-batch")
    if exe is None:
        raise CaseError("yade-batch is not installed: run `make deps` (Debian package yade)")
    cmd = [
        exe,
        f"--jobs={jobs}",
        f"--job-threads={job_threads}",
        f"--log={out / 'logs'}/@.log",
        f"--global-log={out / 'batch.log'}",
        "--plot-update=0",
    ]
    if lines:
        cmd.append(f"--lines={lines}")
    return [*cmd, str(table), str(JOB_SCRIPT)]


def run_batch(
    table: Path,
    out: Path,
    *,
    jobs: int = 1,
    job_threads: int = 1,
    lines: str | None = None,
    popen: bool = False,
):
    """Run ``table`` with yade-batch into ``out``; returns its exit status (or the Popen with popen=True)."""
    table, out = Path(table).resolve(), Path(out).resolve()
    if not table.is_file():
        raise CaseError(f"batch table {table} does not exist")
    text = table_text(table)
    check_table(table, text=text)
    (out / "logs").mkdir(parents=True, exist_ok=True)
    ran = out / RAN_TABLE
    ran.write_text(text)
    env = loopback_env()
    env[ENV_OUT] = str(out)
    cmd = batch_command(ran, out, jobs=jobs, job_threads=job_threads, lines=lines)
    logger.info("yade-batch: %s (ports on loopback through %s)", " ".join(cmd), LOOPBACK_DIR / "sitecustomize.py")
    if popen:
        return subprocess.Popen(cmd, cwd=out, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    done = subprocess.run(cmd, cwd=out, env=env, check=False)
    failed = [name for name, status in job_statuses(out).items() if status != "done"]
    if failed:
        # yade-batch itself exits 0 when a job fails: say which, and fail the batch.
        logger.error("yade-batch: %d job(s) failed: %s (logs in %s)", len(failed), ", ".join(failed), out / "logs")
        return done.returncode or 1
    return done.returncode


#: A job's last line in yade-batch's global log: "#2 (name) done    (exit status 0), ..." or "... FAILED ...".
_JOB_END = re.compile(r"^#\d+ \((?P<name>[^)]*)\) (?P<status>done|FAILED)\b")


def job_statuses(out: Path) -> dict[str, str]:
    """Each finished job's status ("done" or "FAILED") from ``out/batch.log``, in the order they ended."""
    log = Path(out) / "batch.log"
    if not log.is_file():
        return {}
    found = (_JOB_END.match(line) for line in log.read_text(errors="replace").splitlines())
    return {m["name"]: m["status"] for m in found if m}


def table_text(table: Path) -> str:
    """The table's text as yade-batch is given it: newlines as ``\\n`` and one after the last line."""
    try:
        text = Path(table).read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise CaseError(f"batch table {table}: not UTF-8 text (byte {exc.start})") from exc
    except OSError as exc:
        raise CaseError(f"batch table {table}: cannot be read ({exc.strerror})") from exc
    return text if not text or text.endswith("\n") else text + "\n"


def check_table(table: Path, *, text: str | None = None) -> list[BatchLine]:
    """Validate every line of a table as cases before yade-batch starts, reading :func:`table_text`
    (or ``text``) exactly as yade's ``TableParamReader`` does: each line without its last character."""
    text = table_text(table) if text is None else text
    lines = [re.sub(r"\s*#.*", "", raw[:-1]) for raw in io.StringIO(text, newline=None).readlines()]
    usable = [(i + 1, ln.split()) for i, ln in enumerate(lines) if ln.strip()]
    if not usable:
        raise CaseError(f"batch table {table}: empty")
    heads = [h.rstrip("!") for h in usable[0][1]]
    parsed = []
    for number, values in usable[1:]:
        if len(values) != len(heads):
            raise CaseError(f"{table}:{number}: {len(values)} values for {len(heads)} columns")
        params = {}
        for h, v in zip(heads, values, strict=True):
            if h == "description":  # yade keeps it as text
                params[h] = v
                continue
            try:
                params[h] = ast.literal_eval(v)
            except (ValueError, SyntaxError) as exc:
                raise CaseError(
                    f"{table}:{number}: column {h} = {v}: expected a Python literal (quote strings)"
                ) from exc
        line = BatchLine.from_params(params, str(params.get("description", f"line{number}")))
        load_case(line.case, preset=line.preset, overrides=line.overrides)
        parsed.append(line)
    return parsed


def job_main() -> int:
    """One yade-batch job (run by the yade launcher through cases/batch_job.py)."""
    # Here, not at the top: the runner brings matplotlib, h5py and the coupling, which only a job needs
    # (checking a table must stay quick).
    from cases.run_folder import RunStopped
    from cases.runner import run_case

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s", stream=sys.stdout)
    utils = yade_rev.yade().utils
    utils.readParamsFromTable(
        noTableOk=False, unknownOk=True, case="biaxial-drained-lubricated", preset="none", direct_only=False
    )
    table = yade_rev.yade().params.table
    description = str(yade_rev.yade().Omega().tags["description"])
    params = {k: v for k, v in vars(table).items() if not k.startswith("__") and k != "__all__"}
    line = BatchLine.from_params(params, description)  # typed at once
    out = Path(os.environ.get(ENV_OUT, "runs/batch")) / line.description
    try:
        case = load_case(line.case, preset=line.preset, overrides=line.overrides)
        run_case(
            case,
            out,
            direct_only=line.direct_only,
            resume=(out.with_name(out.name + ".partial") / "run.h5").is_file(),
        )
    except CaseError as exc:
        logger.error("batch line %s: %s", line.description, exc)
        return 2
    except RunStopped as stopped:  # published with OUT/STOPPED: the line's status says it did not finish
        logger.warning("batch line %s: %s", line.description, stopped)
        utils.waitIfBatch()
        return 3
    logger.info("batch line %s done: %s", line.description, out)
    utils.waitIfBatch()
    return 0
