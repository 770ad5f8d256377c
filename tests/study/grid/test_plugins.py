"""A user's own augmentation in a module of their own (agent/plugins.py, a grid's ``plugins:``): it runs through
the launcher like a built-in op, a run records it, and only a grid imports it.

Each test writes its plugin in its own temporary folder (outside the package), under a package and op name of
its own: this process imports what it registers in process, and a registry name is taken once per process. A
plugin's module writes a marker file beside itself whenever it is imported: a check that a command refused a
plugin *without importing it* runs that command in a fresh process and finds no marker."""

from __future__ import annotations

import hashlib
import json
import subprocess
import uuid
from pathlib import Path

import pytest
from sqlalchemy import update

from agent.errors import PluginError
from agent.plugins import code_hash, load_checked, locate
from study.store import Store, reading
from study.store.exchange import FORMAT, VERSION
from study.store.models import SCHEMA_VERSION, RunRow
from tests.conftest import one_line_error, study_cmd, study_main
from tests.study.plugin_sources import DIM_OP
from tests.study.tiny_grids import tiny_grid


def write_plugin(folder: Path) -> tuple[str, str, Path]:
    """A package of one plugin module in ``folder``: (its module name, its op's name, the module's file)."""
    tag = uuid.uuid4().hex[:8]
    package, op = f"lab_{tag}", f"dim_{tag}"
    (folder / package).mkdir(parents=True)
    (folder / package / "__init__.py").write_text("")
    path = folder / package / "ops.py"
    path.write_text(DIM_OP.format(op=op))
    return f"{package}.ops", op, path


def plugin_grid(folder: Path, module: str, op: str, study: str, launcher: str) -> Path:
    """The tiny grid (tests/study/tiny_grids.py: no update runs) with the plugin's op beside PadCrop."""
    text = tiny_grid(study, launcher=launcher).replace(
        "augmentation: none\n", f"plugins: [{module}]\naxes:\n  augmentation: [pad_crop, {{name: {op}, amount: 0.5}}]\n")
    path = folder / "grid.yaml"
    path.write_text(text)
    return path


