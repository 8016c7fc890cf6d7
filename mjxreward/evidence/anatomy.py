"""Failure anatomy: what each seed of a run ended up doing, and why it did not converge.

Every seed gets one outcome, by a rule fixed before it was applied to any cell:

* **converged**: some evaluation reached the convergence threshold (the reports' rule:
  success rate >= 0.9);
* **collided**: not converged, and at least half of the last evaluation's episodes ended
  in a contact;
* **parked**: not converged, not collided, and the hand ends at most half the start
  distance from the target: it covered most of the way and stopped short (the per-step
  dense terms pay for staying there; docs/rewards.md, "Potential-based forms");
* **stalled**: the rest, far from the target.

The start distance is the mean target distance at the env's reset (over the evaluation
starts of a randomised layout). From a run directory with checkpoints,
:func:`diagnose_run` also plays one deterministic episode per seed from its last
checkpoint and draws the distance to the target over the episode and a top view of where
the hand ends (``mjxreward eval RUN --diagnose``).
"""

from __future__ import annotations

import json
import pathlib
from typing import Mapping, NamedTuple, Sequence

import numpy as np

# The rule's constants live with its per-episode form (heldout_scores applies that too).
from mjxreward.experiments.outcome_rule import (COLLIDED_SHARE, EPISODE_FAILURES,  # noqa: F401
                                                OUTCOMES, PARK_FRACTION, episode_failures)


class SeedOutcome(NamedTuple):
    """One seed's outcome.

    Attributes:
      seed: the seed (as in ``metrics.jsonl``).
      outcome: one of :data:`OUTCOMES`.
      converged_at: env steps of the converging evaluation (``None`` when none).
      final_success, final_collision: the last evaluation's success and contact rates.
      final_distance: the last evaluation's mean final target distance, m.
      start_distance: the mean target distance at reset, m.
    """

    seed: int
    outcome: str
    converged_at: int | None
    final_success: float
    final_collision: float
    final_distance: float
    start_distance: float


def classify(rows: Sequence[Mapping], start_distance: float, threshold: float = 0.9) -> SeedOutcome:
    """The outcome of one seed from its evaluation rows (``metrics.jsonl`` /
    ``curves.csv``: ``env_steps``, ``success_rate``, ``collision_rate``, ``final_distance``).

    >>> rows = [{"seed": 0, "env_steps": t, "success_rate": 0.0, "collision_rate": 0.0,
    ...          "final_distance": d} for t, d in ((0, 0.6), (100, 0.25))]
    >>> classify(rows, start_distance=0.6).outcome
    'parked'
    >>> classify(rows, start_distance=0.4).outcome   # 0.25 > 0.4 / 2
    'stalled'
    """
    if not rows:
        raise ValueError("a seed needs at least one evaluation row to be classified")
    rows = sorted(rows, key=lambda r: r["env_steps"])
    last = rows[-1]
    conv = next((int(r["env_steps"]) for r in rows if r["success_rate"] >= threshold), None)
    collision = float(last.get("collision_rate", 0.0))
    distance = float(last["final_distance"])
    if conv is not None:
        outcome = "converged"
    elif collision >= COLLIDED_SHARE:
        outcome = "collided"
    elif distance <= PARK_FRACTION * start_distance:
        outcome = "parked"
    else:
        outcome = "stalled"
    return SeedOutcome(int(last["seed"]), outcome, conv, float(last["success_rate"]),
                       collision, distance, float(start_distance))


def classify_seeds(rows: Sequence[Mapping], start_distance: float,
                   threshold: float = 0.9) -> list[SeedOutcome]:
    """:func:`classify` for every seed of a cell's rows, in seed order."""
    by_seed: dict[int, list] = {}
    for r in rows:
        by_seed.setdefault(int(r["seed"]), []).append(r)
    return [classify(by_seed[s], start_distance, threshold) for s in sorted(by_seed)]


def start_distance(scene: str, env_overrides: Mapping | None = None, episodes: int = 64) -> float:
    """Mean target distance at the reset of ``scene`` (m), over ``episodes`` reset keys."""
    import jax

    from mjxreward.envs import make_env
    from mjxreward.runner import TrainConfig

    env = make_env(TrainConfig(scene=scene, reward="sparse", env_overrides=dict(env_overrides or {})))
    states = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), episodes))
    return float(np.mean(np.asarray(states.metrics["distance"])))


def tally(outcomes: Sequence[SeedOutcome]) -> dict[str, int]:
    """How many seeds had each outcome (every outcome listed, zeros included)."""
    return {k: sum(o.outcome == k for o in outcomes) for k in OUTCOMES}


