"""Per-query planner records: OMPL's benchmark log format, read back and by OMPL's parser."""

import math
import pathlib
import sqlite3

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mjxreward.bench.records import (QueryRecord, by_difficulty, paired, paired_lengths, read_log, success_by_time,
                                     summarize, write_log)
from mjxreward.bench.tables import tables
from mjxreward.planners import ompl_adapter
from mjxreward.stats import clopper_pearson

RECS = [
    QueryRecord("ompl-tuned", 0, 1, True, 0.5, 1.25, 2.0, 0.01),
    QueryRecord("ompl-tuned", 1, 2, False, 1.0, reason="no path within 1.0 s"),
    QueryRecord("ompl-tuned", 2, 3, True, 0.25, 0.75, 1.0, 0.002),
    QueryRecord("policy", 0, 1, True, 0.005, 0.6, 1.5, 0.02),
    QueryRecord("policy", 1, 2, True, 0.007, 0.5, 1.2, 0.03),
    QueryRecord("policy", 2, 3, False, 0.006, reason="collided"),
]


def _same(a, b):
    return all(x == y or (isinstance(x, float) and math.isnan(x) and math.isnan(y)) for x, y in zip(a, b))


def test_a_log_reads_back_record_for_record(tmp_path):
    f = tmp_path / "b.log"
    write_log(f, RECS, "demo", 1.0, 3, "the command\nthe layouts", properties={"layouts": 3})
    back = read_log(f)
    assert len(back) == len(RECS) and all(_same(a, b) for a, b in zip(back, RECS))


@pytest.mark.skipif(not ompl_adapter.available(),
                    reason='OMPL is an optional extra (its wheel ships the parser): pip install -e ".[planners]"')
def test_ompl_s_own_parser_reads_the_log(tmp_path):
    """The independent route: ``ompl_benchmark_statistics``'s reader (shipped in the ompl
    wheel) loads the log into the SQLite database Planner Arena shows."""
    from ompl import _benchmark_statistics as bs

    f, db = tmp_path / "b.log", tmp_path / "b.db"
    write_log(f, RECS, "demo", 1.0, 3, "the command", properties={"layouts": 3, "time_limit": 1.0},
              settings={"ompl-tuned": {"margin": 0.005}})
    bs.readBenchmarkLog(str(db), [str(f)], False)
    c = sqlite3.connect(db)
    exp = c.execute("SELECT name, timelimit, seed, runcount, layouts, time_limit FROM experiments").fetchall()
    assert exp == [("demo", 1.0, "3", 3, 3, 1.0)]
    rows = c.execute("SELECT p.name, r.layout, r.obstacles, r.solved, r.time, r.ee_path_length, e.description "
                     "FROM runs r JOIN plannerConfigs p ON r.plannerid = p.id "
                     "JOIN enums e ON e.name = 'reason' AND e.value = r.reason ORDER BY r.id").fetchall()
    assert rows == [("ompl-tuned", 0, 1, 1, 0.5, 1.25, "solved"),
                    ("ompl-tuned", 1, 2, 0, 1.0, None, "no path within 1.0 s"),
                    ("ompl-tuned", 2, 3, 1, 0.25, 0.75, "solved"),
                    ("policy", 0, 1, 1, 0.005, 0.6, "solved"),
                    ("policy", 1, 2, 1, 0.007, 0.5, "solved"),
                    ("policy", 2, 3, 0, 0.006, None, "collided")]
    assert c.execute("SELECT settings FROM plannerConfigs WHERE name = 'ompl-tuned'").fetchone()[0] \
        == "margin = 0.005\n;"


def test_tables_from_records_by_hand():
    f = summarize(RECS)
    # OMPL: 2 of 3 solved; paths 1.25 and 0.75 -> median 1.0; times 0.25, 0.5, 1.0 ->
    # median 0.5, p95 = 0.5 + 0.9 * (1.0 - 0.5) = 0.95 (linear interpolation).
    assert f["ompl-tuned"] == {"queries": 3, "success": pytest.approx(2 / 3), "ee_path_median": 1.0,
                               "time_median": 0.5, "time_p95": pytest.approx(0.95),
                               "duration_median": None, "jerk_median": None}  # not measured in RECS
    # Layout 0 both; layout 1 only the policy; layout 2 only OMPL: 1 discordant each way,
    # so McNemar's exact p is 1.
    assert paired(RECS, "ompl-tuned", "policy") == {"layouts": 3, "both": 1, "only_a": 1, "only_b": 1,
                                                    "neither": 0, "mcnemar_p": 1.0}


