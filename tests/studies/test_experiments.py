"""The Ch.4 study runner end to end on tiny budgets (the real studies: make experiments)."""

import csv
import json
import math
import os
import shutil
import subprocess
import sys

import pytest

from smc_ros.cli import learner_overrides
from smc_ros.studies.protocol import AUTO_WHITE_BALANCE_JITTER, COLUMNS, StudyConfig, world_config
from smc_ros.studies.runner import run_study


@pytest.mark.parametrize('study, policies', [
    ('ch4-study1', {'smdp', 'qlearning', 'qlambda', 'random'}),
    ('ch4-study2', {'smdp_fresh', 'smdp_reused'}),
    ('ch4-study3', {'smdp', 'random'}),
])
def test_each_study_writes_runs_plots_and_summary(tmp_path, study, policies):
    out = tmp_path / study
    summary = run_study(study, 1, str(out), StudyConfig(runs=5, time_limit=4.0), workers=2)
    with open(out / 'runs.csv') as f:
        reader = csv.DictReader(f)
        rows = list(reader)
        assert tuple(reader.fieldnames) == COLUMNS
    assert {r['policy'] for r in rows} == policies
    assert len(rows) == 5 * len(policies)
    for r in rows:
        assert 0 < float(r['time_to_goal_s']) <= 4.0 + 1e-6 and int(r['states']) >= 1
        assert 0.0 <= float(r['recurrent']) <= 1.0       # every Ch.4 learner has one graph
    if study == 'ch4-study1':
        # a first run can only be in states it makes; the out-of-view state comes back
        assert all(float(r['recurrent']) == 0.0 for r in rows if r['run'] == '1')
        assert all(any(float(r['recurrent']) > 0 for r in rows
                       if r['policy'] == p and r['run'] != '1') for p in policies)
    assert json.loads((out / 'summary.json').read_text())['study'] == study
    assert all(0 <= summary['policies'][p]['recurrent_runs_last5'] <= 1 for p in policies)
    assert set(summary['policies']) == policies and 'criteria' in summary
    for p in policies:         # the learning curve by block counts what runs.csv holds
        block, = summary['policies'][p]['by_block']
        mine = [r for r in rows if r['policy'] == p]
        assert block['runs'] == [1, 5] and block['of'] == len(mine) == 5
        assert block['reached'] == sum(int(r['reached']) for r in mine)
        assert block['mean_time_s'] == pytest.approx(
            sum(float(r['time_to_goal_s']) for r in mine) / 5, abs=0.01)
    assert (out / 'learning_curves.png').stat().st_size > 10_000
    assert any(p.startswith('graph_') for p in os.listdir(out))


def test_same_seed_same_study(tmp_path):
    a = run_study('ch4-study1', 1, str(tmp_path / 'a'), StudyConfig(runs=2, time_limit=3.0))
    b = run_study('ch4-study1', 1, str(tmp_path / 'b'), StudyConfig(runs=2, time_limit=3.0))
    assert (tmp_path / 'a' / 'runs.csv').read_text() == (tmp_path / 'b' / 'runs.csv').read_text()
    assert a['policies'] == b['policies']


def test_a_study_started_with_the_marker_ahead_sees_it_from_the_first_frame(tmp_path):
    # --start marker_ahead: every run begins with the marker in view (scored from the
    # simulator's truth), where random starts mostly do not; the summary says which
    smc = os.path.join(os.path.dirname(sys.executable), 'smc-ros')
    views, rows = {}, {}
    for start in ('random', 'marker_ahead'):
        out = subprocess.run([smc, 'experiment', 'ch4-study1', '--seeds', '1', '--runs', '6',
                              '--time-limit', '1', '--policies', 'random', '--start', start,
                              '--workers', '1', '--out', str(tmp_path / start)],
                             capture_output=True, text=True, timeout=300)
        assert out.returncode == 0, out.stderr
        with open(tmp_path / start / 'runs.csv') as f:
            rows[start] = list(csv.DictReader(f))
        views[start] = [float(r['time_in_view_s']) for r in rows[start]]
        summary = json.loads((tmp_path / start / 'summary.json').read_text())
        assert summary['start'] == start
    assert all(v >= 0.1 for v in views['marker_ahead']), views
    assert any(v == 0.0 for v in views['random']), views
    # where the marker was at each start: off the camera's axis by at most the start's
    # 20 degrees and the camera's offset, every run its own; out of view, no bearing
    starts = [float(r['start_bearing_deg']) for r in rows['marker_ahead']]
    assert all(abs(b) <= 30.0 for b in starts) and len(set(starts)) == len(starts), starts
    assert all(math.isnan(float(r['start_bearing_deg'])) for r in rows['random']
               if float(r['time_in_view_s']) == 0.0)
    # the marker in view in every run: from the second on, each run is scored on whether
    # its states told the marker's bearing (the first has no earlier runs to tell from)
    told = [(float(r['bearing_state']), float(r['bearing_base'])) for r in rows['marker_ahead']]
    assert all(math.isnan(x) for x in told[0]), told
    assert all(0.0 <= x <= 1.0 for pair in told[1:] for x in pair), told
    assert 0 <= summary['policies']['random']['bearing_state_runs_last5'] <= 1
    assert (tmp_path / 'marker_ahead' / 'bearing.png').stat().st_size > 10_000


def test_cli_help_piped_into_head_ends_quietly():
    smc = os.path.join(os.path.dirname(sys.executable), 'smc-ros')
    for args in ('--help', 'experiment --help'):
        out = subprocess.run(f'{smc} {args} | head -1', shell=True, capture_output=True,
                             text=True, timeout=60)
        assert out.stdout.strip() and 'Traceback' not in out.stderr, out.stderr