def convergence_profile(outcomes: Sequence[SeedOutcome], budgets: Sequence[float]) -> dict:
    """How far the converging seeds go: their convergence steps, sorted, and how many
    seeds had converged by each budget (env steps), out of all seeds.

    >>> o = [SeedOutcome(0, "converged", 410_000, 1, 0, 0.01, 0.5),
    ...      SeedOutcome(1, "parked", None, 0, 0, 0.12, 0.5),
    ...      SeedOutcome(2, "converged", 1_740_000, 1, 0, 0.01, 0.5)]
    >>> convergence_profile(o, [1e6, 2e6])
    {'seeds': 3, 'converged_at': [410000, 1740000], 'by_budget': {1000000.0: 1, 2000000.0: 2}}
    """
    at = sorted(o.converged_at for o in outcomes if o.converged_at is not None)
    return {"seeds": len(outcomes), "converged_at": at,
            "by_budget": {float(b): sum(a <= b for a in at) for b in budgets}}


def describe(o: SeedOutcome) -> str:
    """One seed's outcome in words, with the figure the rule read.

    >>> describe(SeedOutcome(0, "parked", None, 0.0, 0.0, 0.136, 0.5))
    'parked 0.136 m from the target'
    >>> describe(SeedOutcome(1, "collided", None, 0.0, 0.75, 0.3, 0.5))
    'collided (contact in 75% of the last evaluation)'
    """
    if o.outcome == "converged":
        return "converged"
    if o.outcome == "collided":
        return f"collided (contact in {100 * o.final_collision:.0f}% of the last evaluation)"
    return f"{o.outcome} {o.final_distance:.3f} m from the target"


def format_train_summary(outcomes: Sequence[SeedOutcome], run_dir: str | pathlib.Path,
                         threshold: float = 0.9) -> str:
    """The table ``mjxreward train`` ends with: per seed, converged or not, the env steps
    to ``threshold`` and, for a seed that did not converge, how it failed; then a plain
    word on any failure.

    >>> o = [SeedOutcome(0, "converged", 512_000, 1.0, 0.0, 0.03, 0.5),
    ...      SeedOutcome(1, "parked", None, 0.0, 0.0, 0.136, 0.5)]
    >>> print(format_train_summary(o, "runs/quickstart"))  # doctest: +NORMALIZE_WHITESPACE
    seed  converged  steps to 0.9  outcome
       0  yes        0.51 M        converged
       1  no         -             parked 0.136 m from the target
    1 of 2 seeds did not converge: `mjxreward eval runs/quickstart --diagnose` shows how (docs/results.md, "Why seeds fail").
    """
    lines = [f"seed  converged  steps to {threshold:g}  outcome"]
    for o in outcomes:
        at = "-" if o.converged_at is None else f"{o.converged_at / 1e6:.2f} M"
        lines.append(f"{o.seed:>4}  {'yes' if o.converged_at is not None else 'no':<9}  "
                     f"{at:<12}  {describe(o)}")
    failed = sum(o.converged_at is None for o in outcomes)
    if failed:
        lines.append(f"{failed} of {len(outcomes)} seeds did not converge: `mjxreward eval "
                     f"{run_dir} --diagnose` shows how (docs/results.md, \"Why seeds fail\").")
    else:
        lines.append(f"every seed converged ({len(outcomes)} of {len(outcomes)}).")
    return "\n".join(lines)


def train_table(run_dir: str | pathlib.Path, cfg) -> str:
    """The table ``mjxreward train`` ends with, for the run in ``run_dir`` trained with
    ``cfg`` (a :class:`~mjxreward.runner.TrainConfig`): :func:`format_train_summary` per
    seed, one table per population member when there are several."""
    from mjxreward.runner.rundir import read_jsonl

    rows = read_jsonl(pathlib.Path(run_dir) / "metrics.jsonl")
    d0 = start_distance(cfg.scene, cfg.env_overrides)
    members = sorted({int(r.get("member", 0)) for r in rows})
    tables = []
    for m in members:
        table = format_train_summary(
            classify_seeds([r for r in rows if int(r.get("member", 0)) == m], d0), run_dir)
        tables.append(table if len(members) == 1 else f"member {m}:\n{table}")
    return "\n".join(tables)


def format_outcomes(outcomes: Sequence[SeedOutcome]) -> str:
    """A table, one line per seed, and the tally."""
    lines = ["seed  outcome    converged at   final success  contact  distance (m)  start (m)"]
    for o in outcomes:
        at = "-" if o.converged_at is None else f"{o.converged_at:,}"
        lines.append(f"{o.seed:>4}  {o.outcome:<9}  {at:>12}   {o.final_success:>13.3f}  "
                     f"{o.final_collision:>7.3f}  {o.final_distance:>12.3f}  {o.start_distance:>9.3f}")
    lines.append("  ".join(f"{k}: {v}" for k, v in tally(outcomes).items()))
    return "\n".join(lines)