def test_a_users_op_trains_through_the_local_executor_and_its_curve_and_figure_come_back(tmp_path, subprocess_env):
    lab = tmp_path / "lab"
    module, op, path = write_plugin(lab)
    grid = lab / "grid.yaml"
    grid.write_text(tiny_grid("mine", launcher="{executor: local}").replace(
        "augmentation: none\n", f"plugins: [{module}]\naxes: {{augmentation: [{{name: {op}, amount: 0.5}}]}}\n"))
    url = subprocess_env["AUGSTUDY_DB"]
    run = subprocess.run(study_cmd("launch", str(grid), "--run-root", str(tmp_path / "runs")), env=subprocess_env,
                         cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stdout + run.stderr
    store = Store(url)
    [config] = reading.runs(store, "mine").config
    assert config["augmentation"] == {"name": op, "amount": 0.5}
    [recorded] = config["plugins"]
    assert recorded["module"] == module and recorded["sha256"] == code_hash(module, lab) and recorded["version"] is None
    assert recorded["ops"][op]["title"] == "Random Dim" and recorded["ops"][op]["strength_param"] == "amount"
    episodes = reading.episodes(store, "mine")
    assert sorted(episodes.frame.unique()) == [0, 500, 1000] and episodes["return"].notna().all()
    out = tmp_path / "report"
    report = subprocess.run(study_cmd("report", "study", "mine", "--out", str(out), "--run-root",
                                      str(tmp_path / "runs")), env=subprocess_env, cwd=tmp_path,
                            capture_output=True, text=True, timeout=300)
    assert report.returncode == 0, report.stdout + report.stderr
    assert (out / "learning_curves.png").read_bytes()[:4] == b"\x89PNG"
    assert op in (out / "final_returns.md").read_text()


def test_a_plugin_file_changed_after_registration_is_refused_in_one_line(tmp_path, monkeypatch, capsys):
    module, op, path = write_plugin(tmp_path)
    grid = plugin_grid(tmp_path, module, op, "changing", "{executor: simulate}")
    url = f"sqlite:///{tmp_path / 'study.db'}"
    code, output = study_main(monkeypatch, capsys, "launch", str(grid), "--db", url, "--run-root",
                              str(tmp_path / "runs"))
    assert code == 0, output
    registered = code_hash(module, tmp_path)
    original = path.read_text()
    sibling = path.with_name("helpers.py")  # a module of the same package the op could import
    for edit in (lambda: path.write_text(original.replace("Random Dim", "Random Dim, edited")),
                 lambda: (path.write_text(original), sibling.write_text("SCALE = 2\n"))):
        edit()
        code, output = study_main(monkeypatch, capsys, "launch", str(grid), "--db", url, "--run-root",
                                  str(tmp_path / "runs"))
        one_line_error(code, output, f"plugin {module} changed since study changing registered its runs",
                       registered[:12], "a new study: name")
    assert len(reading.runs(Store(url), "changing")) == 2  # nothing of the new version registered
    # A job given the plugin by its grid refuses the changed file too, and imports nothing.
    (path.parent / "IMPORTED").unlink()
    entry = {"module": module, "sha256": registered, "version": None, "ops": {}}
    with pytest.raises(PluginError, match=f"plugin {module} .* changed since the run was registered") as e:
        load_checked("abc", [entry], [locate(module, [tmp_path])])
    assert "\n" not in str(e.value) and not (path.parent / "IMPORTED").exists()


def test_an_export_a_journal_and_a_grid_read_back_naming_a_plugin_are_refused_without_importing_it(
        tmp_path, monkeypatch, capsys, subprocess_env):
    module, op, path = write_plugin(tmp_path)
    grid = plugin_grid(tmp_path, module, op, "shared", "{executor: simulate}")
    url, runs = subprocess_env["AUGSTUDY_DB"], tmp_path / "runs"
    code, output = study_main(monkeypatch, capsys, "launch", str(grid), "--db", url, "--run-root", str(runs))
    assert code == 0, output
    marker = path.parent / "IMPORTED"
    marker.unlink()  # imported by this process's launch; each command below runs in a fresh one

    def study(*args: str) -> tuple[int, str]:
        done = subprocess.run(study_cmd(*args), env=subprocess_env, cwd=tmp_path, capture_output=True, text=True,
                              timeout=120)
        return done.returncode, done.stdout + done.stderr

    export = tmp_path / "shared.jsonl"  # an export names no plugin: refused before anything is written
    code, output = study("db", "export", "--study", "shared", "--out", str(export))
    one_line_error(code, output, f"study shared: its runs use plugin {module}", "never an export", "nothing written")
    assert not export.exists()
    store = Store(url)
    frame = reading.runs(store, "shared")
    # A file that names one all the same (written by hand, or by another tool) is refused at load.
    mine = frame[frame.config.map(lambda c: "plugins" in c)].iloc[0]
    export.write_text("\n".join(json.dumps(line) for line in (
        {"format": FORMAT, "version": VERSION, "schema_version": SCHEMA_VERSION, "study": {"name": "shared"}},
        {"type": "run", "run_id": mine.run_id, "config": mine.config})) + "\n")
    code, output = study("db", "load", str(export), "--db", f"sqlite:///{tmp_path / 'other.db'}")
    one_line_error(code, output, f"names plugin {module}", "never an export", "nothing loaded")
    # A journal whose start record names the plugin where the database's run does not: set aside.
    builtin = frame[frame.config.map(lambda c: "plugins" not in c)].run_id.iloc[0]
    plugin_entry = frame[frame.config.map(lambda c: "plugins" in c)].config.iloc[0]["plugins"]
    journal = runs / "shared" / builtin / "journal.jsonl"
    lines = journal.read_text().splitlines()
    start = json.loads(lines[0])
    start["value"]["config"]["plugins"] = plugin_entry
    journal.write_text("\n".join([json.dumps(start, sort_keys=True, separators=(",", ":")), *lines[1:]]) + "\n")
    code, output = study("sync", "--run-root", str(runs))
    assert code == 1 and f"set aside: {journal}" in output, output
    # The grid as the database holds it (what a retry reads its launcher settings from): refused.
    with store.session() as s:  # a done run made failed, as a retry would find one
        s.execute(update(RunRow).where(RunRow.id == builtin).values(status="failed"))
    code, output = study("retry", "--failed", "--run-root", str(runs))
    one_line_error(code, output, "plugins", "imports no plugin", "study launch GRID")
    assert not marker.exists()


def test_a_plugin_installed_as_a_package_is_recorded_with_its_version_and_a_loose_file_without(tmp_path):
    from importlib import metadata

    module, _, path = write_plugin(tmp_path)
    packaged = locate(module, [tmp_path])
    assert (packaged.file, packaged.sha256, packaged.version) == (str(path), code_hash(module, tmp_path), None)
    digest = hashlib.sha256()  # every .py file of the package, sorted: its path from the root, then its bytes
    for file in sorted(path.parent.rglob("*.py")):
        data = file.read_bytes()
        digest.update(file.relative_to(tmp_path).as_posix().encode() + b"\0" + len(data).to_bytes(8, "big") + data)
    assert packaged.sha256 == digest.hexdigest()
    alone = tmp_path / f"alone_{uuid.uuid4().hex[:8]}.py"  # a loose module: its file alone is its code
    alone.write_text("X = 1\n")
    loose = locate(alone.stem, [tmp_path])
    (tmp_path / "unrelated.py").write_text("Y = 2\n")
    data = alone.read_bytes()
    assert (loose.version, loose.sha256) == (None, hashlib.sha256(
        alone.name.encode() + b"\0" + len(data).to_bytes(8, "big") + data).hexdigest())
    assert code_hash(alone.stem, tmp_path) == loose.sha256  # a file beside it is not its code
    installed = locate("yaml.loader", [tmp_path])  # found in site-packages, nothing imported
    assert installed.version == metadata.version("PyYAML") and installed.file.endswith("yaml/loader.py")


def test_a_plugin_ops_values_are_checked_like_a_builtins_with_the_grids_file_and_line(tmp_path):
    from study.errors import GridError
    from study.grid import load_grid

    module, op, _ = write_plugin(tmp_path)
    grid = tmp_path / "grid.yaml"
    for value, words in [(f"{{name: {op}, amount: 3}}", ["amount must be a number >= 0.0 and <= 1.0; got 3"]),
                         (f"{{name: {op}, amont: 0.1}}", ["unknown parameter 'amont'", "valid: amount"]),
                         (f"{{name: {op}, amount: high}}", ["amount must be a number; got 'high'"]),
                         ("nowhere", ["unknown augmentation 'nowhere'", op])]:
        grid.write_text(tiny_grid("checked").replace("augmentation: none\n",
                                                     f"plugins: [{module}]\naugmentation: {value}\n"))
        with pytest.raises(GridError) as e:
            load_grid(grid)
        assert str(e.value).startswith(f"{grid}:10: augmentation") and "\n" not in str(e.value), str(e.value)
        for word in words:
            assert word in str(e.value), (word, str(e.value))
    broken = tmp_path / module.split(".")[0] / "broken.py"
    broken.write_text("def oops(:\n")
    for plugin, words in [("nowhere.ops", ["plugins[0]", "'nowhere.ops' not found"]),
                          (f"{module.split('.')[0]}.broken", ["plugins[0]", "failed to import: SyntaxError"]),
                          ("not-a-module", ["plugins[0]", "importable module name"])]:
        grid.write_text(tiny_grid("checked").replace("augmentation: none\n", f"plugins: [{plugin}]\n"
                                                                             "augmentation: none\n"))
        with pytest.raises(GridError) as e:
            load_grid(grid)
        assert str(e.value).startswith(f"{grid}:9: plugins[0]") and "\n" not in str(e.value), str(e.value)
        for word in words:
            assert word in str(e.value), (word, str(e.value))


def test_a_report_titles_colours_and_plots_a_plugin_op_from_what_its_runs_recorded_without_importing_it():
    from agent.augment import AUGMENTATIONS
    from agent.augment.vocabulary import cell_attributes, remember_vocabulary, strength_unit, title
    from study.reports import style

    words = {"title": "Blur Recorded", "abbreviation": "Br", "strength_param": "sigma", "strength_unit": "pixels",
             "is_fusion": False}
    remember_vocabulary([{"augmentation": {"name": "blur_recorded", "sigma": 3},
                          "plugins": [{"module": "nowhere.ops", "sha256": "0" * 64, "version": None,
                                       "ops": {"blur_recorded": words, "bad_words": {"title": 5}}}]}])
    assert "blur_recorded" not in AUGMENTATIONS  # read as data: nothing imported
    assert title("blur_recorded") == "Blur Recorded" and strength_unit("blur_recorded") == "pixels"
    attrs = cell_attributes({"name": "blur_recorded", "sigma": 3})
    assert (attrs["op"], attrs["strength"], attrs["scheme"]) == ("blur_recorded", 3.0, None)
    assert title("bad_words") == "bad_words"  # a value of the wrong type is left out: the name stands in
    colour = style.color("blur_recorded")
    assert colour == style.color("blur_recorded") != style.WITHOUT_DA_GREY and colour.startswith("#")
    assert style.color("pad_crop") == "#1f77b4"  # the paper's ops keep theirs


def test_a_plugin_studys_keep_setting_is_read_from_its_registered_grid_without_importing_the_plugin(tmp_path):
    from study.grid import load_grid
    from study.job.retention import study_keep

    module, op, path = write_plugin(tmp_path)
    store = Store(f"sqlite:///{tmp_path / 'study.db'}", migrate=True)
    for study, launcher, keep in (("kept", "{executor: simulate, keep: policy}", "policy"),
                                  ("released", "{executor: simulate}", "nothing")):  # auto, not probed: nothing
        grid = plugin_grid(tmp_path, module, op, study, launcher)
        store.register(load_grid(grid))
        (path.parent / "IMPORTED").unlink(missing_ok=True)
        grid.unlink()  # the registered text alone is read
        assert study_keep(store, study) == keep  # (not resume, as a grid that does not read would give)
        assert not (path.parent / "IMPORTED").exists()


def test_a_plugin_grids_builtin_runs_keep_their_ids_and_its_ops_runs_record_the_packages_hash(tmp_path):
    from study.grid import load_grid, parse_grid

    module, op, _ = write_plugin(tmp_path)
    grid = load_grid(plugin_grid(tmp_path, module, op, "ids", "{executor: simulate}"))
    builtin = parse_grid(tiny_grid("ids").replace("augmentation: none", "augmentation: pad_crop"), "builtin.yaml")
    [padcrop] = [r for r in grid.runs if r.config.augmentation["name"] == "pad_crop"]
    assert padcrop.run_id == builtin.runs[0].run_id and not padcrop.config.plugins
    [mine] = [r for r in grid.runs if r.config.augmentation["name"] == op]
    assert [p["sha256"] for p in mine.config.plugins] == [code_hash(module, tmp_path)]