def test_cli_refuses_bad_arguments(tmp_path):
    smc = os.path.join(os.path.dirname(sys.executable), 'smc-ros')
    out = subprocess.run([smc, 'experiment', 'ch9', '--out', str(tmp_path)],
                         capture_output=True, text=True)
    assert out.returncode == 2 and "invalid choice: 'ch9'" in out.stderr
    out = subprocess.run([smc, 'experiment', 'ch4-study1', '--seeds', '0', '--out',
                          str(tmp_path)], capture_output=True, text=True)
    assert out.returncode == 2 and '--seeds must be at least 1' in out.stderr
    for bad, message in ((['--set', 'learner.gama=0.9'], "unknown learner parameter(s) ['gama']"),
                         (['--set', 'learner.gamma=1.5'], 'gamma must be in [0.01, 0.9999]'),
                         (['--set', 'gamma=0.9'], 'wants learner.NAME=VALUE'),
                         (['--set', 'learner.seed=3'], "a study sets ['seed'] itself")):
        out = subprocess.run([smc, 'experiment', 'ch4-study1', '--out', str(tmp_path), *bad],
                             capture_output=True, text=True)
        assert out.returncode == 2 and message in out.stderr, out.stderr


def test_learner_overrides_reach_the_learner_and_the_summary(tmp_path):
    params = tmp_path / 'p.yaml'
    params.write_text('learner_node:\n  ros__parameters:\n    learner:\n      policy: random\n'
                      '      gamma: 0.9\n      epoch_cost: 2.0\n')
    assert learner_overrides(str(params), ['learner.epsilon=0.2']) == \
        {'gamma': 0.9, 'epoch_cost': 2.0, 'epsilon': 0.2}
    a = run_study('ch4-study2', 1, str(tmp_path / 'a'), StudyConfig(runs=2, time_limit=3.0),
                  learner={'epoch_cost': 2.0})
    assert a['learner']['epoch_cost'] == 2.0 and a['learner']['gamma'] == 0.96
    pre = (tmp_path / 'a' / 'pretrain_runs.csv').read_text().splitlines()
    assert pre[0].startswith('seed,policy,run') and len(pre) == 3
    assert all(line.split(',')[1] == 'pretrain' for line in pre[1:])


@pytest.mark.ros
def test_a_study_runs_through_the_ros_nodes(tmp_path, ros_env):
    smc = os.path.join(os.path.dirname(sys.executable), 'smc-ros')
    out = subprocess.run([smc, 'experiment', 'ch4-study1', '--path', 'ros', '--seeds', '1',
                          '--runs', '2', '--time-limit', '10', '--real-time-factor', '4',
                          '--start', 'marker_ahead', '--out', str(tmp_path)], env=ros_env,
                         capture_output=True, text=True, timeout=300, cwd=str(tmp_path))
    assert out.returncode == 0, out.stderr[-3000:]
    with open(tmp_path / 'runs.csv') as f:
        rows = list(csv.DictReader(f))
    assert {r['policy'] for r in rows} == {'smdp', 'qlearning', 'qlambda', 'random'} and \
        len(rows) == 8
    assert all(int(r['states']) >= 1 for r in rows)
    assert all(int(r['links']) >= 1 for r in rows if r['run'] == '2')      # d_max 6 s
    # the marker starts in view: the second run is scored on the first's states
    assert all(0.0 <= float(r['bearing_state']) <= 1.0 for r in rows if r['run'] == '2')
    assert json.loads((tmp_path / 'summary.json').read_text())['path'] == 'ros'
    assert (tmp_path / 'models' / 'ros-study1-seed0.sqlite').exists()


