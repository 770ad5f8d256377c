"""The final-score matrices the statistics read (study/read/study_data.py ``matrix``), on small frames written
out by hand: a row per run or per episode, tasks as columns, NaN where a task has fewer."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from study.read import study_data

FINALS = pd.DataFrame({"task": ["a", "a", "a", "a", "b", "b"], "seed": [1, 1, 0, 0, 0, 0],
                       "run_id": ["r1", "r1", "r0", "r0", "r2", "r2"], "episode": [0, 1, 0, 1, 0, 1],
                       "return": [5.0, 7.0, 1.0, 3.0, 2.0, 4.0]})


def test_the_runs_protocol_scores_a_run_by_its_episodes_mean_in_seed_order_padding_short_tasks():
    expected = np.array([[2.0, 3.0], [6.0, np.nan]])  # a: seed 0 (1+3)/2, seed 1 (5+7)/2; b: seed 0 (2+4)/2
    np.testing.assert_array_equal(study_data.matrix(FINALS, "runs"), expected)


def test_the_episodes_protocol_keeps_each_final_episode_as_a_row():
    expected = np.array([[1.0, 2.0], [3.0, 4.0], [5.0, np.nan], [7.0, np.nan]])
    np.testing.assert_array_equal(study_data.matrix(FINALS, "episodes"), expected)


def test_a_score_matrix_of_an_unknown_protocol_is_refused_naming_the_valid_ones():
    with pytest.raises(ValueError, match="unknown protocol 'seeds'; valid: episodes, runs"):
        study_data.matrix(FINALS, "seeds")
