"""The dress rehearsal: every grid in grids/, simulated (study.job.simulate) through the real recorder, journal and
ingest path, then every artifact of the paper drawn from it. The grids are the one source of truth: each
artifact's declared cells must be met by its study's grid, the runs behind each artifact must be exactly the
grid's runs those cells select, and the planted effects must come out in the numbers the reports print."""

from __future__ import annotations

import json
import re
import warnings
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest
from matplotlib.colors import to_hex
from rliable import metrics

from agent.augment.vocabulary import cell_attributes
from study import results
from study.grid import load_grid
from study.launch.rehearsal import rehearsal_overrides, simulate_grids
from study.read import bootstrap
from study.reports import aggregate, style
from study.reports.build import report_all
from study.reports.catalogue import load_all
from study.reports.iqm import iqm_by
from study.reports.labels import task_title
from study.reports.render import SIMULATED, Context
from study.reports.studies import learning_curves
from study.reports.text_boxes import text_problems
from study.store import Store
from tests.conftest import ROOT
from tests.study.read.test_bootstrap import (
    assert_improvement_within_bootstrap_noise,
    assert_within_bootstrap_noise,
    rliable_estimates,
    rliable_four,
)

GRIDS = sorted((ROOT / "grids").glob("*.yaml"))
NOT_BUILT: set[str] = set()  # studies with artifacts but no grid (their artifacts say "no runs yet"); none now


def grid_attrs(grid) -> pd.DataFrame:
    """The grid's runs as the reports see them: cell attributes of each run's resolved augmentation."""
    rows = [{"run_id": r.run_id, "cell": r.cell_key, "task": r.config.task, **cell_attributes(r.config.augmentation)}
            for r in grid.runs]
    return pd.DataFrame(rows)


def probe_attrs(grid) -> pd.DataFrame:
    specs = grid.probe.augmentations if grid.probe else ()
    return pd.DataFrame([{"cell": json.dumps(s, sort_keys=True), **cell_attributes(s)} for s in specs])


def expected_runs(art, grid, *also) -> set[str]:
    """The grid's runs (and those of the grids of its ``also`` studies) that an artifact's declaration selects."""
    attrs = pd.concat([grid_attrs(g) for g in (grid, *also)], ignore_index=True)
    if art.every_run or not art.draws:
        return set(attrs.run_id)
    keep = pd.Series(False, index=attrs.index)
    for cells in art.draws:
        keep |= cells.mask(attrs)
    return set(attrs.run_id[keep])


@pytest.fixture(scope="module")
def grids():
    return {g.name: g for g in (load_grid(p) for p in GRIDS)}


def test_every_artifact_declares_cells_its_grid_provides(grids):
    """A grid and a figure cannot disagree: each artifact's study has a grid, and the grid has every cell
    (and probe augmentation) the artifact declares, as many as it needs."""
    for art in load_all().values():
        if art.study is None or art.study in NOT_BUILT:
            continue
        assert art.study in grids, f"{art.label}: no grid for study {art.study!r}"
        grid = grids[art.study]
        assert art.draws or art.every_run, f"{art.label}: declares no cells"
        attrs = pd.concat([grid_attrs(g) for g in (grid, *[grids[a] for a in art.also])], ignore_index=True)
        problems = [p for cells in art.draws if (p := cells.unmet(attrs))]
        problems += [p for cells in art.probes if (p := cells.unmet(probe_attrs(grid)))]
        assert not problems, f"{art.label} vs {grid.path}: " + "; ".join(problems)


@pytest.fixture(scope="module")
def rehearsal(tmp_path_factory, grids):
    """Every grid simulated (2 seeds, about 2 evaluations per run) and every artifact drawn."""
    root = tmp_path_factory.mktemp("rehearsal")
    url = f"sqlite:///{root / 'study.db'}"
    simulate_grids(GRIDS, url, root / "runs", seeds=2, evaluations=2)
    ctx = Context(Store(url), reps=200, check_text=True)  # each figure's texts, measured where it is drawn
    aggregate.write(ctx, "motivation", root / "reports" / "motivation")  # the site links it (its own command)
    done = report_all(ctx, str(root / "reports"), "test", jobs=2)  # study report paper
    assert not done.empty and set(done.own) == {"fidelity", "micro"}  # the grids no paper artifact draws
    small = {p.stem: load_grid(p, rehearsal_overrides(p, 2, 2)) for p in GRIDS}  # the grids as simulated
    return url, ctx, {o.artifact.label: o for o in done.outcomes}, small, root / "reports"


