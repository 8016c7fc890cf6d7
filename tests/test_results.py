"""The published results: each committed report is rebuilt from its committed curves.csv.

``results/<table>/`` holds what ``mjxreward experiment NAME --scale S --publish
results/<table>`` wrote: report.md, curves.csv, provenance.json and figures. Nothing there
is edited by hand, so the report must follow from the curves by today's code.
"""

import json
import math
import pathlib
import re
import shutil

import pytest

from mjxreward import experiments as ex

RESULTS = pathlib.Path(__file__).resolve().parent.parent / "results"
PUBLISHED = sorted(p for p in RESULTS.glob("*") if (p / "report.md").exists())
#: Tables whose spec now asks for cells the published folder does not yet have, each with
#: the reason; the published report still rebuilds from its curves.
RERUNNING = {
}


def test_published_tables_are_found():
    # An empty results/ would make the test below vacuous: say so instead.
    assert PUBLISHED, f"no published table under {RESULTS}"


#: Published tables whose rebuild test also draws the figures: table3 has every kind
#: (learning curves, Kaplan-Meier, the sequence-length sweep). The others rewrite report.md
#: alone (``figures=False``), naming the same figures.
DRAWN = {"table3"}


@pytest.mark.parametrize("table", PUBLISHED, ids=lambda p: p.name)
def test_report_rebuilds_from_its_curves(table, tmp_path):
    prov = json.loads((table / "provenance.json").read_text())
    assert prov["parts"] and all(p["git"]["revision"] for p in prov["parts"])
    for p in prov["parts"]:
        assert p["command"].startswith("mjxreward experiment") and p["wall_seconds"] >= 0
        assert p["wall_seconds"] > 0 or not p["cells_trained"]  # a rebuild-only part: ~0 s
        assert p["machine"]["cores"] and p["versions"]["jax"]
    spec = ex.published_slice(ex.load_spec(prov["experiment"]), prov)  # --only: its slice
    assert set(prov["cells"]) == {ex.cell_name(c) for c in spec.cells()}
    assert all(c["done"] for c in prov["cells"].values())
    differ = []
    for cell in spec.cells():  # each cell trained what its spec's scale says, to the end
        cfg = ex.cell_config(cell, spec.cell_settings(prov["scale"], cell))
        got = prov["cells"][ex.cell_name(cell)]
        if (got["seeds"], got["num_envs"], got["env_steps_per_seed"]) != (
                cfg.seeds, cfg.num_envs, cfg.iterations * cfg.steps_per_iteration):
            differ.append(ex.cell_name(cell))
    # A table whose spec was re-sized for a rerun still under way is the only exception,
    # and only while it is one: the entry must go when the table is republished.
    assert differ == [] if table.name not in RERUNNING else differ, (table.name, differ)
    for name in ("curves.csv", "provenance.json"):
        shutil.copy(table / name, tmp_path / name)
    for cell in (table / "heldout").glob("*/"):  # the held-out scores of a heldout_layouts scale
        shutil.copytree(cell, tmp_path / "heldout" / cell.name)
    drawn = table.name in DRAWN
    rebuilt = ex.rebuild(spec, tmp_path, command="mjxreward experiment --rebuild", figures=drawn).read_text()
    assert rebuilt == (table / "report.md").read_text()
    named = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", rebuilt)
    assert named, table.name  # every published report has figures
    if drawn:  # every figure the report names, drawn from the curves alone
        assert all((tmp_path / name).read_bytes()[:4] == b"\x89PNG" for name in named)
    else:  # the same report, the figures' names included, and nothing drawn
        assert not list(tmp_path.glob("*.png"))
    # The rebuild is recorded, after whatever rebuilds the published provenance lists.
    after = json.loads((tmp_path / "provenance.json").read_text())
    assert after["parts"] == prov["parts"] and len(after["rebuilds"]) == len(prov.get("rebuilds", [])) + 1
    assert after["rebuilds"][-1]["command"] == "mjxreward experiment --rebuild"