def test_a_dask_cluster_gives_the_rows_of_the_local_pool(tmp_path):
    # the check: the same study on a real LocalCluster (two worker processes),
    # through the command line, writes the rows the local process pool writes
    from distributed import LocalCluster
    study = StudyConfig(runs=3, time_limit=5.0)
    local = run_study('ch4-study2', 2, str(tmp_path / 'local'), study, workers=2)
    smc = os.path.join(os.path.dirname(sys.executable), 'smc-ros')
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster:
        out = subprocess.run([smc, 'experiment', 'ch4-study2', '--seeds', '2', '--runs', '3',
                              '--time-limit', '5', '--scheduler', cluster.scheduler_address,
                              '--out', str(tmp_path / 'dask')], capture_output=True,
                             text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    for name in ('runs.csv', 'pretrain_runs.csv'):
        a = (tmp_path / 'local' / name).read_text()
        assert a == (tmp_path / 'dask' / name).read_text(), name
        assert len(a.splitlines()) == 1 + 2 * 3 * (2 if name == 'runs.csv' else 1)
    dask = json.loads((tmp_path / 'dask' / 'summary.json').read_text())
    assert dask['criteria'] == local['criteria'] and dask['policies'] == local['policies']
    assert '18/18' in out.stderr           # every run counted: 2 seeds x (fresh, pretrain, reused)
    assert (tmp_path / 'dask' / 'models' / 'study2-reused-seed1.sqlite').exists()


def test_an_unreachable_scheduler_is_a_clear_error(tmp_path):
    smc = os.path.join(os.path.dirname(sys.executable), 'smc-ros')
    out = subprocess.run([smc, 'experiment', 'ch4-study1', '--seeds', '1', '--runs', '1',
                          '--scheduler', 'tcp://127.0.0.1:9', '--scheduler-timeout', '2',
                          '--out', str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert out.returncode == 2
    assert "no Dask scheduler at 'tcp://127.0.0.1:9'" in out.stderr, out.stderr[-2000:]


def test_the_ch5_studies_write_components_affordances_and_bootstrap_from_a_given_model(
        tmp_path):
    out = tmp_path / 'ch5'
    study = StudyConfig(runs=3, time_limit=6.0, arena='multi_object')
    summary = run_study('ch5-distributed', 1, str(out), study, workers=2)
    with open(out / 'runs.csv') as f:
        rows = list(csv.DictReader(f))
    assert {r['policy'] for r in rows} == {'distributed', 'combinatorial'} and len(rows) == 6
    # every distributed run names the component that steered most (a hue class, never an
    # object); the beam column is filled only for a run that reached the goal
    for r in rows:
        if r['policy'] == 'distributed':
            assert r['steered'].startswith('hue')
        assert (r['beam_by'] != '') == (r['reached'] == '1')
    with open(out / 'components.csv') as f:
        comps = list(csv.DictReader(f))
    # the red marker, the floor and walls are told apart from the arena's paint (scoring
    # only): each component seen is one of them
    objects = {c['object'] for c in comps}
    assert objects and objects <= {'marker', 'floor', 'wall_0', 'wall_1', 'wall_2', 'wall_3'}
    assert all(c['component'].startswith('hue') for c in comps)
    for key in ('combinatorial_over_distributed_final_states',
                'seeds_marker_at_least_3x_every_other', 'reached_last5_by_the_marker'):
        assert key in summary['criteria']
    assert (out / 'affordances.png').stat().st_size > 10_000
    assert any(p.startswith('graph_distributed_run3_hue') for p in os.listdir(out))
    # ch5-bootstrap from that run's models: the cyan marker's first runs, fresh and
    # bootstrapped, 3 runs each (the figure's first 5, capped by --runs)
    boot = run_study('ch5-bootstrap', 1, str(tmp_path / 'boot'), study, workers=2,
                     pretrained=str(out))
    with open(tmp_path / 'boot' / 'runs.csv') as f:
        brows = list(csv.DictReader(f))
    assert {r['policy'] for r in brows} == {'fresh', 'bootstrapped'} and len(brows) == 6
    assert 'bootstrapped_over_fresh_first5_pooled_mean' in boot['criteria']
    with pytest.raises(ValueError, match='no model for seed 1'):
        run_study('ch5-bootstrap', 1, str(tmp_path / 'x'), study, first_seed=1,
                  pretrained=str(out))


def test_report_regenerates_a_study_directory_into_one_self_contained_page(tmp_path):
    import shutil

    from smc_ros.cli import main
    repo = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    src = os.path.join(repo, 'docs', 'results', 'study1')
    run_dir = tmp_path / 'study1'
    shutil.copytree(src, run_dir)
    os.remove(run_dir / 'learning_curves.png')           # regenerated from runs.csv
    assert main(['report', str(run_dir)]) == 0
    page = (run_dir / 'report.html').read_text()
    with open(os.path.join(src, 'summary.json')) as f:
        stored = json.load(f)
    with open(run_dir / 'summary.json') as f:
        again = json.load(f)
    # the numbers are the rows' own: the same criteria as the study wrote
    assert again['criteria'] == stored['criteria']
    assert f"{stored['criteria']['late_over_early_median_ratio']:.4g}" in page
    assert (run_dir / 'learning_curves.png').stat().st_size > 10_000
    pngs = [p for p in os.listdir(run_dir) if p.endswith('.png')]
    assert page.count('src="data:image/png;base64,') == len(pngs) >= 3
    assert 'http://' not in page and 'https://' not in page        # nothing fetched
    # the learning curve by block, one row per block, each policy's goals counted from the rows
    with open(run_dir / 'runs.csv') as f:
        rows = list(csv.DictReader(f))
    curve = page[page.index('Learning curve by block'):]
    for first in (1, 16):
        row = curve[curve.index(f'<th>runs {first}-{first + 4}</th>'):]
        row = row[:row.index('</tr>')]
        cells = [c.split('</td>')[0] for c in row.split('<td>')[1:]]
        policies = list(again['policies'])
        for i, policy in enumerate(policies):
            block = [r for r in rows if r['policy'] == policy
                     and first <= int(r['run']) <= first + 4]
            assert cells[2 * i] == f"{sum(int(r['reached']) for r in block)}/{len(block)}"
    assert "'reached':" not in page          # the blocks are a table, not a dict printed
    with pytest.raises(SystemExit) as exc:
        main(['report', str(tmp_path)])                            # no summary.json
    assert exc.value.code == 2


def test_the_ch6_study_learns_on_appearance_states_in_the_natural_arena(tmp_path):
    from smc_ros.studies.vocabulary import train_from_arena
    vocabulary = str(tmp_path / 'vocabulary.npz')
    train_from_arena(vocabulary, n_images=4, n_words=64)
    out = tmp_path / 'ch6'
    summary = run_study('ch6-appearance', 1, str(out),
                        StudyConfig(runs=2, time_limit=4.0, arena='natural'), workers=2,
                        vocabulary=vocabulary, learner={'t_matches': 8})
    with open(out / 'runs.csv') as f:
        rows = list(csv.DictReader(f))
    assert {r['policy'] for r in rows} == {'smdp', 'categories', 'qlearning', 'random'} and \
        len(rows) == 8
    # the appearance states were made from what the camera saw: more than the empty view
    # (a 64-word vocabulary matches loosely: 8 matches keep views of it apart)
    assert all(int(r['states']) >= 2 for r in rows if r['policy'] != 'random')
    # reading B's components each have their own states: no one state to tell the bearing
    assert all(r['bearing_state'] == 'nan' for r in rows if r['policy'] == 'categories')
    assert 'reached_last5_at_least_0.70' in summary['criteria']
    assert 'reached_last5_at_least_0.70' in summary['criteria']['categories']
    from smc_ros.models.appearance_states import vocabulary_fingerprint
    from smc_ros.perception.appearance import VocabularyFile
    assert summary['vocabulary'] == {   # which words the states are made of
        'file': vocabulary, 'words': vocabulary_fingerprint(VocabularyFile.load(vocabulary).words),
        'keypoint': 'centroid', 'max_span': 1.0, 'border': 'drop', 'patch': 31,
        'cooccurrence_frame_pairs': None}
    assert (out / 'traversals_smdp_run2.png').stat().st_size > 5_000
    # reading B has a component per word seen: the graphs drawn are the 8 likeliest only
    with open(out / 'components.csv') as f:
        assert sum(r['policy'] == 'categories' for r in csv.DictReader(f)) > 8
    drawn = list(out.glob('graph_categories_run2_*.png'))
    assert 0 < len(drawn) <= 8


def test_the_table_6_1_sweep_is_27_jobs_and_its_table_is_their_rows():
    from smc_ros.studies.protocol import POLICIES, Job, RunRecord, stages_of
    from smc_ros.studies.summary import table_6_1
    settings = POLICIES['ch6-sweep']
    assert len(settings) == 27 == len(set(settings))
    cfg = stages_of(Job('ch6-sweep', 0, 'TI0.8-Tm10-v0.0025', StudyConfig(), '/tmp'))[0].learner
    assert (cfg.model, cfg.t_i, cfg.t_matches, cfg.v_feature) == ('appearance', 0.8, 10, 0.0025)
    rows = [RunRecord(s, 'TI1.0-Tm3-v0.0004', r, t, int(t < 120), 0, 0.0, 10, 20,
                      recurrent=0.5 * (r - 1), bearing_state=0.6 if r > 1 else float('nan'),
                      bearing_base=0.4 + 0.1 * s)
            for s in (0, 1) for r, t in ((1, 120.0), (2, 30.0))]
    stats = [{'seed': s, 'policy': 'TI1.0-Tm3-v0.0004', 'nodes': 10 + s, 'links': 20,
              'mean_traversals': 2.0, 'median_traversals': 1.0,
              'links_traversed_once_pct': 50.0 + 10 * s} for s in (0, 1)]
    (row,) = table_6_1(rows, stats, settings)
    assert row == {'setting': 'TI1.0-Tm3-v0.0004', 'nodes': 10.5, 'links': 20.0,
                   'mean_traversals': 2.0, 'median_traversals': 1.0,
                   'links_traversed_once_pct': 55.0, 'median_time_to_goal_s': 75.0,
                   'reached': 0.5, 'recurrent_last5': 0.25,
                   'bearing_state_minus_base_last5': 0.15}


def test_reporting_a_sweep_directory_again_keeps_its_table_6_1(tmp_path):
    # `smc-ros report DIR` rewrites summary.json from the rows: the table must come back
    from smc_ros.studies.protocol import RunRecord
    from smc_ros.studies.report import regenerate
    from smc_ros.studies.summary import write_csv, write_tables
    setting = 'TI0.6-Tm5-v0.01'
    write_csv(tmp_path / 'runs.csv', [RunRecord(0, setting, r, 50.0, 1, 0, 1.0, 4, 6)
                                      for r in (1, 2)])
    write_tables(str(tmp_path), [], [{'seed': 0, 'policy': setting, 'nodes': 4, 'links': 6,
                                      'mean_traversals': 1.5, 'median_traversals': 1.0,
                                      'links_traversed_once_pct': 50.0}])
    (tmp_path / 'summary.json').write_text(json.dumps({'study': 'ch6-sweep', 'runs': 2}))
    regenerate(str(tmp_path))
    (row,) = json.loads((tmp_path / 'summary.json').read_text())['table_6_1']
    assert row['setting'] == setting and row['nodes'] == 4.0 and row['reached'] == 1.0


def test_killing_a_study_ends_its_workers(tmp_path):
    """SIGKILL to `smc-ros experiment` (as a scheduler or `kill -9` sends it) leaves no pool
    worker computing on."""
    import signal
    import subprocess
    import sys
    import time

    def children(pid):
        out = []
        for d in os.listdir('/proc'):
            if d.isdigit():
                try:
                    with open(f'/proc/{d}/stat') as f:
                        fields = f.read().rsplit(')', 1)[1].split()
                except OSError:
                    continue
                if int(fields[1]) == pid:
                    out.append(int(d))
        return out

    def alive(pid):
        try:
            with open(f'/proc/{pid}/stat') as f:
                return f.read().rsplit(')', 1)[1].split()[0] != 'Z'
        except OSError:
            return False
    proc = subprocess.Popen([sys.executable, '-m', 'smc_ros.cli', 'experiment', 'ch4-study1',
                             '--seeds', '2', '--runs', '200', '--workers', '2', '--out',
                             str(tmp_path / 'study')], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        workers = []
        while time.monotonic() < deadline and len(workers) < 2:
            workers = [c for c in children(proc.pid)
                       if 'spawn_main' in open(f'/proc/{c}/cmdline').read()]
            time.sleep(0.2)
        assert len(workers) == 2, 'the pool did not start'
        time.sleep(2.0)                          # the workers are running jobs
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
        deadline = time.monotonic() + 15
        while time.monotonic() < deadline and any(alive(w) for w in workers):
            time.sleep(0.2)
        assert not any(alive(w) for w in workers)
    finally:
        if proc.poll() is None:
            proc.kill()


def test_a_study_runs_only_the_policies_asked_for_and_refuses_others(tmp_path):
    smc = os.path.join(os.path.dirname(sys.executable), 'smc-ros')
    out = subprocess.run([smc, 'experiment', 'ch4-study1', '--seeds', '1', '--runs', '2',
                          '--time-limit', '3', '--policies', 'qlambda,smdp', '--out',
                          str(tmp_path / 'a')], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    with open(tmp_path / 'a' / 'runs.csv') as f:
        assert [r['policy'] for r in csv.DictReader(f)] == ['smdp'] * 2 + ['qlambda'] * 2
    out = subprocess.run([smc, 'experiment', 'ch4-study1', '--policies', 'ppo', '--out',
                          str(tmp_path / 'b')], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "ch4-study1 has no policy ['ppo']" in out.stderr


def test_the_summary_says_whether_late_runs_beat_random_beyond_chance():
    # reached_last5_minus_random: seed by seed (the same starts), a policy's share of runs
    # 16-20 reaching the goal minus random's, with a 95% bootstrap interval over seeds
    from smc_ros.studies.protocol import RunRecord
    from smc_ros.studies.summary import summarise
    late = {'smdp': (5, 4, 5, 3), 'qlearning': (1, 2, 0, 1), 'random': (1, 1, 1, 1)}
    rows = [RunRecord(seed, p, r, 10.0 if hit else 120.0, int(hit), 0, 0.0, 1, 1)
            for p, hits in late.items() for seed, n in enumerate(hits)
            for r in range(1, 21) for hit in [r > 15 and r - 15 <= n]]
    s = summarise('ch6-appearance', rows, StudyConfig())['reached_last5_minus_random']
    assert set(s) == {'smdp', 'qlearning'}
    assert s['smdp']['mean'] == pytest.approx((4 + 3 + 4 + 2) / 20) and s['smdp']['seeds'] == 4
    assert 0 < s['smdp']['ci95'][0] <= s['smdp']['mean'] <= s['smdp']['ci95'][1]
    assert s['qlearning']['mean'] == 0.0
    assert s['qlearning']['ci95'][0] < 0 < s['qlearning']['ci95'][1]
    assert 'reached_last5_minus_random' not in summarise(
        'ch6-appearance', [r for r in rows if r.policy != 'random'], StudyConfig())


def test_the_q_lambda_sweep_reports_each_setting_and_picks_the_fastest():
    from smc_ros.studies.protocol import POLICIES, Job, RunRecord, stages_of
    from smc_ros.studies.summary import summarise
    settings = POLICIES['ch4-qsweep']
    assert len(settings) == len(set(settings)) == 8
    cfg = stages_of(Job('ch4-qsweep', 0, 'a0.5-l0.9-e0.2', StudyConfig(), '/tmp'))[0].learner
    assert (cfg.policy, cfg.alpha, cfg.trace_lambda, cfg.epsilon) == \
        ('qlearning', 0.5, 0.9, 0.2)
    rows = [RunRecord(0, p, r, t, int(t < 120), 0, 0.0, 1, 1)
            for p, late in (('a0.1-l0.0-e0.05', 120.0), ('a0.5-l0.9-e0.2', 40.0))
            for r, t in ((1, 120.0), (2, 120.0), (3, late), (4, late / 2))]
    s = summarise('ch4-qsweep', rows, StudyConfig(runs=4))
    assert s['sweep']['a0.5-l0.9-e0.2'] == {'mean_time_second_half_s': 30.0,
                                           'median_time_second_half_s': 30.0,
                                           'reached_second_half': 1.0}
    assert s['sweep']['a0.1-l0.0-e0.05']['reached_second_half'] == 0.5
    assert s['best'] == 'a0.5-l0.9-e0.2'


def test_sample_efficiency_counts_runs_and_robot_minutes_to_the_smdps_late_median():
    """Hand-made rows: the SMDP's runs 16-20 take 20 s; a baseline's rolling median (5 runs)
    first gets to 20 s at its run 28; another never does."""
    from smc_ros.studies.efficiency import sample_efficiency
    from smc_ros.studies.protocol import RunRecord

    def rows(policy, times):
        return [RunRecord(s, policy, r, t, int(t < 120), 0, 0.0, 1, 1)
                for s in (0, 1) for r, t in enumerate(times, 1)]
    smdp = [120.0] * 5 + [60.0] * 5 + [20.0] * 10
    slow = [120.0] * 25 + [20.0] * 15
    never = [120.0] * 40
    eff = sample_efficiency(rows('smdp', smdp) + rows('qlambda', slow) + rows('random', never))
    assert eff['target_median_s'] == 20.0
    s, q, r = (eff['policies'][p] for p in ('smdp', 'qlambda', 'random'))
    # a window of 5 runs pooled over seeds has its median at 20 s once 3 of the 5 are:
    # smdp at run 13 (runs 9-13), with the robot minutes per seed up to then
    assert s['reached_at_run'] == 13
    assert s['robot_minutes'] == pytest.approx((5 * 120 + 5 * 60 + 3 * 20) / 60)
    assert q['reached_at_run'] == 28
    assert q['robot_minutes'] == pytest.approx((25 * 120 + 3 * 20) / 60)
    assert q['minutes_over_reference'] == pytest.approx(q['robot_minutes'] / s['robot_minutes'],
                                                        abs=1e-3)
    assert r['reached_at_run'] is None and r['best_rolling_median_s'] == 120.0
    assert r['minutes_over_reference'] is None and r['runs'] == 40


def test_the_ch5_criteria_count_the_seeds_where_the_marker_is_likeliest_and_highest():
    from smc_ros.studies.protocol import RunRecord
    from smc_ros.studies.summary import summarise
    study = StudyConfig(runs=10, arena='multi_object')
    rows = [RunRecord(s, p, r, t, int(t < 120), 0, 0.0, 5, 9, 'hue0', 'marker' if t < 120 else '')
            for s in (0, 1) for p, t in (('distributed', 60.0), ('combinatorial', 120.0))
            for r in range(1, 11)]

    def comp(seed, obj, a, p):
        return {'seed': seed, 'policy': 'distributed', 'component': obj, 'object': obj,
                'affordance': a, 'reach_probability_30s': p}
    # seed 0: the marker's P is the highest, its A is not 3x a wall's; seed 1: a wall's P wins
    # seed 2: the floor's A is above the marker's
    comps = [comp(0, 'marker', 0.9, 0.95), comp(0, 'wall_0', 0.8, 0.4),
             comp(1, 'marker', 0.9, 0.5), comp(1, 'wall_0', 0.2, 0.6),
             comp(2, 'marker', 0.3, 0.9), comp(2, 'floor', 0.4, 0.1)]
    c = summarise('ch5-distributed', rows, study, comps)['criteria']
    assert c['seeds_marker_reach_probability_highest'] == 2
    assert c['seeds_marker_at_least_3x_every_other'] == 1          # seed 1: 0.9 / 0.2
    assert c['seeds_marker_affordance_highest'] == 2               # seeds 0 and 1
    assert c['reached_runs_first10'] == {'distributed': 1.0, 'combinatorial': 0.0}
    assert c['mean_time_runs_first10_s'] == {'distributed': 60.0, 'combinatorial': 120.0}


def test_plots_take_policies_with_different_numbers_of_runs(tmp_path):
    """A 200-run baseline beside 20-run learners (the sample-efficiency study): every
    policy drawn over its own runs, the efficiency figure on one time axis."""
    from smc_ros.studies.plots import plot_study
    from smc_ros.studies.protocol import RunRecord
    rows = [RunRecord(s, 'smdp', r, 120.0 / r, 1, 0, 1.0, 10, 20) for s in (0, 1)
            for r in range(1, 21)] + \
        [RunRecord(0, 'dqn', r, 120.0 if r < 30 else 20.0, int(r >= 30), 0, 1.0, 0, 0)
         for r in range(1, 61)]
    plot_study('ch4-study1', rows, {}, str(tmp_path), StudyConfig(runs=20))
    assert (tmp_path / 'learning_curves.png').stat().st_size > 10_000
    assert (tmp_path / 'sample_efficiency.png').stat().st_size > 10_000


def test_the_ros_path_gives_the_learner_node_the_stages_q_lambda_setting():
    from smc_ros.studies.protocol import QLAMBDA, Job, stages_of
    from smc_ros.studies.ros_path import learner_parameters
    stage = stages_of(Job('ch4-study1', 0, 'qlambda', StudyConfig(), '/tmp'))[0]
    got = {p.name: p.value for p in learner_parameters(stage, None)}
    assert got['learner.policy'] == 'qlearning'
    assert (got['learner.alpha'], got['learner.trace_lambda'], got['learner.epsilon']) == \
        (QLAMBDA['alpha'], QLAMBDA['trace_lambda'], QLAMBDA['epsilon'])


def test_every_learner_in_a_figure_has_a_colour_of_its_own():
    # a sweep's setting beside study 1's learners (the sample-efficiency figure) once drew
    # in the SMDP's blue
    from smc_ros.studies.plots import _colours
    policies = ['smdp', 'random', 'dqn', 'a0.9-l0.9-e0.2', 'qlambda', 'a0.5-l0.9-e0.2']
    c = _colours(policies)
    assert set(c) == set(policies) and len(set(c.values())) == len(policies)
    assert c['smdp'] == 'tab:blue' and c['dqn'] == 'tab:red'


def test_a_study_accepts_exactly_the_simulators_arenas_and_starts():
    # StudyConfig keeps its own lists (the studies' protocol imports no simulator): held equal
    from dataclasses import fields

    from smc_sim import WorldConfig
    from smc_sim.arenas import ARENAS
    choices = {f.name: f.metadata['choices'] for f in fields(StudyConfig)}
    assert tuple(choices['arena']) == ARENAS
    world = {f.name: f.metadata['choices'] for f in fields(WorldConfig)}
    assert tuple(choices['start']) == tuple(world['start'])


def test_a_study_stopped_part_way_resumes_without_running_its_finished_jobs_again(tmp_path):
    """Kill `smc-ros experiment` once its first job is back; `--resume` keeps that job's runs,
    runs only the other, and the study's rows are those of a run never stopped."""
    import signal
    import time
    out = tmp_path / 'study'
    args = ['ch4-study1', '--seeds', '2', '--runs', '4', '--time-limit', '15', '--policies',
            'smdp', '--workers', '1', '--out', str(out)]
    proc = subprocess.Popen([sys.executable, '-m', 'smc_ros.cli', 'experiment', *args],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline and not (
                (out / 'jobs').is_dir() and any(p.suffix == '.pkl'
                                                for p in (out / 'jobs').iterdir())):
            time.sleep(0.05)
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert not (out / 'runs.csv').exists(), 'the study ended before it was stopped'
    kept = sorted(p.name for p in (out / 'jobs').iterdir() if p.suffix == '.pkl')
    assert kept == ['ch4-study1-seed0-smdp.pkl']
    before = (out / 'jobs' / kept[0]).stat().st_mtime_ns
    res = subprocess.run([sys.executable, '-m', 'smc_ros.cli', 'experiment', *args,
                          '--resume'], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert 'resume: 1 of 2 jobs already done' in res.stderr
    assert (out / 'jobs' / kept[0]).stat().st_mtime_ns == before     # not run again
    assert json.loads((out / 'summary.json').read_text())['resumed_jobs'] == 1
    whole = tmp_path / 'whole'
    run_study('ch4-study1', 2, str(whole), StudyConfig(runs=4, time_limit=15.0),
              workers=1, policies=['smdp'])
    assert (out / 'runs.csv').read_text() == (whole / 'runs.csv').read_text()


def test_resume_runs_again_a_job_whose_file_is_damaged_or_from_other_settings(tmp_path,
                                                                               capsys):
    out = tmp_path / 'study'
    study = StudyConfig(runs=2, time_limit=3.0)
    run_study('ch4-study1', 2, str(out), study, workers=2, policies=['random'])
    first = (out / 'runs.csv').read_text()
    (out / 'jobs' / 'ch4-study1-seed1-random.pkl').write_bytes(b'not a pickle')
    capsys.readouterr()
    summary = run_study('ch4-study1', 2, str(out), study, workers=1, policies=['random'],
                        resume=True)
    err = capsys.readouterr().err
    assert 'seed1-random.pkl does not load' in err and '1 of 2 jobs already done' in err
    assert summary['resumed_jobs'] == 1 and (out / 'runs.csv').read_text() == first
    longer = StudyConfig(runs=2, time_limit=4.0)
    summary = run_study('ch4-study1', 2, str(out), longer, workers=1, policies=['random'],
                        resume=True)
    err = capsys.readouterr().err
    assert 'run with other settings' in err and '0 of 2 jobs already done' in err
    assert 'resumed_jobs' not in summary
    assert {float(r['time_to_goal_s']) for r in csv.DictReader(open(out / 'runs.csv'))} \
        != {float(r['time_to_goal_s']) for r in csv.DictReader(first.splitlines())}


def test_a_fixed_scene_study_keeps_the_objects_over_a_seeds_runs(tmp_path):
    # --scene fixed through the study's own loop (run_job on the fast path): the objects
    # stand where run 1 found them in every run of the seed, the robot starts elsewhere
    from smc_ros.studies.fast_path import FastPath
    from smc_ros.studies.protocol import Job, run_job
    seen = {}
    for scene in ('fixed', 'random'):
        study = StudyConfig(runs=3, time_limit=1.0, arena='natural', scene=scene)
        path = FastPath(study)
        reset, placed = path.reset, []

        def recording_reset(world_seed, scene_seed=None, reset=reset, placed=placed):
            reset(world_seed, scene_seed)
            placed.append((dict(path._info['objects']), tuple(path._info['robot_pose'])))

        path.reset = recording_reset
        try:
            run_job(Job('ch4-study1', 2, 'random', study, str(tmp_path / scene)), path)
        finally:
            path.world.close()
        seen[scene] = placed
    objects = [o for o, _ in seen['fixed']]
    assert len(objects) == 3 and all(o == objects[0] for o in objects)
    assert len({pose for _, pose in seen['fixed']}) == 3
    assert len({tuple(sorted(o.items())) for o, _ in seen['random']}) == 3


def test_a_marker_ahead_study_starts_at_its_start_distance(tmp_path):
    # --start-distance through the study's own loop: each run's reset puts the marker that
    # far ahead of the axle; the summary records it, and the CLI refuses what the world would
    from smc_ros.cli import main
    from smc_ros.studies.fast_path import FastPath
    from smc_ros.studies.protocol import Job, run_job
    seen = {}
    for distance in ((0.8, 1.4), (0.5, 0.55)):
        study = StudyConfig(runs=4, time_limit=1.0, arena='natural', start='marker_ahead',
                            start_distance=distance)
        path = FastPath(study)
        reset, found = path.reset, []

        def recording_reset(world_seed, scene_seed=None, reset=reset, found=found):
            reset(world_seed, scene_seed)
            x, y, _ = path._info['robot_pose']
            mx, my = path._info['objects']['marker']
            found.append(math.hypot(mx - x, my - y))

        path.reset = recording_reset
        try:
            run_job(Job('ch4-study1', 1, 'random', study, str(tmp_path / str(distance))), path)
        finally:
            path.world.close()
        seen[distance] = found
    assert len(seen[(0.5, 0.55)]) == 4 and all(0.5 <= d <= 0.55 for d in seen[(0.5, 0.55)])
    assert all(0.8 <= d <= 1.4 for d in seen[(0.8, 1.4)]) and max(seen[(0.8, 1.4)]) > 0.55
    summary = run_study('ch4-study1', 1, str(tmp_path / 'close'),
                        StudyConfig(runs=1, time_limit=1.0, start='marker_ahead',
                                    start_distance=(0.5, 0.55), camera='auto'),
                        policies=['random'])
    assert summary['start_distance'] == [0.5, 0.55] and summary['camera'] == 'auto'
    auto = world_config(StudyConfig(camera='auto'))      # what --camera auto asks the world
    assert auto.auto_exposure and auto.white_balance_jitter == AUTO_WHITE_BALANCE_JITTER
    assert not world_config(StudyConfig()).auto_exposure
    with pytest.raises(SystemExit) as refused:
        main(['experiment', 'ch4-study1', '--start', 'marker_ahead', '--start-distance',
              '0.5,9', '--out', str(tmp_path / 'far')])
    assert refused.value.code == 2 and not (tmp_path / 'far').exists()


def test_seeds_run_apart_and_merged_report_as_one_study(tmp_path):
    """Two seeds run on their own, merged by `smc-ros report --merge`, give the rows and the
    criteria of the two-seed study; a policy can be taken alone from a directory; rows
    in two sources, or sources of other time limits or starts, are refused."""
    from smc_ros.cli import main
    study = StudyConfig(runs=3, time_limit=4.0)
    for s in (0, 1):
        run_study('ch4-study1', 1, str(tmp_path / f'seed{s}'), study, first_seed=s,
                  policies=['smdp', 'random'])
    run_study('ch4-study1', 2, str(tmp_path / 'both'), study, policies=['smdp', 'random'])
    assert main(['report', '--merge', str(tmp_path / 'm'), str(tmp_path / 'seed0'),
                 str(tmp_path / 'seed1')]) == 0
    assert (tmp_path / 'm' / 'runs.csv').read_text() == \
        (tmp_path / 'both' / 'runs.csv').read_text()
    merged = json.loads((tmp_path / 'm' / 'summary.json').read_text())
    both = json.loads((tmp_path / 'both' / 'summary.json').read_text())
    assert merged['criteria'] == both['criteria'] and merged['seeds'] == 2
    assert merged['start'] == 'random'
    assert merged['merged_from'] == [str(tmp_path / 'seed0'), str(tmp_path / 'seed1')]
    assert (tmp_path / 'm' / 'report.html').exists()
    assert (tmp_path / 'm' / 'learning_curves.png').stat().st_size > 10_000

    assert main(['report', '--merge', str(tmp_path / 'p'), f'{tmp_path / "seed0"}:smdp',
                 str(tmp_path / 'seed1')]) == 0
    rows = list(csv.DictReader(open(tmp_path / 'p' / 'runs.csv')))
    assert {(r['seed'], r['policy']) for r in rows} == \
        {('0', 'smdp'), ('1', 'smdp'), ('1', 'random')}
    # one policy run two ways, side by side: seed 0's smdp renamed, each with its own
    # interval against random and its own graph snapshots
    assert main(['report', '--merge', str(tmp_path / 'two'), str(tmp_path / 'both'),
                 f'{tmp_path / "seed0"}:smdp=smdp_b']) == 0
    rows = list(csv.DictReader(open(tmp_path / 'two' / 'runs.csv')))
    assert sorted({(r['seed'], r['policy']) for r in rows}) == \
        [('0', 'random'), ('0', 'smdp'), ('0', 'smdp_b'), ('1', 'random'), ('1', 'smdp')]
    assert [r['time_to_goal_s'] for r in rows if r['policy'] == 'smdp_b'] == \
        [r['time_to_goal_s'] for r in csv.DictReader(open(tmp_path / 'seed0' / 'runs.csv'))
         if r['policy'] == 'smdp']
    two = json.loads((tmp_path / 'two' / 'summary.json').read_text())
    assert set(two['policies']) == {'smdp', 'smdp_b', 'random'}
    assert two['reached_last5_minus_random']['smdp_b']['seeds'] == 1
    graphs = json.loads((tmp_path / 'two' / 'graphs.json').read_text())
    assert any(k.startswith('smdp_b_run') for k in graphs) and \
        any(k.startswith('smdp_run') for k in graphs)

    run_study('ch4-study1', 1, str(tmp_path / 'longer'), StudyConfig(runs=3, time_limit=5.0),
              first_seed=2, policies=['random'])
    run_study('ch4-study1', 1, str(tmp_path / 'ahead'),
              StudyConfig(runs=3, time_limit=4.0, start='marker_ahead'), first_seed=3,
              policies=['random'])
    run_study('ch4-study1', 1, str(tmp_path / 'fixed'),
              StudyConfig(runs=3, time_limit=4.0, scene='fixed'), first_seed=4,
              policies=['random'])
    assert json.loads((tmp_path / 'fixed' / 'summary.json').read_text())['scene'] == 'fixed'
    older = tmp_path / 'older'            # a summary from before start and scene were kept
    shutil.copytree(tmp_path / 'ahead', older)
    summary = json.loads((older / 'summary.json').read_text())
    for key in ('start', 'start_distance', 'scene'):
        summary.pop(key)
    (older / 'summary.json').write_text(json.dumps(summary))
    for name, source, words in (('voc_a', 'seed0', '64x32:aaaa'), ('voc_b', 'seed1',
                                                                   '64x32:bbbb')):
        shutil.copytree(tmp_path / source, tmp_path / name)   # as if of two vocabularies
        summary = json.loads((tmp_path / name / 'summary.json').read_text())
        summary['vocabulary'] = {'words': words}
        (tmp_path / name / 'summary.json').write_text(json.dumps(summary))
    # voc_a names no floor colours, as summaries did before the perception node's defaults
    # became chroma and median (2026-12-25): it ran at rgb and none, so it merges with a
    # study that says so and not with one at the new defaults
    for name, classes, balance in (('voc_rgb', 'rgb', 'none'), ('voc_chroma', 'chroma',
                                                               'median')):
        shutil.copytree(tmp_path / 'seed1', tmp_path / name)
        summary = json.loads((tmp_path / name / 'summary.json').read_text())
        summary.update(vocabulary={'words': '64x32:aaaa'},
                       appearance={'floor_colour_balance': balance,
                                   'floor_colour_classes': classes})
        (tmp_path / name / 'summary.json').write_text(json.dumps(summary))
    assert main(['report', '--merge', str(tmp_path / 'voc_ok'), str(tmp_path / 'voc_a'),
                 str(tmp_path / 'voc_rgb')]) == 0
    run_study('ch4-study1', 1, str(tmp_path / 'close'),
              StudyConfig(runs=3, time_limit=4.0, start='marker_ahead',
                          start_distance=(0.5, 0.6)), first_seed=4, policies=['random'])
    with pytest.raises(ValueError, match='fast path only'):      # the sim node takes a seed
        run_study('ch4-study1', 1, str(tmp_path / 'r'), StudyConfig(runs=1, scene='fixed'),
                  ros_real_time_factor=4.0)
    for sources, says in (([tmp_path / 'seed0', tmp_path / 'both'], 'both have seed 0'),
                          ([tmp_path / 'seed0', tmp_path / 'fixed'], 'scene fixed'),
                          ([tmp_path / 'seed0', tmp_path / 'longer'], 'do not compare'),
                          ([tmp_path / 'seed0', tmp_path / 'ahead'], 'start marker_ahead'),
                          ([tmp_path / 'ahead', tmp_path / 'close'], 'start_distance'),
                          ([tmp_path / 'close', tmp_path / 'older'], 'start random'),
                          ([tmp_path / 'fixed', tmp_path / 'older'], 'scene'),
                          ([tmp_path / 'voc_a', tmp_path / 'voc_b'],
                           'different vocabularies'),
                          ([tmp_path / 'voc_a', tmp_path / 'voc_chroma'],
                           "'floor_colour_classes': 'chroma'"),
                          ([tmp_path / 'seed0'], 'at least two'),
                          ([f'{tmp_path / "seed0"}:dqn', tmp_path / 'seed1'], 'no runs of'),
                          ([f'{tmp_path / "seed0"}:smdp=a b', tmp_path / 'seed1'],
                           'POLICY=NAME'),
                          ([tmp_path / 'both', f'{tmp_path / "seed0"}:random=smdp'],
                           'both have seed 0')):
        res = subprocess.run([sys.executable, '-m', 'smc_ros.cli', 'report', '--merge',
                              str(tmp_path / 'x'), *map(str, sources)],
                             capture_output=True, text=True, timeout=120)
        assert res.returncode == 2 and says in res.stderr, res.stderr


def test_the_posmdp_params_file_gives_a_study_the_settings_of_the_readmes_ch7_figure():
    """config/posmdp.yaml is what the README's online Ch.7 figure ran: every learner setting
    that study ran with away from the defaults, at its value (the study sets the model per
    policy itself), read from the results folder the figure comes from."""
    from dataclasses import asdict

    from smc_ros.models.agent import LearnerConfig
    repo = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    given = learner_overrides(os.path.join(repo, 'config', 'posmdp.yaml'), [])
    assert given.pop('model') == 'posmdp'           # for the nodes; a study sets its own
    with open(os.path.join(repo, 'docs', 'results',
                           'ch7-colour-localiser-defaults-fixed-295', 'summary.json')) as f:
        ran = json.load(f)['learner']
    defaults = asdict(LearnerConfig())
    away = {k: v for k, v in ran.items() if k != 'model' and v != defaults[k]}
    assert given == away
