"""Deprecated alias of the old ``mjxreward.analysis``: moved to
mjxreward.experiments.analysis.

Every name still resolves here, with a ``DeprecationWarning``, until 0.3.
"""

from mjxreward._deprecated import alias

__getattr__, __dir__ = alias(
    __name__,
    ['mjxreward.experiments.analysis', 'mjxreward.experiments.claims'],
    {},
)