def diagnose_run(run_dir: str | pathlib.Path, out: str | pathlib.Path | None = None,
                 threshold: float = 0.9) -> tuple[list[SeedOutcome], str | None]:
    """The outcome of every seed of a training run, and (with checkpoints) a figure.

    Args:
      run_dir: a ``mjxreward train`` run directory (``config.json``, ``metrics.jsonl``).
      out: the PNG to write (default ``RUN_DIR/diagnosis.png``); written only when the
        run has checkpoints to play the seeds' policies from.
      threshold: the convergence threshold.

    Returns:
      ``(outcomes, figure path or None)``.
    """
    from mjxreward.runner.rundir import checkpoint_steps, read_jsonl

    run_dir = pathlib.Path(run_dir)
    conf = json.loads((run_dir / "config.json").read_text())["config"]
    rows = read_jsonl(run_dir / "metrics.jsonl")
    traces, identical, radii = (_episodes(run_dir) if checkpoint_steps(run_dir)
                                else (None, False, None))
    # A fixed layout without start noise: every episode starts where the recorded ones did.
    d0 = (float(np.mean([t["distance"][0] for t in traces])) if identical
          else start_distance(conf["scene"], conf.get("env_overrides")))
    outcomes = classify_seeds(rows, d0, threshold)
    if traces is None:
        return outcomes, None
    from mjxreward.viz.plots import diagnosis_png

    path = diagnosis_png(traces, [o.outcome for o in outcomes],
                         out or run_dir / "diagnosis.png", title=run_dir.name,
                         obstacle_radii=radii)
    return outcomes, path


def _episodes(run_dir: pathlib.Path) -> tuple[list[dict], bool, np.ndarray | None]:
    """One deterministic episode of every seed's last policy: per seed the distance per
    step, the success and collision flags, the hand's path, the target and the obstacles
    (host arrays); whether the env's episodes are all alike (a fixed layout); and the
    obstacles' radii (None where each episode draws its own)."""
    import jax

    from mjxreward.evaluation import record_episode
    from mjxreward.runner.policy import evaluation_env, load_policy_params
    from mjxreward.runner.program import policy_fn

    config, network, normalizer, params = load_policy_params(run_dir)
    env, steps = evaluation_env(config)
    keys = jax.random.split(jax.random.PRNGKey(0), config.runs)
    traces = []
    for i in range(config.runs):
        # One seed at a time, in the program `mjxreward eval` and `render` run (weights as
        # arguments; mjxreward.runner.policy.episode_program).
        pick = lambda x: x[i]  # noqa: E731
        policy = policy_fn(config, network, jax.tree.map(pick, normalizer), jax.tree.map(pick, params))
        e = record_episode(env, policy, keys[i], steps)
        mocap = e["mocap_pos"][0]
        traces.append({"distance": e["metrics"]["distance"], "ee": e["ee"],
                       "success": e["metrics"]["success"], "collision": e["metrics"]["collision"],
                       "target": mocap[int(env.scene.target_mocap)],
                       "obstacles": mocap[np.asarray(env.scene.obstacle_mocap)]})
    # Workspace layouts draw each obstacle's radius per episode: markers, not circles.
    workspace = (config.env_overrides or {}).get("randomize") == "workspace"
    radii = None if workspace else np.asarray(env.scene.obstacle_radii)
    return traces, bool(getattr(env, "identical_episodes", False)), radii


def diagnose_published(folder: str | pathlib.Path) -> dict[str, list[SeedOutcome]]:
    """The outcome of every seed of every cell of a published (or experiment) folder,
    from its ``curves.csv``; start distances from each cell's scene and env settings. A
    folder of a slice of its spec's grid (``--only``) holds only that slice's cells, and
    only those are listed.

        python -m mjxreward.evidence.anatomy results/table5
    """
    from mjxreward.experiments.report import read_curves
    from mjxreward.experiments.spec import cell_config, cell_name, load_spec

    folder = pathlib.Path(folder)
    prov = json.loads((folder / "provenance.json").read_text())
    spec = load_spec(prov["experiment"])
    rows, _ = read_curves(folder / "curves.csv", spec.cells())
    starts: dict[str, float] = {}
    out = {}
    for cell in spec.cells():
        if not rows.get(cell_name(cell)):
            continue  # not in this folder: a slice of the grid was run
        cfg = cell_config(cell, spec.cell_settings(prov["scale"], cell))
        key = json.dumps([cfg.scene, cfg.env_overrides], sort_keys=True)
        if key not in starts:
            starts[key] = start_distance(cfg.scene, cfg.env_overrides)
        out[cell_name(cell)] = classify_seeds(rows[cell_name(cell)], starts[key], spec.threshold)
    return out


def main(argv=None) -> None:
    """Prints each cell's outcomes for the folders named on the command line."""
    import sys

    for folder in (sys.argv[1:] if argv is None else argv):
        for name, outcomes in diagnose_published(folder).items():
            print(f"{folder}: {name}: " + ", ".join(f"{k} {v}" for k, v in tally(outcomes).items()))
            prof = convergence_profile(outcomes, [1e6, 2e6, 3e6])
            if prof["converged_at"]:
                print("    converged at " + ", ".join(f"{a / 1e6:.2f} M" for a in prof["converged_at"])
                      + "; by 1/2/3 M steps: " + "/".join(str(v) for v in prof["by_budget"].values())
                      + f" of {prof['seeds']}")
            for o in outcomes:
                if o.outcome != "converged":
                    print(f"    seed {o.seed}: {o.outcome}, ends {o.final_distance:.3f} m "
                          f"of {o.start_distance:.3f} m, contact {o.final_collision:.2f}")


if __name__ == "__main__":
    main()
