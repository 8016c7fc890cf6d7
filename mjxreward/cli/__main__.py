"""``python -m mjxreward.cli``: the ``mjxreward`` console script."""

from mjxreward.cli import main

main()