def test_every_artifact_has_exactly_the_runs_its_grid_defines(rehearsal):
    _, _, outcomes, small, _ = rehearsal
    for label, o in outcomes.items():
        art = o.artifact
        if art.study is None or art.study in NOT_BUILT:
            assert art.study is None or not o.has_data, label
            continue
        assert o.has_data and o.simulated, f"{label}: no data"
        assert set(o.run_ids) == expected_runs(art, small[art.study], *[small[a] for a in art.also]), label


def test_the_index_says_the_data_are_simulated(rehearsal):
    *_, out = rehearsal
    index = (out / "index.md").read_text()
    assert SIMULATED in index and SIMULATED in (out / "index.html").read_text()
    assert "| Hardness | figure | hardness | 1 | ok | simulated | 186 | 2 |" in index


def _iqm(ctx, study: str, by: list[str]) -> pd.DataFrame:
    data = ctx.data(study)
    return iqm_by(ctx, data, by, data.runs.op != "none")


def test_planted_hardness_lowers_every_operation(rehearsal):
    _, ctx, *_ = rehearsal
    res = _iqm(ctx, "hardness", ["op", "diversity", "strength"])
    assert res.groupby(["op", "diversity"]).size().eq(5).all() and len(res) == 30
    for key, g in res.groupby(["op", "diversity"]):
        assert g.sort_values("strength").iqm.is_monotonic_decreasing, key
    baseline = iqm_by(ctx, ctx.data("hardness"), ["op"], ctx.data("hardness").runs.op == "none")
    assert baseline.iqm.item() < res.iqm.min()  # the gray line: w/o DA, below every DA at this budget


def test_the_estimator_agrees_with_rliable_on_the_simulated_hardness_grid(rehearsal):
    """Real score matrices of a paper grid (31 cells x 3 tasks, 20 final episodes per task): every cell's four
    points are rliable's to the last bit; intervals and a probability of improvement within bootstrap noise of
    rliable's own get_interval_estimates (three cells: rliable's per-repetition loop is the cost)."""
    _, ctx, *_ = rehearsal
    scores, keys, left_out = aggregate.score_matrices(ctx, "hardness")
    assert len(scores) == 31 and not left_out and all(m.shape == (20, 3) for m in scores.values())
    est = bootstrap.aggregate_intervals(scores, 2000)
    for cell, m in scores.items():
        np.testing.assert_array_equal(est[cell][0], rliable_four(m), err_msg=cell)
    base = next(cell for cell, k in keys.items() if k == "none")
    some = sorted(set(scores) - {base})[:2]
    assert_within_bootstrap_noise({c: scores[c] for c in [base, *some]}, reps=2000)
    x, y = scores[some[0]], scores[base]
    (point,), ((low,), (high,)) = (a["xy"] for a in rliable_estimates(
        {"xy": (x, y)}, lambda a, b: np.array([metrics.probability_of_improvement(a, b)]), 1000))
    assert_improvement_within_bootstrap_noise(x, y, point, low, high, 1000)


def test_planted_spatial_diversity_raises_every_operation(rehearsal):
    _, ctx, *_ = rehearsal
    res = _iqm(ctx, "spatial", ["op", "strength", "diversity"])
    for key, g in res.groupby(["op", "strength"]):
        assert g.sort_values("diversity").iqm.is_monotonic_increasing, key


def _drawn_panels(ctx, label: str):
    """The artifact ``label`` drawn on fresh axes: its axes array (closed by the caller's figure)."""
    import matplotlib.pyplot as plt

    art = load_all()[label]
    fig, axes = plt.subplots(*art.grid, squeeze=False)
    ctx.current = art
    assert art.func(ctx, axes)
    return fig, axes


def test_the_strength_figures_draw_both_spatial_diversities(rehearsal):
    """Finding 2's qualifier ("particularly when the individual DA's spatial diversity is constrained") can be
    read off: each op's panel of the main figure has a line per Spatial D (inf and 4) and the gray w/o DA line,
    and the appendix figure has one row per op x D, as the hardness figures, each with its five strength ranges."""
    import matplotlib.pyplot as plt

    _, ctx, *_ = rehearsal
    fig, axes = _drawn_panels(ctx, "Strength Diversity")
    for ax, op in zip(axes.flat, ("pad_resize_hd", "crop_shift_hd", "translate_hd"), strict=True):
        lines = {line.get_gid(): line for line in ax.get_lines()}
        assert set(lines) == {f"{op} D=∞", f"{op} D=4", "none"}, (op, set(lines))
        assert all(len(lines[f"{op} D={d}"].get_xdata()) == 5 for d in ("∞", "4"))  # the five ranges
    plt.close(fig)
    fig, axes = _drawn_panels(ctx, "fig:strength_diversity")
    rows = [axes[r, 0].title.get_gid() for r in range(6)]
    assert rows == [f"{op} D={d}" for op in ("pad_resize_hd", "crop_shift_hd", "translate_hd") for d in ("∞", "4")]
    for r in range(6):
        assert len(axes[r, 0].get_lines()) == 5 and len(axes[r, 1].get_lines()) == 1  # curves per range; IQM line
        assert axes[r, 1].get_lines()[0].get_xdata().tolist() == [0, 4, 8, 12, 16]  # hi - lo of the five ranges
    plt.close(fig)


