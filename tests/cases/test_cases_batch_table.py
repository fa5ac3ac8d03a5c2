"""A batch table is run as it was validated, final newline or not.

yade's TableParamReader drops every line's last character, taking it for the newline: a table whose
last line has none ran ``rev.n_discs = 10`` where it said (and was validated with) 100.
"""

from __future__ import annotations

import ast
import subprocess

import pytest

from cases import batch
from cases.batch import RAN_TABLE, check_table, run_batch, table_text
from yade_rev import yade

TABLE = (
    "description case preset rev.n_discs  # a comment\n"
    "first 'oedometer' 'quick' 50\n"
    "\n"
    "second 'oedometer' 'quick' 100"  # no final newline
)


def _yade_reads(path) -> dict[str, dict[str, object]]:
    """What yade's own reader makes of a table file: values by description."""
    rows = yade().utils.TableParamReader(str(path)).paramDict().values()
    return {row["description"]: {k: ast.literal_eval(v) for k, v in row.items() if k != "description"} for row in rows}


def _validated(lines) -> dict[str, dict[str, object]]:
    return {ln.description: {"case": ln.case, "preset": ln.preset, **dict(ln.overrides)} for ln in lines}


@pytest.mark.parametrize("ending", ["", "\n", "\r\n"])
def test_yade_reads_the_given_text_as_it_was_validated(tmp_path, ending):
    table = tmp_path / "t.table"
    table.write_bytes((TABLE.replace("\n", ending or "\n") + ending).encode())
    validated = _validated(check_table(table))
    assert validated["second"]["rev.n_discs"] == 100
    given = tmp_path / "given.table"
    given.write_text(table_text(table))
    assert _yade_reads(given) == validated


def test_yade_alone_misreads_a_table_without_final_newline(tmp_path):
    """The control: the bug is yade's reader, and it is still there."""
    table = tmp_path / "t.table"
    table.write_text(TABLE)
    assert _yade_reads(table)["second"]["rev.n_discs"] == 10


def test_run_batch_gives_yade_batch_the_validated_text(tmp_path, monkeypatch):
    table = tmp_path / "t.table"
    table.write_text(TABLE)
    seen = []

    def fake_run(cmd, **kwargs):  # only what yade-batch is given is checked here; test_cases_batch_loopback runs it
        seen.append(cmd)
        return subprocess.CompletedProcess(cmd, 0)

    monkeypatch.setattr(batch.subprocess, "run", fake_run)
    assert run_batch(table, tmp_path / "out") == 0
    ran = tmp_path / "out" / RAN_TABLE
    assert seen[0][-2] == str(ran)
    assert ran.read_text() == TABLE + "\n" and table.read_text() == TABLE  # the user's file is untouched
