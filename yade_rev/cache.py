"""The cache of prepared reference samples: a REV's consolidated state and its preparation report.

An entry is two files, ``<prefix>-<spec key>.state`` and its report beside it (``.json``); the report is
written last, so an entry a crash cut short is never taken for a usable one.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

from yade_rev.errors import StateError
from yade_rev.files import atomic_write
from yade_rev.state import PreparationReport, RevState

log = logging.getLogger(__name__)


def load_cache_entry(state_path: Path, spec_key: str) -> tuple[RevState, PreparationReport] | None:
    """The prepared reference cached at ``state_path`` (and its report beside it, ``.json``) for the spec
    ``spec_key``, or None when there is none or it is unusable (logged: the caller prepares it again)."""
    state_path = Path(state_path)
    report_path = state_path.with_suffix(".json")
    if not (state_path.is_file() and report_path.is_file()):
        return None
    try:
        state = RevState.load(state_path)
        meta = json.loads(report_path.read_text())
        if state.spec_key != spec_key or meta.get("key") != spec_key:
            raise StateError(f"{state_path}: cached state of another spec")
        return state, PreparationReport.from_dict(dict(meta["report"], from_cache=True))
    except (StateError, ValueError, KeyError, TypeError) as exc:
        log.warning("ignoring the unusable cache entry %s (%s): preparing it again", state_path, exc)
        return None


def save_cache_entry(state_path: Path, spec, state: RevState, report: PreparationReport) -> None:
    """Write a prepared reference and its report: the state first, then the report that validates the
    entry (a crash leaves no usable half)."""
    state.save(state_path)
    payload = {"key": spec.key(), "spec": spec.to_dict(), "report": report.to_dict()}
    atomic_write(Path(state_path).with_suffix(".json"), json.dumps(payload, indent=1).encode())
