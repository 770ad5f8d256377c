"""The verdicts on the paper's claims (and on your plugins' ops) as the reports print them: a text table (``study report claims``) and
the report site's panel (:func:`panel_html`). The verdicts: :mod:`study.read.claim_verdicts`."""

from __future__ import annotations

import html
import math
from collections.abc import Mapping

import numpy as np
import pandas as pd

from study.read.claim_verdicts import StoreSource, verdicts
from study.read.user_claims import every_claim
from study.read.verdicts import LEVEL
from study.reports.catalogue import lookup
from study.reports.formats import to_markdown
from study.reports.render import SIMULATED


def _count(column: pd.Series) -> pd.Series:
    """A count column that may hold NaN (a claim with no counted run) as integers, 0 for none."""
    return pd.to_numeric(column, errors="coerce").fillna(0).astype(int)


def _interval(effect: float, low: float, high: float, relative: float = math.nan) -> str:
    if not np.isfinite(effect):
        return "-"
    text = f"{effect:+.3f} [{low:+.3f}, {high:+.3f}]"
    return text + (f" ({relative:+.1%})" if np.isfinite(relative) else "")


def lines(by_claim: pd.DataFrame, by_part: pd.DataFrame | None = None, level: float = LEVEL) -> list[str]:
    """The verdict table as text: one line per claim, then (with ``by_part``) one per part."""
    out = [f"{SIMULATED}: these verdicts rehearse the analysis, they are not findings"] \
        if by_claim.attrs.get("simulated") else []
    out += [f"claim verdicts ({1 - level:.0%} stratified-bootstrap intervals of each IQM contrast, one run one "
           "sample; rule: docs/reports.md, Claim verdicts)"]
    out += [f"adaptive study {study}: {words} (docs/reports.md, Adaptive studies)"
            for study, words in by_claim.attrs.get("adaptive", {}).items()]
    if "by" in by_claim and (by_claim.by == "yours").any():
        out.append("claims yours:STUDY:OP:... are yours, not the paper's: its rules (Table 1, Findings 1 and 3) "
                   "on the ops of your plugins (docs/your-augmentation.md)")
    table = pd.DataFrame({
        "claim": by_claim.claim, "verdict": by_claim.verdict,
        "effect [interval]": [_interval(e, lo, hi) for e, lo, hi in
                              zip(by_claim.effect, by_claim.low, by_claim.high, strict=True)],
        "parts held": [f"{h} of {n}" for h, n in zip(by_claim.holds, by_claim.parts, strict=True)],
        "runs": _count(by_claim.runs), "seeds": _count(by_claim.seeds),
        "excluded / needs": [n or (f"{int(e)} excluded" if e else "") for n, e in
                             zip(by_claim.needs, _count(by_claim.excluded), strict=True)]})
    out.append(to_markdown(table))
    if by_part is not None and len(by_part):
        parts = pd.DataFrame({
            "claim": by_part.claim, "part": by_part.part + np.where(by_part.detail, " (detail)", ""),
            "verdict": by_part.verdict,
            "effect [interval]": [_interval(*r) for r in
                                  zip(by_part.effect, by_part.low, by_part.high, by_part.relative, strict=True)],
            "runs": by_part.runs.fillna(0).astype(int), "seeds": by_part.seeds.fillna(0).astype(int),
            "excluded / needs": by_part.needs.fillna("")})
        out.append(to_markdown(parts))
    return out


PANEL_STYLE = (".verdicts td{white-space:normal}.badge.holds{background:#e3f4e6;color:#1b5e20}"
               ".badge.contradicted{background:#fde7ea;color:#8a0016}.badge.undecided{background:#fff5d6;"
               "color:#6b4e00}.badge.missing{background:#eee;color:#555}")


def panel_html(store, reps: int, seed: int, figures: Mapping[str, str], level: float = LEVEL) -> str:
    """The report site's verdict panel: per claim its title and the paper's words, a verdict badge, the effect
    and interval, the parts held, and a link to the figure it rests on (``figures``: artifact label -> the
    page's link to it; the artifact's section where the page has none); then, in a section of their own, the
    claims on your plugins' ops (:mod:`study.read.user_claims`), each linked to its study's section."""
    source = StoreSource(store)
    claims = {c.key: c for c in every_claim(source)}
    by_claim, _ = verdicts(source, list(claims.values()), level, reps, seed)
    rows = {"paper": [], "yours": []}
    for r in by_claim.itertuples():
        claim = claims[r.claim]
        rows[claim.by].append(_row(r, claim, figures))
    return (_panel(rows["paper"], by_claim.attrs.get("adaptive", {}), level)
            + (_yours(rows["yours"]) if rows["yours"] else ""))


def _e(x) -> str:
    return html.escape(str(x), quote=True)


def _row(r, claim, figures: Mapping[str, str]) -> str:
    """One claim's row; a claim of yours links to its study's section of the site (its ``hardness.png``)."""
    if claim.by == "paper":
        link, figure = figures.get(claim.figure, f"#{lookup(claim.figure).stem}"), claim.figure
    else:
        link, figure = f"#study-{claim.study}", f"{claim.study}: {claim.figure}.png"
    needs = f"<br><span class='behind'>{_e(r.needs)}</span>" if r.needs else ""
    return (f"<tr id='claim-{_e(r.claim)}'><td><b>{_e(claim.title)}</b><br><span class='caption'>"
            f"{_e(claim.words)}</span></td><td><span class='badge {r.verdict.lower()}'>{_e(r.verdict)}</span>"
            f"</td><td>{_e(_interval(r.effect, r.low, r.high))}</td><td>{r.holds} of {r.parts}</td>"
            f"<td>{int(r.runs or 0):,} runs, {int(r.seeds or 0)} seeds{needs}</td>"
            f"<td><a href='{_e(link)}'>{_e(figure)}</a></td></tr>")


def _table(rows: list[str], first: str) -> str:
    head = "".join(f"<th>{h}</th>" for h in (first, "verdict", "effect [95% interval]", "parts held", "behind it",
                                                "figure"))
    return (f"<div class='scroll'><table class='verdicts'><thead><tr>{head}</tr></thead><tbody>{''.join(rows)}"
            "</tbody></table></div>")


def _yours(rows: list[str]) -> str:
    return ("<section class='artifact' id='your-claims'><h2>Your claims: the paper's rules on your ops</h2>"
            "<p class='caption'>Not the paper's claims: the rules of its Table 1 and Findings 1 and 3 applied to "
            "the ops of your plugins, in the studies that run them, decided by the same rule as the paper's "
            "(docs/your-augmentation.md).</p>" + _table(rows, "claim (ours, on your op)") + "</section>")


def _panel(rows: list[str], adaptive: Mapping[str, str], level: float) -> str:
    e = _e
    return (f"<style>{PANEL_STYLE}</style><section class='artifact' id='verdicts'><h2>The paper's claims</h2>"
            f"<p class='caption'>Each claim answered from the data: the IQM contrast it states with its "
            f"{1 - level:.0%} stratified-bootstrap interval (one run one sample); HOLDS when every deciding part's "
            "interval lies on the claimed side, CONTRADICTED when one lies on the other at the Bonferroni level, "
            "else UNDECIDED (docs/reports.md, Claim verdicts).</p>"
            + "".join(f"<p class='caption'>Adaptive study {e(study)}: {e(words)} (docs/reports.md, Adaptive "
                      "studies).</p>" for study, words in adaptive.items())
            + _table(rows, "claim (the paper's words)") + "</section>")
