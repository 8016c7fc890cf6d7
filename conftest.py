"""Root pytest set-up: the deprecated 0.1 import stubs (``mjxreward/training.py`` ...) hold
no doctests, and collecting them would touch every forwarded name, each with a warning;
tests/test_layout.py tests them instead. (Nothing is imported here: tests/conftest.py must
set the environment before JAX loads.)"""

from pathlib import Path

_PKG = Path(__file__).parent / "mjxreward"
collect_ignore = [str(f.relative_to(_PKG.parent)) for f in sorted(_PKG.glob("*.py"))
                  if "from mjxreward._deprecated import alias" in f.read_text()]
