"""One-off: the resolved typed settings of the shipped cases, written with the code of 0c04481 (before the
config restructure: build_rev_spec, build.newton, build.stepping) to tests/cases/data/resolved-before.json.

Run at that commit (from a checkout of it, with this file copied in):
    PYTHONPATH=. /usr/bin/python3 tests/cases/data/snapshot_before.py > tests/cases/data/resolved-before.json

:func:`view` is shared with tests/cases/test_cases_config_structure.py, which builds the same view from the
restructured, typed case and compares the JSON texts (types included: 1000 is not 1000.0 in a cache key).
"""

import dataclasses
import json
import sys

PAPER = ("oedometer", "biaxial-drained-lubricated", "biaxial-drained-rough", "biaxial-undrained")


def view(case, spec, newton, stepping, material: dict) -> dict:
    """Every setting a run uses, as JSON types: the case's sections, the REV spec (and its cache key),
    Newton's and the stepping's settings, and the DEM material's options."""
    resolved = {
        "name": case.name,
        "description": case.description,
        "title": case.title(),
        "homogeneous": case.homogeneous,
        "sigma0": case.sigma0,
        "mesh": dataclasses.asdict(case.mesh),
        "boundary": [dataclasses.asdict(b) for b in case.boundary],
        "loading": dataclasses.asdict(case.loading),
        "rev_spec": spec.to_dict(),
        "rev_key": spec.key(),
        "newton": dataclasses.asdict(newton),
        "stepping": dataclasses.asdict(stepping),
        "material": material,
        "output": {k: v for k, v in dataclasses.asdict(case.output).items() if k != "xdmf"},
        "direct": dataclasses.asdict(case.direct),
    }
    return json.loads(json.dumps(resolved))


def _before() -> dict:
    from cases import build
    from cases.config import build_rev_spec, load_case

    out = {}
    for name in PAPER:
        for preset in (None, "quick"):
            case = load_case(name, preset=preset)
            material = {
                "tangent": case.tangent.kind,
                "delta": case.tangent.delta,
                "max_increment": case.tangent.max_increment,
                "pool": case.pool.kind,
                "workers": case.pool.workers,
                "dedupe": case.pool.dedupe,
                "heterogeneous_seeds": case.pool.heterogeneous_seeds,
            }
            spec = build_rev_spec(case.rev)
            out[f"{name}/{preset or 'none'}"] = view(case, spec, build.newton(case), build.stepping(case), material)
    return out


if __name__ == "__main__":
    json.dump(_before(), sys.stdout, indent=1, sort_keys=True)
    sys.stdout.write("\n")
