"""``python -m mjxreward.bench``: see :mod:`mjxreward.bench`."""

from mjxreward.bench import main

main()
