"""One-off: compare the numbers of two run folders (before/after a restructure), bitwise.

    /usr/bin/python3 tests/cases/data/compare_run_folders.py OLD_DIR NEW_DIR [NAME ...]

For each NAME (default: the four paper cases) it compares every dataset of OLD_DIR/NAME/run.h5 with
NEW_DIR/NAME/run.h5, except timings (``*_time``: wall, YADE, switching) and the checkpoint's REV state
bytes (YADE serialises a timing double into them: two runs of the same code differ there too), and
every dataset of direct.h5.
Prints the differing datasets; exits 1 when any differs.
"""

import sys
from pathlib import Path

import h5py
import numpy as np

PAPER = ("oedometer", "biaxial-drained-lubricated", "biaxial-drained-rough", "biaxial-undrained")


def datasets(path: Path) -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    with h5py.File(path, "r") as h5:
        h5.visititems(lambda name, obj: out.__setitem__(name, obj[()]) if isinstance(obj, h5py.Dataset) else None)
    return out


def differing(old: Path, new: Path) -> list[str]:
    a, b = datasets(old), datasets(new)
    names = sorted(set(a) | set(b))
    skip = [n for n in names if n.endswith("_time") or n.startswith("checkpoint/states/")]
    same_nan = {n: np.asarray(a.get(n)).dtype.kind == "f" for n in names if n in a}
    return [
        n
        for n in names
        if n not in skip and (n not in a or n not in b or not np.array_equal(a[n], b[n], equal_nan=same_nan[n]))
    ]


def main(argv: list[str]) -> int:
    old, new, *names = argv
    bad = 0
    for name in names or PAPER:
        for file in ("run.h5", "direct.h5"):
            diff = differing(Path(old) / name / file, Path(new) / name / file)
            bad += len(diff)
            sys.stdout.write(f"{name}/{file}: {'identical' if not diff else 'differs: ' + ', '.join(diff)}\n")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
