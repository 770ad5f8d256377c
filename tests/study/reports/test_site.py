"""The report's look and its words: titles and captions from the paper (its LaTeX is the source of truth, read
from ../shared), one colour per method in every figure, frames as the paper writes them."""

from __future__ import annotations

import csv
import re

import pytest

from study.read.paper_text import plain_text
from study.reports import style
from study.reports.artifact import CAPTIONS
from study.reports.catalogue import load_all
from tests.conftest import ROOT

TEX = ROOT.parent / "shared" / "paper" / "learning-better-with-less.tex"
ENVIRONMENTS = ("figure", "table", "wrapfigure")


def paper_caption(tex: str, label: str) -> str:
    """The caption of the figure or table environment that holds ``\\label{label}``, whitespace collapsed."""
    pos = tex.index(f"\\label{{{label}}}")
    start = max(tex.rfind(f"\\begin{{{env}", 0, pos) for env in ENVIRONMENTS)
    end = min(e for e in (tex.find(f"\\end{{{env}", pos) for env in ENVIRONMENTS) if e >= 0)
    body = tex[start:end]
    i = body.index("\\caption{") + len("\\caption{")
    depth, j = 1, i
    while depth:
        depth += {"{": 1, "}": -1}.get(body[j], 0)
        j += 1
    return " ".join(body[i:j - 1].replace(f"\\label{{{label}}}", "").split())


@pytest.mark.skipif(not TEX.exists(), reason=f"the paper's LaTeX is not at {TEX}")
def test_captions_are_the_papers_word_for_word():
    tex = TEX.read_text()
    with open(CAPTIONS, newline="") as f:
        rows = list(csv.DictReader(f))
    for row in rows:
        assert row["caption"] == paper_caption(tex, row["label"]), row["label"]
    assert {r["label"] for r in rows} >= {a.label for a in load_all().values() if a.label != "CARLA illustration"}


WIDTH = re.compile(r"\\includegraphics\[width=([0-9.]*)\\(?:linewidth|textwidth)\]")


def paper_width(tex: str, label: str) -> str:
    """The widest row of ``\\includegraphics`` (rows end at ``\\\\``) in the environment of ``label``, as a fraction
    of the text width (the paper is one column: line width = text width); empty for a table."""
    pos = tex.index(f"\\label{{{label}}}")
    start = max(tex.rfind(f"\\begin{{{env}", 0, pos) for env in ENVIRONMENTS)
    end = min(e for e in (tex.find(f"\\end{{{env}", pos) for env in ENVIRONMENTS) if e >= 0)
    rows = [sum(float(w or 1) for w in WIDTH.findall(row)) for row in tex[start:end].split("\\\\")]
    return f"{max(rows):.3g}" if max(rows) else ""


@pytest.mark.skipif(not TEX.exists(), reason=f"the paper's LaTeX is not at {TEX}")
def test_figures_are_drawn_at_the_width_the_paper_prints_them():
    tex = TEX.read_text()
    with open(CAPTIONS, newline="") as f:
        rows = list(csv.DictReader(f))
    assert {r["label"]: r["width"] for r in rows} == {r["label"]: paper_width(tex, r["label"]) for r in rows}
    widths = {a.label: a.paper_width for a in load_all().values()}
    assert widths["Hardness"] == 1.0 and widths["Motivation"] == 0.245 and widths["scalability"] == 0.98
    assert style.print_size(0.98, (1, 3), (4.0, 3.8))[0] == pytest.approx(0.98 * style.TEXT_WIDTH_IN)
    assert style.print_size(0.245, (1, 1), (4.6, 3.4))[0] == style.NARROWEST * style.TEXT_WIDTH_IN  # the floor
    assert style.print_size(1.0, (1, 4), (4.0, 3.2))[1] == style.LOWEST_PANEL_IN  # 1.1 in would be too low


def test_every_artifact_has_a_title_in_words_and_a_plain_caption():
    for art in load_all().values():
        assert art.title and art.title != art.label and ":" not in art.title.split()[0], art.label
        assert art.caption and "\\" not in art.caption and "$" not in art.caption and "~" not in art.caption, art.label


def test_latex_becomes_text():
    assert plain_text(r"after $1.5 \times 10^6$ interactions on \textit{Quadruped Run}~\cite{A}.") == \
        "after 1.5×10^6 interactions on Quadruped Run."
    assert plain_text(r"are in the \Appendix~\ref{x}.") == "are in the appendix."


def test_one_colour_per_method_and_the_papers_order():
    keys = style.order()
    colours = [style.color(k) for k in keys]
    assert len(set(colours)) == len(colours), "two methods share a colour"
    assert style.color("none") == style.WITHOUT_DA_GREY
    assert keys[:4] == ("none", "pad_crop", "rand_pr", "cycling")  # w/o DA, DrQ-v2, Rand PR, CycAug
    assert style.sorted_methods(["cycling", "none", "rotate", "pad_crop"]) == ["none", "pad_crop", "cycling", "rotate"]


@pytest.mark.parametrize(("frames", "text"), [(0, "0"), (250_000, "250k"), (1_000_000, "1M"), (1_500_000, "1.5M"),
                                              (500, "500")])
def test_frames_as_the_paper_writes_them(frames, text):
    assert style.frames(frames) == text
