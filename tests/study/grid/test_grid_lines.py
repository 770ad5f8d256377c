"""The grid reader names the line of a mistake (study/grid/syntax.py, yamlsource.py), in-process on small texts."""

from __future__ import annotations

import pytest

from study.errors import GridError
from study.grid import parse_grid


def test_text_that_is_not_yaml_is_refused_at_the_line_of_the_mistake():
    with pytest.raises(GridError) as refused:
        parse_grid("study: a\ntasks: [cartpole_balance]\nseeds: 2: 3\ntrain_frames: 1000\n", "g.yaml")
    assert refused.value.line == 3 and str(refused.value).startswith("g.yaml:3: yaml: not valid YAML: ")
