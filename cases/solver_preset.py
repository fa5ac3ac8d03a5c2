"""The solver presets: a DEM material's numerical settings, in code, with the reason for every value.

A case file holds the physics, the mesh, the boundaries, the loading, the outputs and the direct-DEM
reference; its numerical settings (the REVs' loading protocol, the tangent, Newton, the stepping, the
settling) come from ``solver.preset``, laid under the case table before it is validated: a key the case
file (or a preset of the case, or ``--set``) gives still wins, and a run's config.toml records the preset
and every resolved value. ``dem`` is the default; ``strict`` converges ten times tighter, for a study of
what the tolerance costs. ``python3 -m cases.reference`` prints both with their reasons.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any

from cases.errors import CaseError


@dataclass(frozen=True)
class Value:
    """One setting of a preset: its dotted key, value and why it is so."""

    key: str
    value: Any
    reason: str


DEM = (
    Value(
        "rev.quasi_static.min_relax_steps",
        0,
        "no relaxation after an increment: the direct DEM and YADE's "
        "FEMxDEM load the same way, and a relaxation of varying length makes the REV's response rougher on "
        "the scale of Newton's corrections (relaxed, the lubricated test's 16 points split apart past the "
        "peak; docs/theory/quasi-static.md)",
    ),
    Value("rev.quasi_static.max_relax_steps", 0, "as min_relax_steps"),
    Value(
        "tangent.kind",
        "secant",
        "forward once, then Broyden-updated from every REV run: one REV run per point "
        "and iterate instead of five (62 REV runs against 280 with forward at the same error on the study's "
        "lubricated test; docs/theory/tangents.md)",
    ),
    Value(
        "tangent.max_dF",
        0.02,
        "a diverging iterate beyond it costs no REV run (at 0.05 each took 5e4 DEM "
        "steps); softening points near a peak need the room (5e-3 cut the rough peak steps again and again)",
    ),
    Value(
        "tangent.step_chord",
        False,
        "the held tangent is not updated by each step's chord: on the rough test it "
        "saves an iterate a pre-peak step, but on the homogeneous paper tests it doubled the deviation from "
        "the direct DEM up to the peak (lubricated at 400 discs: 2.3 % against 1.1 %)",
    ),
    Value(
        "solver.residual_tolerance",
        1e-2,
        "relative residual |r| / |f|: near a peak a 400-disc REV's stress "
        "jumps by about 1 %, so a tighter tolerance chases noise (make study shows the cost)",
    ),
    Value(
        "solver.criterion", "residual", "the energy test needs a smooth stress; the DEM's is not smooth to round-off"
    ),
    Value(
        "solver.predictor",
        "tangent",
        "the committed state is the first iterate, so every Gauss point of a "
        "homogeneous field shares it (identical points run once)",
    ),
    Value("solver.tangent_on_demand", True, "the converged iterate runs no perturbation"),
    Value(
        "solver.line_search",
        True,
        "past a peak a noisy tangent throws full Newton steps far; a full step that lowers the residual costs nothing",
    ),
    Value(
        "solver.line_search_rule",
        "residual",
        "Armijo on |r|: with a non-symmetric DEM tangent du . r is a poor test of descent",
    ),
    Value(
        "solver.line_search_max",
        2,
        "a held tangent's correction past a peak may be no descent direction at "
        "all: more trials only confirm it (rough peak step: 226 REV runs with 6, 130 with 2)",
    ),
    Value(
        "solver.acceptable_residual",
        2e-2,
        "a step whose residual stalls at the REVs' noise (1-2 % near the "
        "peak) keeps its best iterate if below twice the tolerance; nothing above it is committed",
    ),
    Value(
        "solver.stall_iterations",
        4,
        "iterates without progress before that decision (2 cut the lubricated run at 3.3 %)",
    ),
    Value("solver.max_iterations", 20, "a secant iterate costs one REV run a point"),
    Value(
        "solver.trust_radius",
        4.5e-3,
        "no correction changes an entry of F by more: a far Newton direction is shortened, not refused",
    ),
    Value(
        "solver.refresh_below",
        0.5,
        "a held tangent whose predictor asks twice the trust radius is replaced by "
        "a fresh one (kept past the lubricated peak, it split 16 equal points apart)",
    ),
    Value(
        "solver.stepping.max_cuts",
        6,
        "a failed step is halved at most six times (to 1/64 of a load step) "
        "before the run stops and keeps what converged",
    ),
    Value(
        "solver.stepping.target_dF",
        2.5e-3,
        "steps sized so that no Gauss point is asked for a larger entry of "
        "dF (next to a pressure side or a footing's corner the strain is 3-10x the mean; a step that asks a "
        "REV for more than a few 1e-3 stalls)",
    ),
    Value(
        "pool.settle_drift",
        1e-3,
        "a committed REV state still moving at a fixed F by more than 1e-3 of |P| "
        "over two windows runs on at rest, instead of Newton trying to balance a collapse (the rough test's "
        "platen corner collapses at 1.84 % and 5.04 %)",
    ),
    Value(
        "pool.settle_windows",
        10,
        "for up to ten windows of rev.quasi_static.min_steps: settled to its end, a "
        "collapse can leave a Gauss point with no stress, which no correction balances",
    ),
    Value(
        "pool.settle_when",
        "failure",
        "only after a step's first failed attempt, then the same increment again: "
        "a step that converges runs no drift window, and a homogeneous sample creeping past its peak is not "
        "relaxed after every step (settled before every step, the lubricated test at 400 discs took 3.3x the "
        "REV runs and deviated 2.5 % from its direct DEM up to the peak, against 1.1 %)",
    ),
)

#: The keys strict tightens ten times.
TIGHTER = ("solver.residual_tolerance", "solver.acceptable_residual")
STRICT = tuple(
    Value(v.key, v.value / 10, f"{v.reason}; strict: ten times tighter") if v.key in TIGHTER else v for v in DEM
)

PRESETS: dict[str, tuple[Value, ...]] = {"dem": DEM, "strict": STRICT}
DEFAULT_PRESET = "dem"
#: What each preset is for, in one line (the settings reference prints it).
PURPOSE = {
    "dem": "the default for a DEM material: every shipped case runs on it",
    "strict": "dem with a ten times tighter residual tolerance (1e-3): what accuracy costs",
}
#: Keys of which a case gives one: a case's key drops the preset's alternative.
ALTERNATIVES = {"solver.stepping.min_increment": "solver.stepping.max_cuts"}


def preset_name(data: dict) -> str:
    """The solver preset a merged case table names (``solver.preset``), checked."""
    solver = data.get("solver", {})
    name = solver.get("preset", DEFAULT_PRESET) if isinstance(solver, dict) else DEFAULT_PRESET
    if name not in PRESETS:
        raise CaseError(f"solver.preset = {name!r}: expected one of {', '.join(PRESETS)}")
    return name


def _has(data: dict, dotted: str) -> bool:
    """Whether a nested table gives the dotted key."""
    node: Any = data
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            return False
        node = node[part]
    return True


def preset_table(name: str, data: dict) -> dict:
    """The nested table of preset ``name``, without the alternatives of keys ``data`` gives."""
    dropped = {alt for key, alt in ALTERNATIVES.items() if _has(data, key)}
    table: dict = {}
    for value in PRESETS[name]:
        if value.key in dropped:
            continue
        *sections, last = value.key.split(".")
        node = table
        for part in sections:
            node = node.setdefault(part, {})
        node[last] = copy.deepcopy(value.value)
    return table
