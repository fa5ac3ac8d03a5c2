"""The documentation holds: its links resolve, and its example gmsh case reads, loads and matches its .geo.

No YADE is needed: the example case is loaded and checked by cases' own loader (mesh, sets, boundary
conditions), not run.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

from cases.build import prepare
from cases.config import config_text, load_case
from cases.runner import self_contained
from fem import mesh_files

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "docs" / "user-guide" / "examples"
GEO, MSH, CASE = EXAMPLES / "block.geo", EXAMPLES / "block.msh", EXAMPLES / "block.toml"
#: What block.geo asks for: 2 x 4 Q8 elements on a 1 x 2 block, the sets its case file names.
ELEMENTS, NODES = 8, 37
SETS = {"bottom": 5, "top": 5, "left": 9, "right": 9, "bottom-left": 1}
EDGES = {"bottom": 2, "top": 2, "left": 4, "right": 4}

# [text](target) and ![alt](target); a target may carry a "title" after a space.
LINK = re.compile(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
FENCE = re.compile(r"^(```|~~~).*?^\1", re.S | re.M)
INLINE_CODE = re.compile(r"`[^`\n]*`")


def markdown_pages() -> list[Path]:
    """README.md and every page under docs/."""
    return [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]


def relative_targets(text: str) -> list[str]:
    """The relative link and image targets of a Markdown text (no URLs, no pure anchors; code left out),
    each without its #fragment."""
    text = INLINE_CODE.sub("", FENCE.sub("", text))
    out = []
    for target in LINK.findall(text):
        if re.match(r"[a-z][a-z0-9+.-]*:", target, re.I) or target.startswith("#"):
            continue  # http(s), mailto, ...; an anchor in the same page
        out.append(target.split("#", 1)[0])
    return out


def broken_links(pages: list[Path], root: Path = ROOT) -> list[str]:
    """'page: target' for every relative target that names no file or folder (a leading / is the
    repository's root, as on the forge)."""
    broken = []
    for page in pages:
        for target in relative_targets(page.read_text(encoding="utf-8")):
            path = (root / target.lstrip("/")) if target.startswith("/") else (page.parent / target)
            if not path.exists():
                broken.append(f"{page.relative_to(root)}: {target}")
    return broken


def test_link_finder_sees_links_and_images_and_skips_urls_anchors_and_code():
    text = (
        'See [the guide](docs/user-guide/README.md#install) and ![fig](a/b.png "Fig").\n'
        "[web](https://example.org) [here](#top) `[not](code.md)`\n```\n[nor](fenced.md)\n```\n"
    )
    assert relative_targets(text) == ["docs/user-guide/README.md", "a/b.png"]


def test_broken_link_is_named(tmp_path):
    page = tmp_path / "page.md"
    page.write_text("[gone](missing.md) [here](page.md)", encoding="utf-8")
    assert broken_links([page], tmp_path) == ["page.md: missing.md"]


def test_every_relative_link_and_image_resolves():
    pages = markdown_pages()
    assert len(pages) > 10, "README.md and the pages under docs/"
    broken = broken_links(pages)
    assert not broken, "broken links:\n" + "\n".join(broken)


def test_example_mesh_reads_with_its_sets_and_cell_type():
    mesh = mesh_files.read(MSH)
    assert mesh.element_type == "Q8"
    assert (mesh.n_elements, mesh.n_nodes, mesh.n_gauss_points) == (ELEMENTS, NODES, 4 * ELEMENTS)
    assert {name: len(nodes) for name, nodes in mesh.node_sets.items()} == SETS
    assert {name: len(edges) for name, edges in mesh.edge_sets.items()} == EDGES
    assert mesh.nodes.min(axis=0) == pytest.approx([0.0, 0.0], abs=1e-12)
    assert mesh.nodes.max(axis=0) == pytest.approx([1.0, 2.0], abs=1e-12)
    corner = mesh.nodes[mesh.node_sets["bottom-left"][0]]
    assert corner == pytest.approx([0.0, 0.0], abs=1e-12)


def test_example_case_loads_validates_and_its_config_loads_back(tmp_path, monkeypatch):
    monkeypatch.chdir(ROOT)  # the documented place to run it from
    for preset in (None, "quick"):
        case = load_case(CASE.relative_to(ROOT), preset=preset)
        mesh = prepare(case)  # the mesh read, every boundary set found, the conditions compiled
        assert mesh.n_gauss_points == 4 * ELEMENTS
        assert case.rev_spec.n_discs == 100 and case.direct.path == "drained"
        folder = tmp_path / f"run-{preset}"
        folder.mkdir()
        # What a run writes (the mesh file copied beside config.toml) and `cases plot` reads back.
        (folder / "config.toml").write_text(config_text(self_contained(case, folder)))
        again = load_case(folder / "config.toml")
        assert again == case
        prepare(again)


def _counts(path: Path) -> tuple[int, int]:
    mesh = mesh_files.read(path)
    return mesh.n_nodes, mesh.n_elements


@pytest.mark.skipif(shutil.which("gmsh") is None, reason="gmsh is not installed (apt-get install gmsh)")
def test_example_mesh_is_what_its_geo_gives(tmp_path):
    out = tmp_path / "block.msh"
    subprocess.run(["gmsh", "-2", "-format", "msh22", str(GEO), "-o", str(out)], check=True, capture_output=True)
    assert _counts(out) == _counts(MSH) == (NODES, ELEMENTS)
    fresh, shipped = mesh_files.read(out), mesh_files.read(MSH)
    assert fresh.nodes == pytest.approx(shipped.nodes, abs=1e-12)
    assert {k: len(v) for k, v in fresh.node_sets.items()} == {k: len(v) for k, v in shipped.node_sets.items()}
