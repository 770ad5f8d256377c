"""study/grid/launcher_settings.py: launcher settings check themselves once, whichever way they are made (a grid's
``launcher:`` section, command-line overrides, code), and a retry reads them from the study's registered grid."""

from __future__ import annotations

import pytest

from study.errors import GridError, LaunchError, LauncherSettingError
from study.grid import load_grid, parse_grid
from study.grid.launcher_settings import AT_LEAST_ONE, LauncherSettings
from study.launch.launcher import registered_settings
from study.store import Store
from study.store.importers import IMPORTED
from tests.conftest import ROOT
from tests.study.launch.test_launcher_plans import TINY

BAD = [
    ({"executor": "k8s"}, "executor", "unknown executor 'k8s'; valid: debug, local, slurm, simulate"),
    *[({name: 0}, name, "must be >= 1; got 0") for name in AT_LEAST_ONE],
    ({"cpus_per_task": -2}, "cpus_per_task", "must be >= 0; got -2"),
    ({"mem_gb": 1.5}, "mem_gb", "must be int; got 1.5"),
    ({"checkpoint": "yes"}, "checkpoint", "must be bool; got 'yes'"),
    ({"partition": 3}, "partition", "must be str; got 3"),
    ({"sbatch": ["--qos=high"]}, "sbatch", "must be a mapping option -> value (e.g. account: rl); got ['--qos=high']"),
    ({"speed": "fast"}, "speed", "must be a mapping setting -> value; got 'fast'"),
]


@pytest.mark.parametrize(("values", "field", "message"), BAD, ids=[b[1] for b in BAD])
def test_each_rule_is_checked_where_settings_are_made(values, field, message):
    with pytest.raises(LauncherSettingError) as made:
        LauncherSettings(**values)
    assert (made.value.field, made.value.message) == (field, message)
    with pytest.raises(LauncherSettingError) as overridden:  # the command line's way in
        LauncherSettings().with_overrides(**values)
    assert overridden.value.message == message


@pytest.mark.parametrize(("values", "field", "message"), BAD[:3], ids=[b[1] for b in BAD[:3]])
def test_the_grid_reports_the_same_rule_with_its_file_line_and_key(values, field, message):
    (key, value), = values.items()
    text = TINY.replace("launcher: {executor: debug, device: cpu}", f"launcher: {{{key}: {value}}}")
    with pytest.raises(GridError) as e:
        parse_grid(text, "tiny.yaml")
    assert (e.value.key, str(e.value)) == (f"launcher.{field}", f"tiny.yaml:9: launcher.{field}: {message}")


def test_overrides_keep_what_is_not_given_and_add_to_mappings():
    base = LauncherSettings(executor="slurm", partition="gpu", sbatch={"qos": "high"})
    got = base.with_overrides(partition=None, timeout_min=30, sbatch={"account": "rl"})
    assert (got.executor, got.partition, got.timeout_min, got.sbatch) == \
        ("slurm", "gpu", 30, {"qos": "high", "account": "rl"})
    with pytest.raises(LauncherSettingError, match="unknown launcher setting 'gpus'; valid: array_parallelism"):
        base.with_overrides(gpus=1)


def test_a_retry_reads_the_settings_of_the_grid_as_registered(tmp_path):
    store = Store(f"sqlite:///{tmp_path / 'db.sqlite'}", migrate=True)
    slurm = TINY.replace("launcher: {executor: debug, device: cpu}",
                         "launcher: {executor: slurm, partition: gpu, cpus_per_task: 8, sbatch: {qos: high}}")
    store.register(parse_grid(slurm, "tiny.yaml"))
    got = registered_settings(store, "tiny")
    assert (got.executor, got.partition, got.cpus_per_task, got.sbatch) == ("slurm", "gpu", 8, {"qos": "high"})
    # a study registered without a grid (imported curves) has the defaults; an unreadable one is one line
    store.register_rows({"name": "curves", "grid_path": IMPORTED, "grid_text": "task,frame\n",
                         "grid_hash": ""}, [], [])
    assert registered_settings(store, "curves") == LauncherSettings()
    store.register_rows({"name": "edited", "grid_path": "old.yaml", "grid_text": "study: edited\nseeds: nope\n",
                         "grid_hash": ""}, [], [])
    with pytest.raises(LaunchError, match=r"^study edited: its grid as registered no longer reads \(old.yaml"):
        registered_settings(store, "edited")


def test_a_retry_reads_a_grid_with_profiles_from_any_folder(tmp_path, monkeypatch):
    # The paper's grids take their launcher settings partly from profiles beside them (base: dmc_defaults); a
    # grid launched as `study launch grids/motivation.yaml` must still read when retry runs from elsewhere.
    monkeypatch.chdir(ROOT)
    grid = load_grid("grids/motivation.yaml")
    store = Store(f"sqlite:///{tmp_path / 'db.sqlite'}", migrate=True)
    store.register(grid)
    monkeypatch.chdir(tmp_path)
    assert registered_settings(store, grid.name) == grid.launcher
