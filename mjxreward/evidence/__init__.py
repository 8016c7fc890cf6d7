"""The failure evidence: why seeds fail and what the rewards pay, measured on runs and
scenes (above :mod:`mjxreward.experiments`, whose reports and specs it reads).

Modules: ``anatomy`` (each seed converged, parked near the target, collided or stalled,
and one played episode per seed: ``mjxreward eval RUN --diagnose``), ``ddpg_diagnosis``
(a DDPG run's critic against Monte Carlo returns, its behaviour's reach of the goal,
action saturation and replay, per checkpoint), ``exploration`` (how often an untrained
policy reaches the goal: the sparse reward's only signal), ``landscape`` (what the dense
terms pay where) and ``analyses`` (their command-line tools: ``mjxreward analyze NAME``).
"""
