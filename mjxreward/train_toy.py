"""Deprecated alias of the old ``mjxreward.train_toy``: moved to mjxreward.envs.toy.

Every name still resolves here, with a ``DeprecationWarning``, until 0.3.
"""

from mjxreward._deprecated import alias

__getattr__, __dir__ = alias(
    __name__,
    ['mjxreward.envs.toy'],
    {},
)