def test_paired_path_lengths_by_hand():
    """Only layouts both solved count; the Wilcoxon p of differences 1, 2, 3 (all of one
    sign, no ties) is the exact 2 / 2**3; identical paths give no p at all."""
    rec = lambda p, i, ok, ee: QueryRecord(p, i, 1, ok, 0.1, ee_path_length=ee)  # noqa: E731
    rs = [rec("a", i, True, x) for i, x in enumerate([2.0, 3.0, 4.0, 9.0])]
    rs += [rec("b", i, i < 3, x) for i, x in enumerate([1.0, 1.0, 1.0, 1.0])]
    r = paired_lengths(rs, "a", "b", "ee_path_length")
    assert (r["layouts"], r["a_longer"], r["a_shorter"], r["equal"]) == (3, 3, 0, 0)
    assert r["a_median"] == 3.0 and r["b_median"] == 1.0 and r["ratio_median"] == 3.0
    assert r["wilcoxon_p"] == pytest.approx(2 / 2**3)
    same = paired_lengths([rec("a", 0, True, 1.0), rec("b", 0, True, 1.0)], "a", "b", "ee_path_length")
    assert same["equal"] == 1 and same["wilcoxon_p"] is None
    # A query that starts in its goal has a zero-length path: two zeros are a ratio of 1,
    # a zero against a path is infinite; ratios 1, inf, 2 have the median 2.
    with np.errstate(all="raise"):  # no division by zero on the way
        zero = paired_lengths([rec("a", 0, True, 0.0), rec("b", 0, True, 0.0), rec("a", 1, True, 0.5),
                               rec("b", 1, True, 0.0), rec("a", 2, True, 2.0), rec("b", 2, True, 1.0)],
                              "a", "b", "ee_path_length")
    assert zero["ratio_median"] == 2.0 and zero["equal"] == 1


def test_success_by_wall_time_by_hand():
    """A query counts from its own charged time: solved at 0.3 s, it is not solved within
    0.2 s; an unsolved query never counts. 1 of 3 within 0.1 s has the exact interval
    [0.0084, 0.906] (the beta quantiles, worked out with scipy.stats.beta apart)."""
    from scipy.stats import beta

    rs = [QueryRecord("p", 0, 1, True, 0.05), QueryRecord("p", 1, 1, True, 0.3),
          QueryRecord("p", 2, 1, False, 0.01)]
    rows = success_by_time(rs, [0.1, 0.2, 1.0])["p"]
    assert [(t, k, n) for t, k, n, _, _ in rows] == [(0.1, 1, 3), (0.2, 1, 3), (1.0, 2, 3)]
    lo, hi = rows[0][4]
    assert lo == pytest.approx(beta.ppf(0.025, 1, 3)) and hi == pytest.approx(beta.ppf(0.975, 2, 2))
    assert rows[2][3] == pytest.approx(2 / 3)


def test_bad_names_are_refused(tmp_path):
    with pytest.raises(ValueError, match=r"experiment must be one word, got 'two words'"):
        write_log(tmp_path / "x.log", RECS, "two words", 1.0, 0, "")
    with pytest.raises(ValueError, match=r"identifiers / one line, got \['time limit'\]"):
        write_log(tmp_path / "x.log", RECS, "x", 1.0, 0, "", properties={"time limit": 1.0})


reasons = st.sampled_from(["", "collided", "no path within 1.0 s", "a; b", "x|y"])
record = st.builds(
    QueryRecord, st.sampled_from(["a", "ompl-tuned", "hybrid"]), st.integers(0, 3000), st.integers(1, 3),
    st.booleans(), st.floats(0, 10, allow_nan=False), st.floats(0, 5) | st.just(math.nan),
    st.floats(0, 50) | st.just(math.nan), st.floats(-1, 1) | st.just(math.nan), reasons)


@settings(max_examples=50, deadline=None)
@given(st.lists(record, max_size=12))
def test_any_records_read_back(tmp_path_factory, recs):
    f = tmp_path_factory.mktemp("r") / "b.log"
    write_log(f, recs, "p", 1.0, 0, "setup")
    back = read_log(f)
    # Read back grouped by planner, each planner's records in their order.
    want = [r for p in dict.fromkeys(r.planner for r in recs) for r in recs if r.planner == p]
    want = [r._replace(reason=r.reason.replace("|", "/")) for r in want]
    assert len(back) == len(want) and all(_same(a, b) for a, b in zip(back, want))
    assert np.isfinite([r.time for r in back]).all()


def test_layouts_labelled_by_difficulty_by_hand():
    """Layouts 0 and 1 are straight (the joint line solves them), 2 and 3 need search; a
    planner that solves 0, 2 scores 1 of 2 on each; layout 3 is solved by no one. A log
    without the straight-line baseline cannot label its layouts."""
    rec = lambda p, i, ok: QueryRecord(p, i, 1, ok, 0.1)  # noqa: E731
    rs = [rec("joint-line", i, i < 2) for i in range(4)] + [rec("rrt", i, i in (0, 2)) for i in range(4)]
    d = by_difficulty(rs)
    assert (d["layouts"], d["straight"], d["search"], d["unsolved_by_all"]) == (4, 2, 2, [3])
    assert d["planners"]["rrt"] == {"straight": (1, 2), "search": (1, 2)}
    assert d["planners"]["joint-line"] == {"straight": (2, 2), "search": (0, 2)}
    with pytest.raises(ValueError, match="no records of 'joint-line'"):
        by_difficulty([rec("rrt", 0, True)])


