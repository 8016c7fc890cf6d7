"""The evaluation that knows the arm, above the runner (which trains and evaluates any
Brax env): one deterministic episode on each of many given layouts
(:func:`evaluate_layouts`, the held-out and fresh sets' scores, the planners' policy
queries) and recorded episodes (:func:`record_episodes`, what videos and the failure
anatomy draw).

Modules: ``layout_episodes`` (:func:`evaluate_layouts`, :func:`summarize_layouts`,
:data:`LAYOUT_BATCH`), ``recording`` (:func:`record_episode`, :func:`record_episodes`).
Until 2026-12-24 these lived in ``mjxreward.runner.policy`` and ``mjxreward.runner.rollout``.
"""

from mjxreward.evaluation.layout_episodes import LAYOUT_BATCH, evaluate_layouts, summarize_layouts
from mjxreward.evaluation.recording import record_episode, record_episodes

__all__ = ["LAYOUT_BATCH", "evaluate_layouts", "record_episode", "record_episodes",
           "summarize_layouts"]