def test_planted_best_method_wins_table1_and_the_api_agrees(rehearsal):
    url, _, outcomes, _, out = rehearsal
    table = pd.read_csv(out / "dm_control_results.csv")
    ours = table[(table.source == "ours") & (table.task != "Average score")]
    assert ours.task.nunique() == 12
    best = ours.loc[ours.groupby("task")["mean"].idxmax()]
    assert set(best.method) == {"CycAug"}
    # the opt-in w/o DA column: drawn from the dmc_without_da study, whose runs the rehearsal simulated
    assert set(ours.method) == {"w/o DA", "DrQ-V2", "Rand PR", "CycAug"}
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # every simulated run counts: nothing to announce
        finals = results.final_returns(url, study=["dmc", "dmc_without_da"])
    finals["method"] = finals.cell.map({"base": "w/o DA", "augmentation=pad_crop": "DrQ-V2",
                                        "augmentation=rand_pr": "Rand PR"}).fillna("CycAug")
    api = finals.assign(task=finals.task.map(task_title)).groupby(["task", "method"])["score"].mean()
    report = ours.set_index(["task", "method"])["mean"]
    assert np.allclose(api.sort_index().to_numpy(), report.sort_index().to_numpy())
    scores = results.final_scores(url, study="dmc", protocol="runs")
    assert all(m.shape == (2, 12) and np.isfinite(m).all() for m in scores.values())


def test_list_and_the_figures_agree_on_the_runs_behind_each_artifact(rehearsal):
    from study.reports.build import listing

    _, ctx, outcomes, _, _ = rehearsal
    table = listing(ctx, [o.artifact for o in outcomes.values()]).set_index("artifact")
    for label, o in outcomes.items():
        if o.study:
            assert table.loc[label, "runs (counted/all)"] == f"{o.runs}/{o.runs}", label


def test_figures_print_at_the_papers_widths(rehearsal):
    """Each figure's PDF is as wide as the paper prints it (its page, of bounding box and padding, within a few
    percent): ``\\includegraphics[width=...]`` then sets its text at the sizes it was drawn with."""
    _, _, outcomes, _, out = rehearsal
    for label, o in outcomes.items():
        art = o.artifact
        if art.kind != "figure":
            continue
        pdf = (out / f"{art.stem}.pdf").read_bytes()
        width = float(re.search(rb"/MediaBox \[\s*[\d.]+ [\d.]+ ([\d.]+) [\d.]+", pdf).group(1)) / 72  # inches
        drawn = style.print_size(art.paper_width, art.grid, art.panel)[0]
        assert 0.8 * drawn <= width <= 1.06 * drawn, f"{label}: {width:.2f} in, drawn at {drawn:.2f} in"


def test_the_site_reads_well_in_a_real_browser(rehearsal):
    """index.html of every artifact, opened from file:// in headless Chromium: every image loads, no text runs
    past its box or the page, the console is clean, and the banner says the data are simulated. The
    screenshot is kept beside the report (screenshots/index.png)."""
    from browser import check_page

    *_, out = rehearsal
    problems = check_page(out / "index.html", out / "screenshots" / "index.png")
    assert problems == [], problems
    page = (out / "index.html").read_text()
    assert "<p class='banner simulated' id='simulated'>" in page and SIMULATED in page
    assert (out / "screenshots" / "index.png").stat().st_size > 10_000
    for art in load_all().values():  # each artifact: its title, its caption, a link to its figure
        assert f"id='{art.stem}'" in page and art.title in page, art.label
        if art.kind == "figure":
            assert f"<a href='{art.stem}.png'" in page, art.label
    assert "<img src='motivation/aggregate.png'" in page  # the aggregate figure a study has, linked (and loaded)
    assert "not drawn yet: <code>study report aggregate hardness --out" in page  # the command for the others


