"""The failure anatomy's rule: its constants, and its form for one episode.

:mod:`mjxreward.evidence.anatomy` gives each *seed* an outcome from its evaluations;
:mod:`mjxreward.experiments.heldout_scores` says how each failed held-out *layout* failed,
by the same distances. Both read the rule from here, so it is written once and neither
module needs the other.
"""

from __future__ import annotations

import numpy as np

#: The outcomes of a seed, in the order reports list them.
OUTCOMES = ("converged", "parked", "collided", "stalled")
#: "Parked": the hand ends within this fraction of the start distance from the target.
PARK_FRACTION = 0.5
#: "Collided" (a seed): at least this share of the last evaluation's episodes ended in contact.
COLLIDED_SHARE = 0.5

#: The kinds of failed episode, by the seeds' rule applied to one episode.
EPISODE_FAILURES = ("collided", "parked", "stalled")


def episode_failures(success, collision, final_distance, start_distance) -> dict[str, int]:
    """How the failed episodes of a batch failed, by the rule that classifies seeds applied
    to each episode: **collided** (it ended in a contact), **parked** (no contact; the hand
    ends at most :data:`PARK_FRACTION` of its start distance from the target), **stalled**
    (the rest). Episodes that reached the target are not counted.

    Args:
      success, collision: (N,) 0/1 per episode (:func:`mjxreward.evaluation.evaluate_layouts`).
      final_distance, start_distance: (N,) the hand's distance to the target at the end
        and at the reset, m.

    >>> episode_failures([1, 0, 0, 0, 0], [0, 1, 0, 0, 0], [0.03, 0.4, 0.2, 0.3, 0.5],
    ...                  [0.6, 0.6, 0.6, 0.6, 0.6])
    {'collided': 1, 'parked': 2, 'stalled': 1}
    """
    success, collision = np.asarray(success) > 0, np.asarray(collision) > 0
    near = np.asarray(final_distance) <= PARK_FRACTION * np.asarray(start_distance)
    failed = ~success
    kinds = (failed & collision, failed & ~collision & near, failed & ~collision & ~near)
    return {name: int(np.sum(k)) for name, k in zip(EPISODE_FAILURES, kinds)}
