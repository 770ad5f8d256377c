"""One rule for where the results database is: ``--db``, ``$AUGSTUDY_DB``, the notebook API and the Store take a
path (relative to the current folder) or a URL alike, and refuse every bad form in one line."""

from __future__ import annotations

import pytest

from study import results
from study.errors import DatabaseError
from study.store import Store, database_url
from tests.conftest import one_line_error, study_main


@pytest.fixture
def in_tmp(tmp_path, monkeypatch):
    """The current folder is an empty tmp_path holding one (empty, current-schema) database, study.db."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("AUGSTUDY_DB", raising=False)
    Store(f"sqlite:///{tmp_path / 'study.db'}", migrate=True).close()
    return tmp_path


@pytest.mark.parametrize("form", ["study.db", "./sub/../study.db", "sqlite:///study.db", "{tmp}/study.db",
                                  "sqlite:///{tmp}/study.db", None])
def test_every_form_names_the_same_file(in_tmp, form):
    text = form.format(tmp=in_tmp) if form else None
    assert database_url(text) == f"sqlite:///{in_tmp / 'study.db'}"


@pytest.mark.parametrize("entry", ["--db", "AUGSTUDY_DB", "notebook"])
@pytest.mark.parametrize("form", ["study.db", "sqlite:///study.db", "{tmp}/study.db"])
def test_every_entry_point_takes_every_form(in_tmp, monkeypatch, capsys, entry, form):
    text = form.format(tmp=in_tmp)
    if entry == "notebook":
        assert results.runs(text).empty and results.open_store(text).url == f"sqlite:///{in_tmp / 'study.db'}"
        return
    args = ["--db", text] if entry == "--db" else []
    if entry == "AUGSTUDY_DB":
        monkeypatch.setenv("AUGSTUDY_DB", text)
    code, out = study_main(monkeypatch, capsys, "db", "info", *args)
    assert code == 0, out


@pytest.mark.parametrize("form, fragment", [
    ("sqlite://study.db", "three slashes"),
    ("sqlite:study.db", "neither a database URL"),
    ("", "empty"),
    (".", "is a folder"),
    ("sqlite:///.", "is a folder"),
    ("postgresql+psycopg://u@h:notaport/db", "not a database URL"),
])
@pytest.mark.parametrize("entry", ["--db", "AUGSTUDY_DB"])
def test_a_bad_form_is_one_line_everywhere(in_tmp, monkeypatch, capsys, form, fragment, entry):
    if entry == "AUGSTUDY_DB" and form == "":
        return  # an empty variable is an unset one: the default holds
    if entry == "--db":
        code, out = study_main(monkeypatch, capsys, "status", "--db", form)
    else:
        monkeypatch.setenv("AUGSTUDY_DB", form)
        code, out = study_main(monkeypatch, capsys, "status")
    line = one_line_error(code, out, fragment)
    assert entry != "AUGSTUDY_DB" or "$AUGSTUDY_DB" in line
    with pytest.raises(DatabaseError, match=fragment):
        results.open_store(form)
    assert sorted(p.name for p in in_tmp.iterdir()) == ["study.db"]  # nothing created for a refused form


@pytest.mark.parametrize("form, fragment", [("sqlite://bench.db", "three slashes"),
                                            ("postgresql+psycopg://u@h/db", "builds an SQLite file")])
def test_the_bench_database_follows_the_rule(in_tmp, monkeypatch, capsys, form, fragment):
    code, out = study_main(monkeypatch, capsys, "bench", "report", "--db", form)
    one_line_error(code, out, fragment)
    assert sorted(p.name for p in in_tmp.iterdir()) == ["study.db"]
