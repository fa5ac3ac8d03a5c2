"""One-off: the resolved typed settings of the shipped cases, written with the code of 0c04481 (before the
config restructure: build_rev_spec, build.newton, build.stepping) to tests/cases/data/resolved-before.json.

Run at that commit: PYTHONPATH=. /usr/bin/python3 tests/cases/data/snapshot_before.py > tests/cases/data/resolved-before.json
"""
from cases import build
from cases.config import build_rev_spec, load_case
out = {}
for name in ("oedometer", "biaxial-drained-lubricated", "biaxial-drained-rough", "biaxial-undrained"):
    for preset in (None, "quick"):
        case = load_case(name, preset=preset)
        spec = build_rev_spec(case.rev)
        out[f"{name}/{preset or 'none'}"] = {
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
            "newton": dataclasses.asdict(build.newton(case)),
            "stepping": dataclasses.asdict(build.stepping(case)),
            "material": {
                "tangent": case.tangent.kind,
                "delta": case.tangent.delta,
                "max_increment": case.tangent.max_increment,
                "pool": case.pool.kind,
                "workers": case.pool.workers,
                "dedupe": case.pool.dedupe,
                "heterogeneous_seeds": case.pool.heterogeneous_seeds,
            },
            "output": {k: v for k, v in dataclasses.asdict(case.output).items() if k != "xdmf"},
            "direct": dataclasses.asdict(case.direct),
        }
json.dump(out, sys.stdout, indent=1, sort_keys=True)
print()
