"""Deprecated alias of the old ``mjxreward.env``: moved to mjxreward.envs.arm.

Every name still resolves here, with a ``DeprecationWarning``, until 0.3.
"""

from mjxreward._deprecated import alias

__getattr__, __dir__ = alias(
    __name__,
    ['mjxreward.envs.arm'],
    {},
)
