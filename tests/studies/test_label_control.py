"""The Ch.7 study's control: the SMDP on the simulator's view label (studies/label_control.py)."""

import csv
import json
import math
import os

import pytest

from smc_ros.models.agent import LearnerConfig
from smc_ros.models.exploration import default_primitives
from smc_ros.studies.label_control import label_agent
from smc_ros.studies.protocol import GOAL_STUDY1, StudyConfig
from smc_ros.studies.runner import run_study


def test_the_control_has_a_state_per_label_and_beam_and_decides_when_the_label_changes():
    agent = label_agent(default_primitives(), LearnerConfig(policy='smdp', seed=3),
                        GOAL_STUDY1)
    stream = ['wall_1_0'] * 3 + ['marker'] * 2 + ['wall_1_0']
    states = []
    for k, label in enumerate(stream):
        agent.step(0.1 * k, label, False)
        states.append(agent.current_state)
    assert states == [0, 0, 0, 1, 1, 0]
    assert agent.epochs == 2 and agent.graph.num_links == 2   # wall -> marker -> wall
    # the marker between the paddles is another state, and the goal
    assert agent.step(0.6, 'marker', True).name == 'stop'
    assert agent.current_state == 2 and agent.goals_reached == 1
    assert agent.graph.labels == [('wall_1_0', 0), ('marker', 0), ('marker', 1)]
    with pytest.raises(ValueError, match='view label'):
        label_agent(default_primitives(), LearnerConfig(policy='smdp'), GOAL_STUDY1) \
            .step(0.0, '', False)


def test_the_control_runs_in_the_ch7_study_against_random_on_its_own_states(tmp_path):
    out = tmp_path / 'control'
    summary = run_study('ch7-posmdp', 1, str(out),
                        StudyConfig(runs=2, time_limit=6.0, arena='natural'), workers=1,
                        policies=('label_smdp', 'label_random'))
    assert not os.path.exists(out / 'vocabulary.npz')       # it perceives nothing
    with open(out / 'runs.csv') as f:
        rows = list(csv.DictReader(f))
    assert sorted(r['policy'] for r in rows) == ['label_random'] * 2 + ['label_smdp'] * 2
    assert all(int(r['states']) >= 1 for r in rows)
    paired = summary['reached_last5_minus_random']
    assert set(paired) == {'label_smdp'} and paired['label_smdp']['seeds'] == 1
    with open(out / 'summary.json') as f:
        assert json.load(f)['reached_last5_minus_random'] == paired


def test_the_control_is_refused_on_the_ros_path(tmp_path):
    with pytest.raises(ValueError, match='fast path'):
        run_study('ch7-posmdp', 1, str(tmp_path), StudyConfig(runs=1, time_limit=2.0),
                  policies=('label_smdp',), ros_real_time_factor=1.0)


def test_the_controls_states_say_from_earlier_runs_when_the_marker_is_in_front(tmp_path):
    """The view label is the truth ``marker_state_auc`` is scored against, so the control's
    states tell it perfectly once a run has seen the marker: the top of the scale on which
    the POSMDP's states are read (docs/studies.md)."""
    out = tmp_path / 'control'
    run_study('ch7-posmdp', 1, str(out),
              StudyConfig(runs=3, time_limit=8.0, arena='natural', start='marker_ahead',
                          start_distance=(0.6, 0.9)),
              workers=1, policies=('label_random',))
    with open(out / 'runs.csv') as f:
        aucs = [float(r['marker_state_auc']) for r in csv.DictReader(f)]
    assert math.isnan(aucs[0])                      # nothing earlier to tell from
    scored = [a for a in aucs[1:] if not math.isnan(a)]
    assert scored and all(a == 1.0 for a in scored)
    assert (out / 'marker_states.png').stat().st_size > 10_000
