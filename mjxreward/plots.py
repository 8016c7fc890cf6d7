"""Deprecated alias of the old ``mjxreward.plots``: moved to mjxreward.viz.plots.

Every name still resolves here, with a ``DeprecationWarning``, until 0.3.
"""

from mjxreward._deprecated import alias

__getattr__, __dir__ = alias(
    __name__,
    ['mjxreward.viz.plots'],
    {},
)
