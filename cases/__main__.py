"""``python3 -m cases``: see cases/cli.py."""

import importlib.util
import sys

#: What the CLI needs from the interpreter: Debian's python3 has them all (`make deps`); another python3
#: (a pyenv or venv one) usually lacks them and cannot load Debian's YADE either.
NEEDED = ("numpy", "scipy", "h5py", "matplotlib", "meshio")

missing = [name for name in NEEDED if importlib.util.find_spec(name) is None]
if missing:
    print(
        f"cases: error: {sys.executable} lacks {', '.join(missing)}: run under Debian's /usr/bin/python3, "
        "the interpreter YADE is built for (`make deps` installs what it needs)",
        file=sys.stderr,
    )
    sys.exit(2)

from cases.cli import main  # noqa: E402 (after the interpreter check)

sys.exit(main())