def test_sizing_rule_on_table5_under_the_exact_median_ends():
    # train/experiments/table5.toml declares [scales.default.sparse] timesteps = 2,304,000:
    # 1.25 x 3 x 614,400, where 614,400 = X_(9) of the SA scene-A cell (9/10 converged) was
    # the upper end of Greenwood's band at 98.75%, the rule as written on 2026-12-16. With
    # exact ends (2026-12-18) the rule plans 11 sparse seeds (P(X <= 1 | 11) = 12/2048
    # <= 0.625%), which leaves the cell 1.25% - 12/2048 = 0.66%: rank 10 of 10, the censored
    # seed (P(X >= 9) = 11/1024 = 1.07% > 0.66%), so the cell alone no longer sizes a
    # budget: it would need more seeds first.
    from mjxreward.stats import sizing

    spec = ex.load_spec("table5")
    rows, _ = ex.read_curves(RESULTS / "table5" / "curves.csv", spec.cells())
    cell = {"scene": "A", "reward": "sa", "algorithm": "ppo"}
    surv = ex.cell_stats(cell, rows[ex.cell_name(cell)]).survival
    z = sizing.size_baseline(surv, 3.0, cells=2, grid=51_200, resample=False)
    assert (z.c_hi, z.budget, z.seeds) == (math.inf, None, 11)
    assert surv.upper_end(0.0125 - 12 / 2048) == (math.inf, 1 / 1024)
    # The Greenwood-era c_hi is the cell's X_(9), and the declared budget is 3.75x it.
    assert surv.upper_end(0.0125 - 2 ** -10)[0] == 614_400.0
    sparse = spec.cell_settings("default", {**cell, "reward": "sparse"})
    assert sparse["timesteps"] == 2_304_000 == 1.25 * 3 * 614_400

def test_a_rebuild_records_the_tree_as_it_was_before_it_wrote_its_figures(tmp_path, monkeypatch):
    """A rebuild into a tracked folder rewrites figures there: the git state it records is
    read before that, so a rebuild from a clean tree is recorded as clean."""
    from mjxreward.experiments import run as run_mod

    order = []
    monkeypatch.setattr(run_mod, "git_revision", lambda: order.append("git") or {
        "revision": "0123abc", "dirty": False, "untracked": False})
    real = run_mod.rebuild_report
    monkeypatch.setattr(run_mod, "rebuild_report",
                        lambda *a, **k: order.append("report") or real(*a, **k))
    table = RESULTS / "table5"
    for name in ("curves.csv", "provenance.json"):
        shutil.copy(table / name, tmp_path / name)
    prov = json.loads((table / "provenance.json").read_text())
    run_mod.rebuild(ex.published_slice(ex.load_spec(prov["experiment"]), prov), tmp_path,
                    command="mjxreward experiment --rebuild")
    assert order == ["git", "report"]
    last = json.loads((tmp_path / "provenance.json").read_text())["rebuilds"][-1]
    assert last["git"] == {"revision": "0123abc", "dirty": False, "untracked": False}


QUICKSTART = sorted(p for p in RESULTS.glob("quickstart-fresh*") if (p / "summary.txt").exists())


@pytest.mark.parametrize("folder", QUICKSTART, ids=lambda p: p.name)
def test_the_quick_starts_fresh_seed_summaries_rebuild_from_their_curves(folder):
    """Each fresh-seed check's summary.txt (per seed: converged, steps to 0.9, the last
    evaluation; the count with its exact interval) follows from its runs' metrics.jsonl by
    the published script."""
    import subprocess
    import sys

    script = RESULTS / "quickstart-fresh-amd" / "summarize.py"
    p = subprocess.run([sys.executable, str(script), str(folder)], capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]
    assert p.stdout == (folder / "summary.txt").read_text()
    assert len(QUICKSTART) >= 3
