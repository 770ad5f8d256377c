"""Claim verdicts (study/read/verdicts.py, study/read/claims.py, study/read/claim_verdicts.py): the paper's
words held to its LaTeX, the rule on hand-made matrices, the verdicts following the simulate executor's plant profiles on the real grids
(drawn as arrays, study/launch/calibration.py), a small null calibration with its measured rates printed, and
the database path through the command line with unfinished runs."""

from __future__ import annotations

import csv

import numpy as np
import pytest
from click.testing import CliRunner

import study.launch.launcher  # noqa: F401 - submitit binds its log handlers to the streams it is imported under
from study import results
from study.cli import cli, register_commands
from study.grid import load_grid
from study.launch import calibration
from study.launch.rehearsal import rehearsal_overrides, simulate_grids
from study.read import claim_verdicts, claims, verdicts
from study.store import Store
from tests.conftest import ROOT
from tests.study.reports.test_site import TEX

GRIDS = ROOT / "grids"


@pytest.mark.skipif(not TEX.exists(), reason=f"the paper's LaTeX is not at {TEX}")
def test_claim_words_are_the_papers_word_for_word():
    tex = " ".join(TEX.read_text().split())
    with open(claims.WORDS, newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    assert {r["claim"] for r in rows} == set(claims.CLAIMS)
    for row in rows:
        assert " ".join(row["words"].split()) in tex, row["claim"]
        assert "\\" not in claims.CLAIMS[row["claim"]].words, row["claim"]  # printed as plain text


def test_each_claim_rests_on_the_cells_its_figure_draws():
    """The claims (read stage) and the figures (reports) share one declaration of the cells, in
    study/read/paper_cells.py: a claim is judged on exactly the runs its figure draws."""
    from study.reports.catalogue import lookup

    for claim in claims.CLAIMS.values():
        assert claim.draws == lookup(claim.figure).draws, claim.key


def _cells(rng, means: dict[str, float], runs: int = 10, tasks: int = 3, sd: float = 0.05) -> dict:
    return {name: m + sd * rng.standard_normal((runs, tasks)) for name, m in means.items()}


def test_the_rule_on_hand_made_matrices():
    rng = np.random.default_rng(0)
    cells = _cells(rng, {"a": 0.6, "b": 0.4, "c": 0.5, "d": 0.5})
    cells["one"] = cells["a"][:1]  # one run per task: no interval can be drawn
    cells["weak"] = cells["c"] - 0.038  # contradicted alone, not at level / 2 when two parts decide
    parts = [verdicts.Part("up", "a over b", {"a": 1, "b": -1}), verdicts.Part("down", "b over a", {"b": 1, "a": -1}),
             verdicts.Part("same", "c over d", {"c": 1, "d": -1}), verdicts.Part("single", "one over b", {"one": 1, "b": -1}),
             verdicts.Part("gone", "a over nothing", {"a": 1, "absent": -1}),
             verdicts.Part("detail", "a over b", {"a": 1, "b": -1}), verdicts.Part("detail", "b over a", {"b": 1, "a": -1}, True),
             verdicts.Part("two", "a over b", {"a": 1, "b": -1}), verdicts.Part("two", "weak over c", {"weak": 1, "c": -1})]
    by_claim, by_part = verdicts.decide(cells, parts, reps=1000)
    verdict = dict(zip(by_claim.claim, by_claim.verdict, strict=True))
    assert verdict == {"up": verdicts.HOLDS, "down": verdicts.CONTRADICTED, "same": verdicts.UNDECIDED, "single": verdicts.UNDECIDED,
                       "gone": verdicts.MISSING, "detail": verdicts.HOLDS, "two": verdicts.UNDECIDED}
    up = by_part.iloc[0]
    assert up.low < up.effect < up.high and abs(up.relative - up.effect / np.mean(cells["b"])) < 0.02
    weak = by_part[(by_part.claim == "two") & (by_part.part == "weak over c")].iloc[0]
    assert weak.verdict == verdicts.CONTRADICTED  # its part is; the claim (Bonferroni over its two parts) is not
    again, _ = verdicts.decide(cells, parts, reps=1000)
    assert again.equals(by_claim)  # seeded: the same matrices give the same table


@pytest.fixture(scope="module")
def planted():
    """One simulated study of every grid (at the grids' own seeds) per profile, judged."""
    return {name: claim_verdicts.verdicts(calibration.PlantSource(GRIDS, name, 1), reps=1000) for name in
            ("as_paper", "reversed", "null")}


def test_as_paper_every_claim_holds(planted):
    by_claim, _ = planted["as_paper"]
    assert len(by_claim) == len(claims.CLAIMS)
    assert (by_claim.verdict == verdicts.HOLDS).all(), by_claim[["claim", "verdict", "holds", "parts"]].to_string()


def test_reversed_every_directional_claim_is_contradicted(planted):
    by_claim, _ = planted["reversed"]
    assert (by_claim.verdict == verdicts.CONTRADICTED).all(), by_claim[["claim", "verdict"]].to_string()


def test_null_no_claim_holds_or_is_contradicted(planted):
    by_claim, by_part = planted["null"]
    assert (by_claim.verdict == verdicts.UNDECIDED).all(), by_claim[["claim", "verdict"]].to_string()
    assert by_part.runs.gt(0).all() and by_part.needs.eq("").all()


CALIBRATION_SIMS, CALIBRATION_REPS = 300, 300


def binomial_bound(sims: int, level: float, family: int, false_alarm: float = 0.01) -> int:
    """The most wrong verdicts in ``sims`` studies a part (or claim) wrong at exactly ``level`` shows, but
    for ``false_alarm`` of the time over a ``family`` of them (one-sided binomial, Bonferroni): a rule at
    the level fails the check at most 1 time in 100."""
    from scipy import stats

    return int(stats.binom.ppf(1 - false_alarm / family, sims, level))


def test_binomial_bound_fails_a_part_wrong_twice_as_often_as_the_level():
    """What the calibration below can see: at 300 studies and 73 parts the bound is 30 (10%); a part wrong at
    2 x the level exceeds it in 45% of calibrations; the pooled rate (73 parts x 300 studies) fails at any
    1.2 x the level."""
    from scipy import stats

    bound = binomial_bound(CALIBRATION_SIMS, verdicts.LEVEL, 73)
    assert bound == 30 and stats.binom.sf(bound, CALIBRATION_SIMS, 2 * verdicts.LEVEL) > 0.4


def test_null_calibration_wrong_verdicts_at_most_the_level():
    """300 simulated null studies of every grid at once, every claim part (the full size: ``study bench
    verdicts``). Per part and per claim the wrong HOLDS or CONTRADICTED stay within the binomial bound of the
    level; the pooled rate (each study's share of wrong parts, averaged over the independent studies) stays
    within 3 of its standard errors measured over the studies."""
    sims, level = CALIBRATION_SIMS, verdicts.LEVEL
    by_claim, by_part = calibration.wrong_rates(GRIDS, sims, reps=CALIBRATION_REPS)
    per_study = by_part.attrs["per_study"]
    pooled, se = per_study.mean(), per_study.std(ddof=1) / np.sqrt(sims)
    print(f"\nwrong HOLDS or CONTRADICTED under null, {sims} studies, {CALIBRATION_REPS} repetitions, level "
          f"{level}: pooled {pooled:.4f} (se {se:.4f}); per part mean {by_part.wrong.mean():.4f}, max "
          f"{by_part.wrong.max():.3f} ({len(by_part)} parts; bound {binomial_bound(sims, level, len(by_part)) / sims:.3f})")
    print(by_claim.to_string())
    print(by_part.sort_values("wrong", ascending=False).head(10).to_string())
    assert pooled <= level + 3 * se
    assert (by_part.wrong * sims <= binomial_bound(sims, level, len(by_part)) + 1e-9).all(), by_part.to_string()
    assert (by_claim.wrong * sims <= binomial_bound(sims, level, len(by_claim)) + 1e-9).all(), by_claim.to_string()


def test_unfinished_runs_say_how_many_a_claim_still_needs(tmp_path):
    register_commands()
    url = f"sqlite:///{tmp_path / 'claims.db'}"
    path = GRIDS / "scalability.yaml"
    simulate_grids([path], url, tmp_path / "runs", seeds=3, evaluations=1, plant="as_paper")
    Store(url).register(load_grid(path, rehearsal_overrides(path, 4, 1)))  # a fourth seed registered, not run
    assert {r["profile"] for r in results.runs(url, status="done").runtime} == {"as_paper"}  # the executor ran the profile
    table = results.verdicts(url, reps=300)
    row = table.set_index("claim").loc["scalability-quantities"]
    assert row.runs == 6 and row.seeds == 3 and row.excluded == 2 and "status pending 2" in row.needs
    absent = table.set_index("claim").loc["finding-1"]
    assert absent.verdict == verdicts.MISSING and absent.needs == "study hardness not in the database"
    out = CliRunner().invoke(cli, ["report", "claims", "--db", url, "--reps", "300"], catch_exceptions=False)
    assert out.exit_code == 0 and "| scalability-quantities |" in out.output and "| MISSING |" in out.output
    assert "2 runs excluded (status pending 2)" in out.output and out.output.startswith("SIMULATED DATA")
