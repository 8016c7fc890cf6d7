"""The benchmark helpers that compute figures (the timings themselves are never asserted)."""

import pytest

from mjxreward import bench
from mjxreward.bench import converge as _bench_converge


def test_unknown_benchmark_names_the_choices():
    with pytest.raises(ValueError, match=r"unknown benchmark 'speed'; choose one of \['all', 'converge'"):
        bench.main(["speed"])


def test_converge_summary_known_answers():
    # Seed 0 first reaches 0.9 at 200 steps (60 s), seed 1 never; evaluations every 100 steps.
    rows = []
    for step, wall in ((0, 50.0), (100, 55.0), (200, 60.0), (300, 65.0)):
        rows.append({"seed": 0, "env_steps": step, "success_rate": [0.0, 0.5, 0.95, 1.0][step // 100],
                     "wall_time": wall})
        rows.append({"seed": 1, "env_steps": step, "success_rate": 0.89, "wall_time": wall})
    s = _bench_converge.summarize(rows, 0.9)
    assert s["seeds"] == 2 and s["converged"] == 1
    assert s["steps"] == [200] and s["wall"] == [60.0]
    assert s["final_success"] == pytest.approx((1.0 + 0.89) / 2)
    assert s["steps_per_s"] == pytest.approx(2 * 300 / 15.0)  # both seeds, 300 steps in 15 s
    assert s["compile_s"] == 50.0
    # Censored profile: seed 0 at 200, seed 1 censored at 300: KM drops to 1/2 at 200,
    # which is the median (the first step where "not yet converged" is at most 0.5).
    assert s["km_median"] == 200.0 and s["converged_by_budget"] == pytest.approx(0.5)
    assert _bench_converge._km_text(s).startswith("200 [")
    never = [dict(r, success_rate=0.0) for r in rows]
    assert _bench_converge._km_text(_bench_converge.summarize(never, 0.9)) == "> 300"
    # The threshold is inclusive, as in the experiment reports.
    assert _bench_converge.summarize(rows, 0.89)["converged"] == 2


def test_trace_cost_counts_one_pass_per_batching_of_a_loop_body():
    """A scan whose carry starts unbatched is batched twice under vmap (JAX's fixpoint);
    the same scan with its carry tied to the batched input, once."""
    import jax
    import jax.numpy as jnp

    from mjxreward.bench.trace import trace_cost
    from mjxreward.runner.rollout import tied_to_key

    def scan_sum(key, start):
        x = jax.random.uniform(key)
        return jax.lax.scan(lambda c, _: (c + x, None), start, None, length=3)[0]

    keys = jax.ShapeDtypeStruct((4, 2), jnp.uint32)
    _, untied = trace_cost(jax.vmap(lambda k: scan_sum(k, jnp.zeros(()))), keys)
    _, tied = trace_cost(jax.vmap(lambda k: scan_sum(k, tied_to_key(k, jnp.zeros(())))), keys)
    assert (untied, tied) == (2, 1)