def test_the_browser_check_fails_on_a_broken_image_and_overflowing_text(rehearsal, tmp_path):
    import shutil

    from browser import check_page

    *_, out = rehearsal
    site = tmp_path / "site"
    shutil.copytree(out, site)
    (site / "hardness.png").unlink()
    problems = check_page(site / "index.html")
    assert "image did not load: hardness.png" in problems and any("ERR_FILE_NOT_FOUND" in p for p in problems)
    page = site / "index.html"
    page.write_text(page.read_text().replace("<h1>Report</h1>", "<h1>Report</h1><p style='white-space:nowrap'>"
                                              + "unbreakable " * 300 + "</p>"))
    found = check_page(page)
    assert "the page is wider than the window" in " ".join(found) and "text overflows its <header>" in " ".join(found)


def test_the_site_opens_with_a_verdict_panel_whose_links_resolve(rehearsal):
    """Headless Chromium: the panel comes before the artifacts, a drawn badge per claim saying its verdict, and
    every link leads to a figure file beside the page or to a section on it; the API gives the same verdicts."""
    from urllib.parse import unquote, urlparse

    from browser import panel_contents

    from study.read import claims

    url, _, _, _, out = rehearsal
    page = (out / "index.html").read_text()
    assert page.index("id='verdicts'") < page.index("<nav>")
    badges, links = panel_contents(out / "index.html", "verdicts")
    by_claim = results.verdicts(url, reps=200)
    assert [text for _, text, _ in badges] == list(by_claim.verdict) and len(badges) == len(claims.CLAIMS)
    assert all(cls == f"badge {text.lower()}" and drawn for cls, text, drawn in badges)
    assert len(links) == len(claims.CLAIMS)
    for href, anchor in links:
        target = urlparse(href)
        assert anchor is True or (anchor is None and Path(unquote(target.path)).is_file()), href
    assert (by_claim.verdict != "MISSING").all(), by_claim[["claim", "verdict", "needs"]].to_string()


def test_no_figure_puts_text_on_text_or_outside_itself(rehearsal):
    """Every figure of the paper as ``study report paper`` drew it from the simulated grids, the learning curves
    and the fidelity figure of the studies no artifact draws, and the aggregate figure: no title, axis or tick
    label, text or legend overlaps another or leaves the figure (window extents after drawing, at the dpi it was
    laid out at)."""
    _, ctx, outcomes, _, out = rehearsal
    figures = [o for o in outcomes.values() if o.artifact.kind == "figure"]
    assert len(figures) == sum(a.kind == "figure" for a in load_all().values())
    problems = [f"{o.artifact.label}: {p}" for o in figures for p in o.text_problems]
    others = {Path(path).relative_to(out).as_posix() for path in ctx.text_found}
    assert {"micro/learning_curves", "fidelity/learning_curves", "fidelity/fidelity",
            "motivation/aggregate"} <= others, others
    problems += [f"{path}: {p}" for path, found in ctx.text_found.items() for p in found]
    assert problems == [], "\n".join(problems)


def test_a_studys_learning_curves_take_the_method_colours(rehearsal):
    """The per-study figure has the look of every other: w/o DA grey, PadCrop its colour, w/o DA first in the
    legend (not two shades of one hue by cell)."""
    _, ctx, *_ = rehearsal
    fig = learning_curves(ctx.data("micro"))
    drawn = {line.get_gid(): to_hex(line.get_color()) for ax in fig.axes for line in ax.lines}
    assert drawn == {"none": style.WITHOUT_DA_GREY, "pad_crop": style.color("pad_crop")}
    first = fig.legends[0].legend_handles[0]
    assert to_hex(first.get_color()) == style.WITHOUT_DA_GREY
    plt.close(fig)


def test_the_text_check_finds_text_on_text_and_text_outside_the_figure():
    fig, ax = plt.subplots(figsize=(3, 2))
    ax.plot([0, 1], label="one")
    ax.plot([1, 0], label="two")
    ax.set_xlabel("environment frames")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=2)  # on the x label
    ax.set_xticks([0.5, 0.51], ["1", "2"])  # ticks run together
    fig.text(0.5, 1.0, "above", va="bottom")
    problems = text_problems(fig)
    assert any("'environment frames' overlaps" in p and "legend" in p for p in problems), problems
    assert any("x tick '1' overlaps" in p and "x tick '2'" in p for p in problems), problems
    assert "figure text 'above' leaves the figure" in problems
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(3, 2))
    ax.plot([0, 1])
    ax.set(title="a title", xlabel="x", ylabel="y")
    fig.tight_layout()
    assert text_problems(fig) == []
    plt.close(fig)
