"""What the generated pages of docs/validation share: where they go, how they name paths, how figures are
copied beside them and how a page is written whole; their Markdown tables read back."""

from __future__ import annotations

import shutil
from pathlib import Path

from cases.provenance import ROOT

DOCS = ROOT / "docs" / "validation"
NUMBERS = "numbers.json"


def shown(path: Path) -> str:
    """A path as a page names it: relative to the project when inside it."""
    path = Path(path).resolve()
    return str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path)


def copy_into(files: dict[str, Path], folder: Path) -> list[Path]:
    """Copy ``files`` (name in ``folder`` -> source) beside a page; a file already there is kept."""
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for name, source in files.items():
        target = folder / name
        if not (target.exists() and target.samefile(source)):
            shutil.copyfile(source, target)
        written.append(target)
    return written


def write_page(path: Path, lines: list[str]) -> Path:
    """Write a page whole (never appended to)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines).rstrip("\n") + "\n")
    return path


def table_lines(lines: list[str]) -> list[str]:
    """The first Markdown table among ``lines``."""
    start = next((i for i, line in enumerate(lines) if line.startswith("|")), None)
    if start is None:
        return []
    end = next((i for i in range(start, len(lines)) if not lines[i].startswith("|")), len(lines))
    return lines[start:end]


def cells(row: str) -> list[str]:
    """The cells of one Markdown table row."""
    return [c.strip() for c in row.strip().strip("|").split("|")]
