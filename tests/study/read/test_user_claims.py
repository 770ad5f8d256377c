"""Claims on a user's own op (study/read/user_claims.py): a study whose runs use a plugin's op gets the paper's
rules applied to its cells, answered in ``study report claims``, the site's verdict panel and
``study.results.verdicts()``, labelled as the user's.

One simulated study (the simulate executor plans plugin ops: planted results, no training) of an op at three
fixed strengths and a -HD op at two D levels, beside w/o DA, PadCrop and CycAug of PadCrop and the op; every
reader runs in this process. The op names are drawn per test run (a registry name is taken once per process)."""

from __future__ import annotations

import uuid

import pytest

from agent.errors import ConfigError
from study.read.claim_verdicts import StoreSource, verdicts
from study.read.user_claims import every_claim
from study.store import Store
from tests.conftest import study_main
from tests.study.plugin_sources import DIM_OP, HD_OP

OPS = DIM_OP + HD_OP


def grid_text(study: str, module: str, op: str) -> str:
    return f"""
study: {study}
plugins: [{module}]
tasks: [cartpole_balance, cup_catch]
seeds: 3
train_frames: 1000
eval: {{every_frames: 500, episodes: 2}}
env: {{image_size: 32, action_repeat: 10}}
agent: {{seed_frames: 990}}
axes:
  augmentation.name: [{op}]
  augmentation.amount: [0.1, 0.3, 0.6]
include:
  - {{augmentation: none}}
  - {{augmentation: pad_crop}}
  - {{augmentation: {{name: cycling, ops: [pad_crop, {{name: {op}, amount: 0.3}}]}}}}
  - {{augmentation: {{name: {op}_hd, strength: 8, diversity: 2}}}}
  - {{augmentation: {{name: {op}_hd, strength: 8, diversity: 16}}}}
launcher: {{executor: simulate}}
"""


def test_a_study_of_a_users_op_gets_the_papers_rules_as_its_own_claims(tmp_path, monkeypatch, capsys):
    from study import results
    from study.reports.verdicts import panel_html

    tag = uuid.uuid4().hex[:8]
    module, op, study = f"lab_{tag}.ops", f"dim_{tag}", "mine"
    (tmp_path / f"lab_{tag}").mkdir()
    (tmp_path / f"lab_{tag}" / "__init__.py").write_text("")
    (tmp_path / f"lab_{tag}" / "ops.py").write_text(OPS.format(op=op))
    (tmp_path / "grid.yaml").write_text(grid_text(study, module, op))
    url = f"sqlite:///{tmp_path / 'study.db'}"
    code, output = study_main(monkeypatch, capsys, "launch", str(tmp_path / "grid.yaml"), "--db", url,
                              "--run-root", str(tmp_path / "runs"))
    assert code == 0, output

    source = StoreSource(Store(url))
    mine = [c for c in every_claim(source) if c.by == "yours"]
    keys = [c.key for c in mine]
    prefix = f"yours:{study}:"
    assert keys == [f"{prefix}{op}:over-none", f"{prefix}{op}:over-padcrop", f"{prefix}{op}:hardness",
                    f"{prefix}{op}:cycaug", f"{prefix}{op}_hd:over-none", f"{prefix}{op}_hd:over-padcrop",
                    f"{prefix}{op}_hd:diversity"]
    assert mine[0].title == "Random Dim over w/o DA" and "Table 1's rule" in mine[0].words
    assert every_claim(source, finding=1) == [c for c in every_claim(source) if c.finding == 1]  # the paper's
    assert [c.key for c in every_claim(source, keys=[keys[2], "finding-1"])] == ["finding-1", keys[2]]
    with pytest.raises(ConfigError, match=f"no claim nowhere; valid: finding-1, .*, {keys[-1]}"):
        every_claim(source, keys=["nowhere"])
    by_claim, by_part = verdicts(source, mine, reps=200)
    assert list(by_claim.claim) == keys and set(by_claim.by) == {"yours"}
    assert not (by_claim.verdict == "MISSING").any(), by_claim
    parts = by_part.groupby("claim").part.apply(list)
    assert len(parts[f"{prefix}{op}:over-none"]) == 3 * 3  # each setting over both tasks, then each task
    assert parts[f"{prefix}{op}:hardness"] == [f"{op}: lowest vs highest strength", f"{op}: trend over 3 levels"]
    assert parts[f"{prefix}{op}_hd:diversity"][0] == f"{op}_hd strength 8: highest vs lowest D"

    table = results.verdicts(url, reps=200)
    assert set(table[table.by == "yours"].claim) == set(keys) and set(table[table.by == "paper"].claim) >= {
        "finding-1", "table1-cycaug"}
    code, output = study_main(monkeypatch, capsys, "report", "claims", "--db", url, "--reps", "200",
                              "--run-root", str(tmp_path / "runs"))
    assert code == 0 and "are yours, not the paper's" in output and f"| {prefix}{op}:hardness |" in output, output
    panel = panel_html(Store(url), 200, 0, {})
    yours = panel.split("id='your-claims'", 1)[1]
    assert "Random Dim: harder is worse" in yours and f"href='#study-{study}'" in yours
    assert "Random Dim" not in panel.split("id='your-claims'", 1)[0]  # not among the paper's claims
