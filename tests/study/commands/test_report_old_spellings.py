"""The spellings of ``study report`` from before its subcommands (study/commands/report_old.py): each writes the
same files and prints the same lines as its new spelling, plus one notice on stderr naming the new spelling."""

from __future__ import annotations

from pathlib import Path

import pytest

from study.cli import cli
from tests.study.reports.test_reports import micro_db, runner  # noqa: F401 - the fixtures: the micro database, the CLI

TEXT = (".csv", ".md", ".tex", ".html", ".json")
SPELLINGS = [  # old, new (OUT: a folder of the test's): each mode, with options it never read, dropped as before
    (["--study", "micro", "--out", "OUT", "--reps", "100", "--jobs", "1"],
     ["study", "micro", "--out", "OUT", "--reps", "100"]),
    (["--study", "micro", "--compare", "augmentation=pad_crop", "augmentation=none", "--out", "OUT", "--reps",
      "100"],
     ["compare", "micro", "augmentation=pad_crop", "augmentation=none", "--out", "OUT", "--reps", "100"]),
    (["--aggregate", "--study", "micro", "--out", "OUT", "--reps", "100", "--level", "0.1"],
     ["aggregate", "micro", "--out", "OUT", "--reps", "100"]),
    (["--figure", "Motivation", "--study", "micro", "--out", "OUT", "--jobs", "1"],
     ["paper", "--figure", "Motivation", "--study", "micro", "--out", "OUT", "--jobs", "1"]),
    (["--finding", "4", "--out", "OUT", "--reps", "100", "--jobs", "1"],
     ["paper", "--finding", "4", "--out", "OUT", "--reps", "100", "--jobs", "1"]),
    (["--list", "--reps", "100"], ["list"]),
    (["--claims", "--finding", "2", "--reps", "100", "--out", "OUT"], ["claims", "--finding", "2", "--reps", "100"]),
]


def report(cli_runner, args: list[str], db: str, out: Path):
    """``study report ARGS --db DB``, OUT in ARGS being ``out``: what it printed on stdout and on stderr."""
    result = cli_runner.invoke(cli, ["report", *(str(out) if a == "OUT" else a for a in args), "--db", db],
                           catch_exceptions=False)
    assert result.exit_code == 0, result.output
    return result.stdout.replace(str(out), "OUT"), result.stderr


def written(out: Path) -> dict[str, bytes | None]:
    """Every file under ``out``: the bytes of text files, None for drawings (their metadata holds a date)."""
    return {str(p.relative_to(out)): p.read_bytes() if p.suffix in TEXT else None
            for p in sorted(out.rglob("*")) if p.is_file()} if out.exists() else {}


@pytest.mark.parametrize(("old", "new"), SPELLINGS, ids=lambda argv: " ".join(argv))
def test_an_old_spelling_does_what_its_new_one_does_and_says_so(micro_db, runner, tmp_path, old, new):  # noqa: F811
    said, notes = report(runner, old, micro_db, tmp_path / "old")
    assert (said, written(tmp_path / "old")) == (report(runner, new, micro_db, tmp_path / "new")[0],
                                                 written(tmp_path / "new"))
    notice = [line for line in notes.splitlines() if line.startswith("note: `study report")]
    assert len(notice) == 1 and f" is now `study report {new[0]} " in notice[0], notes
    assert notice[0].endswith("; the old spelling goes in the next release")


def test_finding_with_another_mode_prints_its_verdicts_first(micro_db, runner, tmp_path):  # noqa: F811
    """The old ``--finding N`` printed its claims' verdicts before whatever else it did: both run, in order."""
    cells = ["augmentation=pad_crop", "augmentation=none"]
    said, notes = report(runner, ["--finding", "2", "--compare", *cells, "--study", "micro", "--out", "OUT",
                                  "--reps", "100"], micro_db, tmp_path / "old")
    verdicts = report(runner, ["claims", "--finding", "2", "--reps", "100"], micro_db, tmp_path)[0]
    drawn = report(runner, ["compare", "micro", *cells, "--out", "OUT", "--reps", "100"], micro_db,
                   tmp_path / "new")[0]
    assert said == verdicts + drawn and written(tmp_path / "old") == written(tmp_path / "new")
    assert "is now `study report claims --finding 2 --reps 100 --db " in notes and "` then `study report compare" \
        " micro augmentation=pad_crop augmentation=none --out " in notes


def test_a_mode_of_one_study_without_study_is_refused_naming_the_option(micro_db, runner):  # noqa: F811
    bad = runner.invoke(cli, ["report", "--aggregate", "--db", micro_db])
    assert bad.exit_code != 0 and "--aggregate needs --study" in bad.output
