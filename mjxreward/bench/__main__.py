"""``python -m mjxreward.bench``: see :mod:`mjxreward.bench`. An unknown suite is a one-line
error, as in ``mjxreward bench``."""

import sys

from mjxreward.bench import main

try:
    main()
except ValueError as e:
    sys.exit(f"python -m mjxreward.bench: error: {e}")