def test_success_by_a_per_layout_number_counts_each_layout_in_one_bin():
    """Hand-worked: layouts 0-5 with values 0.0, 0.1, 0.3, 0.6, 0.9 (the top edge: in the
    last bin), NaN (left out), and 1.2 (outside: left out); two planners."""
    from mjxreward.bench.records import best_clearance, by_feature

    values = {0: 0.0, 1: 0.1, 2: 0.3, 3: 0.6, 4: 0.9, 5: float("nan"), 6: 1.2}
    a = [QueryRecord("a", i, 1, ok, 0.1, clearance=c)
         for i, ok, c in [(0, True, 0.01), (1, False, np.nan), (2, True, 0.03), (3, True, 0.02),
                          (4, False, np.nan), (5, True, 0.04), (6, True, 0.05)]]
    b = [QueryRecord("b", i, 1, i % 2 == 0, 0.2, clearance=0.02 if i % 2 == 0 else np.nan)
         for i in range(7)]
    d = by_feature(a + b, values, [0.0, 0.3, 0.9])
    # [0, 0.3): layouts 0, 1; [0.3, 0.9]: layouts 2, 3, 4.
    assert d["bins"] == [(0.0, 0.3, 2), (0.3, 0.9, 3)]
    assert d["planners"] == {"a": [(1, 2), (2, 3)], "b": [(1, 2), (2, 3)]}
    # The best path's clearance: the larger of the solved paths', none for layout 1.
    assert best_clearance(a + b) == {0: 0.02, 2: 0.03, 3: 0.02, 4: 0.02, 5: 0.04, 6: 0.05}
    with pytest.raises(ValueError, match=r"edges must be at least two increasing numbers, got \[0.3, 0.3\]"):
        by_feature(a, values, [0.3, 0.3])


def test_a_log_of_before_the_execution_figures_reads_with_them_unset():
    """A published log of eight properties (written before duration and jerk existed)
    reads back by its own property names: every other field as written, these NaN."""
    log = (pathlib.Path(__file__).resolve().parents[1] / "results" / "planner" / "range_tuning"
           / "range_0.5.log")
    assert "squared jerk" not in log.read_text()
    recs = read_log(log)
    assert len(recs) == 300 and any(r.solved for r in recs)
    assert all(math.isnan(r.duration) and math.isnan(r.jerk) for r in recs)
    assert summarize(recs)[recs[0].planner]["jerk_median"] is None


def test_bench_tables_rebuilds_the_tables_from_logs(tmp_path, capsys):
    """``mjxreward bench tables`` reads the logs alone: its rows equal the records' own
    figures, its interval the exact one (3 of 4: the upper end is 0.975 ** (1 / 4) by hand,
    the Beta(4, 1) quantile), and a planner in two logs keeps one row per log."""
    from mjxreward import cli

    one, two = tmp_path / "one.log", tmp_path / "two.log"
    write_log(one, RECS, "demo", 1.0, 0, "one")
    write_log(two, [r for r in RECS if r.planner == "policy"], "demo", 1.0, 1, "two")
    cli.main(["bench", "tables", str(one), str(two)])
    out = capsys.readouterr().out
    row = next(line for line in out.splitlines() if line.startswith("| ompl-tuned |"))
    lo, hi = clopper_pearson(2, 3)
    assert f"2/3 0.667 [{lo:.3f}, {hi:.3f}]" in row and "| 1.000 / 0.000 / 1.000 |" in row
    assert "| 1.000 | 0.500 / 0.950 |" in row  # hand path median, time median / p95 (by hand above)
    assert "| policy (one) |" in out and "| policy (two) |" in out
    assert "| ompl-tuned vs policy (one) | 3 | 1 / 1 / 0 | 1 |" in out
    assert round(0.975 ** 0.25, 3) == 0.994 and "[0.194, 0.994]" in tables(
        [QueryRecord("a", i, 1, ok, 0.1) for i, ok in enumerate([1, 1, 0, 1])])
    with pytest.raises(SystemExit) as e:
        cli.main(["bench", "tables", str(tmp_path / "missing.log")])
    assert e.value.code == 2 and "no such log" in capsys.readouterr().err


def test_the_published_comparison_is_the_tables_of_its_logs():
    """Every success cell of the READMEs of results/planner/heldout_policy and
    heldout_canonical (count, share and exact interval) is a cell that `bench tables`
    prints from a log of that folder."""
    import re

    planner = pathlib.Path(__file__).resolve().parents[1] / "results" / "planner"
    for name in ("heldout_policy", "heldout_canonical"):
        folder = planner / name
        logs = sorted(folder.glob("*.log"))
        if name == "heldout_canonical":  # its README sets the older runs beside it
            logs += [planner / "heldout_fair" / "heldout_region_1s.log",
                     planner / "heldout_mplib" / "heldout_mplib_1s.log"]
        printed = "\n".join(tables(read_log(log)) for log in logs)
        text = (folder / "README.md").read_text().replace("**", "")  # bold cells count too
        cells = re.findall(r"\d+/3000 \d\.\d{3} \[\d\.\d{3}, \d\.\d{3}\]", text)
        assert len(cells) >= 6 and all(c in printed for c in cells), (name, [c for c in cells if c not in printed])
