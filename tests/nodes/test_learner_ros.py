"""The SMDP learner node across processes: crash safety, and the same decisions as the
fast path for the same observation stream."""

import os
import signal
import sqlite3

import pytest

from smc_ros.models.model_store import read_links

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

pytestmark = pytest.mark.ros


def _fields(status):
    return {kv.key: kv.value for kv in status.values}


def test_sigkill_mid_study_keeps_every_committed_link_and_learning_resumes(
        start_node, probe, tmp_path):
    from diagnostic_msgs.msg import DiagnosticStatus
    from visualization_msgs.msg import MarkerArray

    from smc_msg_bridge import qos
    model = str(tmp_path / 'model.sqlite')
    statuses, graphs = [], []
    probe.create_subscription(DiagnosticStatus, 'smc/status', statuses.append, qos.SENSOR_SUB)
    probe.create_subscription(MarkerArray, 'smc/graph', graphs.append, 1)
    start_node('smc_sim.node', '-p', 'sim_node:real_time_factor:=3.0')
    start_node('smc_ros.nodes.perception_node')
    learner = start_node('smc_ros.nodes.learner_node', '-p', f'learner_node:model_path:={model}',
                         name='learner_first')

    def epochs():
        return int(_fields(statuses[-1]).get('epochs', 0)) if statuses else 0

    probe.spin_until(lambda: epochs() >= 20, 90, '20 decision epochs')
    status = statuses[-1]
    f = _fields(status)
    # legible at a glance: one line with the state, action, model size, epochs, value, goals
    for key in ('state', 'action', 'states', 'links', 'epochs', 'value', 'goals'):
        assert f'{key} ' in status.message and key in f
    probe.spin_until(lambda: graphs, 10, 'the graph markers')
    ns = {m.ns for m in graphs[-1].markers}
    assert {'states', 'links'} <= ns

    learner.signal(signal.SIGKILL)
    learner.proc.wait(10)
    reported = max(int(_fields(s)['epochs']) for s in statuses)
    links = read_links(model)
    committed = sum(n for n, _ in links.values())
    # every epoch the learner reported had been committed before the report went out
    assert committed >= reported >= 20

    statuses.clear()
    again = start_node('smc_ros.nodes.learner_node', '-p', f'learner_node:model_path:={model}',
                       name='learner_second')
    probe.spin_until(lambda: epochs() >= committed + 5, 90, 'learning to resume')
    assert f'{committed} epochs)' in again.log()
    after = read_links(model)
    for key, (n, _) in links.items():
        assert key in after and after[key][0] >= n
    assert sum(n for n, _ in after.values()) > committed


@pytest.mark.parametrize('model, arena', [('single', 'single_object'),
                                          ('distributed', 'multi_object')])
def test_fast_path_and_ros_path_make_the_same_decisions(start_node, probe, model, arena):
    from builtin_interfaces.msg import Time
    from diagnostic_msgs.msg import DiagnosticStatus
    from sensor_msgs.msg import PointCloud2, Range
    from std_msgs.msg import Header

    from smc_msg_bridge import qos
    from smc_msg_bridge.beam import beam_to_range
    from smc_msg_bridge.observation import observation_to_cloud
    from smc_ros.models.agent import LearnerConfig
    from smc_ros.models.distributed import make_learner
    from smc_ros.models.exploration import default_primitives
    from smc_ros.models.planner import Goal
    from smc_ros.perception.colour import ColourConfig, find_components
    from smc_ros.perception.observation import ros_time, stamp_seconds
    from smc_sim import PioneerWorld, WorldConfig

    # the fast path: world and learner in lock-step
    world = PioneerWorld(WorldConfig(arena=arena, control_dt=0.1))
    agent = make_learner(default_primitives(), LearnerConfig(seed=7, model=model), Goal('beam'))
    stream = []
    try:
        obs, info = world.reset(seed=1234)
        t = 0.0
        for _ in range(400):
            o = find_components(obs['image'], ColourConfig(), stamp=t)
            prim = agent.step(t, o, obs['beam'])
            stream.append((t, o, obs['beam'], prim.name))
            if agent.at_goal:
                break
            obs, _, _, _, info = world.step((prim.v, prim.omega))
            t = stamp_seconds(*ros_time(info['sim_time']))
    finally:
        world.close()
    assert agent.epochs >= 10 and len({a for *_, a in stream}) >= 3, agent.epochs

    # the ROS path: the same observations and beam readings, as messages, to the node
    statuses = {}
    probe.create_subscription(DiagnosticStatus, 'smc/status',
                              lambda m: statuses.__setitem__(_fields(m)['stamp'], m),
                              qos.SENSOR_SUB)
    pub_obs = probe.create_publisher(PointCloud2, 'smc/observation', qos.SENSOR_PUB)
    pub_beam = probe.create_publisher(Range, 'ir_bump', qos.SENSOR_PUB)
    start_node('smc_ros.nodes.learner_node', '-p', 'learner_node:learner.seed:=7', '-p',
               f'learner_node:learner.model:={model}')
    probe.spin_until(lambda: pub_obs.get_subscription_count() > 0
                     and pub_beam.get_subscription_count() > 0, 30, 'the learner subscribing')
    probe.spin_until(lambda: probe.count_publishers('smc/status') > 0, 10, 'status publisher')
    ros_actions = []
    for t, o, beam, _ in stream:
        sec, nsec = ros_time(t)
        header = Header(stamp=Time(sec=sec, nanosec=nsec), frame_id='camera_optical_frame')
        key = f'{t:.3f}'
        # the node subscribes best-effort (sensor data): under load a message can be lost,
        # so a step is re-sent until its decision is seen. Re-sending is harmless: a second
        # observation at the same stamp is no epoch and changes nothing.
        for attempt in range(5):
            pub_beam.publish(beam_to_range(beam, header.stamp))
            pub_obs.publish(observation_to_cloud(o, header))
            try:
                probe.spin_until(lambda: key in statuses, 2.0, f'the decision at t={key}')
                break
            except AssertionError:
                if attempt == 4:
                    raise
        ros_actions.append(_fields(statuses[key])['action'])
    assert ros_actions == [a for *_, a in stream]
    if model == 'distributed':       # the status names the component that steered
        last = _fields(statuses[f'{stream[-1][0]:.3f}'])
        assert last['winner'] in agent.components and int(last['components']) >= 3


def test_the_appearance_learner_learns_on_smc_words(start_node, probe):
    from builtin_interfaces.msg import Time
    from diagnostic_msgs.msg import DiagnosticStatus
    import numpy as np
    from sensor_msgs.msg import PointCloud2, Range
    from std_msgs.msg import Header

    from smc_msg_bridge import qos
    from smc_msg_bridge.beam import beam_to_range
    from smc_msg_bridge.observation import appearance_to_cloud
    from smc_ros.perception.observation import AppearanceObservation, ros_time

    statuses = []
    probe.create_subscription(DiagnosticStatus, 'smc/status', statuses.append, qos.SENSOR_SUB)
    words = probe.create_publisher(PointCloud2, 'smc/words', qos.SENSOR_PUB)
    beam = probe.create_publisher(Range, 'ir_bump', qos.SENSOR_PUB)
    start_node('smc_ros.nodes.learner_node', '-p', 'learner_node:learner.model:=appearance')
    probe.spin_until(lambda: words.get_subscription_count() > 0, 30, 'the learner on smc/words')
    rng = np.random.default_rng(0)
    scenes = [(rng.choice(500, 12, replace=False), rng.uniform(0.1, 0.9, (12, 2)))
              for _ in range(3)]
    t = 1.0
    for k in range(60):                          # three views in turn, 0.2 s apart
        w, xy = scenes[(k // 5) % 3]
        sec, nsec = ros_time(t)
        header = Header(stamp=Time(sec=sec, nanosec=nsec), frame_id='camera_optical_frame')
        obs = AppearanceObservation(t, w.astype(np.int32), xy[:, 0].astype(np.float32),
                                    xy[:, 1].astype(np.float32), np.full(12, 0.05, np.float32))
        # best-effort subscriptions: a message can be lost (the first ones while discovery
        # settles), so a step is re-sent until its decision is seen; a second observation
        # at the same stamp changes nothing
        for attempt in range(5):
            beam.publish(beam_to_range(False, header.stamp))
            words.publish(appearance_to_cloud(obs, header))
            try:
                probe.spin_until(lambda: statuses and
                                 _fields(statuses[-1])['stamp'] == f'{t:.3f}', 2.0,
                                 f'the decision at {t:.3f}')
                break
            except AssertionError:
                if attempt == 4:
                    raise
        t += 0.2
    f = _fields(statuses[-1])
    assert int(f['states']) == 3 and int(f['epochs']) >= 10


def test_the_learner_node_takes_the_cooccurrence_similarity_from_its_vocabulary_file(
        start_node, probe, tmp_path):
    """learner.similarity: cooccurrence on a vocabulary without counts: the node says what
    to run and exits 2 before driving; with the counts written it runs on smc/words."""
    import numpy as np
    from sensor_msgs.msg import PointCloud2

    from smc_msg_bridge import qos
    from smc_ros.perception import bag_of_words as bow
    from smc_ros.perception.appearance import write_cooccurrence
    from smc_ros.perception.cooccurrence import Cooccurrence
    vocabulary = str(tmp_path / 'vocabulary.npz')
    bow.save_vocabulary(vocabulary, np.random.default_rng(0).integers(0, 256, (50, 32),
                                                                      dtype=np.uint8))
    args = ('-p', 'learner_node:learner.model:=categories', '-p',
            'learner_node:learner.t_i:=0.1', '-p', 'learner_node:learner.similarity:='
            'cooccurrence', '-p', f'learner_node:vocabulary:={vocabulary}')
    refused = start_node('smc_ros.nodes.learner_node', *args, name='refused')
    assert refused.proc.wait(60) == 2
    assert 'smc-ros train-cooccurrence' in refused.log() and 'Traceback' not in refused.log()
    counts = Cooccurrence(50)
    counts.add([3] * 5, [7] * 5)
    write_cooccurrence(vocabulary, counts)
    words = probe.create_publisher(PointCloud2, 'smc/words', qos.SENSOR_PUB)
    running = start_node('smc_ros.nodes.learner_node', *args, name='running')
    probe.spin_until(lambda: words.get_subscription_count() > 0, 30, 'the learner on smc/words')
    assert running.proc.poll() is None, running.log()[-2000:]


@pytest.mark.parametrize('model', ['appearance', 'categories', 'posmdp'])
def test_perception_and_the_learner_keep_up_with_the_camera_at_15_hz(start_node, probe,
                                                                     tmp_path, model):
    """Ch.6/7 live: the sim's camera at 15 Hz in the natural arena, perception making words,
    the learner on them: every image the camera sent is decided on, nothing dropped."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from sensor_msgs.msg import Image

    from smc_msg_bridge import qos
    from smc_ros.perception.observation import stamp_seconds
    from smc_ros.studies.vocabulary import train_from_arena
    vocabulary = str(tmp_path / 'vocabulary.npz')
    train_from_arena(vocabulary, n_images=20, n_words=300)
    images, statuses, perception = [], [], []
    probe.create_subscription(
        Image, 'camera/image_raw',
        lambda m: images.append(stamp_seconds(m.header.stamp.sec, m.header.stamp.nanosec)),
        qos.image_sub('reliable', 5))
    # reliable, as the learner publishes it: a status the probe missed on a best-effort
    # subscription would read as a frame not decided on
    probe.create_subscription(DiagnosticStatus, 'smc/status', statuses.append,
                              qos.image_sub('reliable', 50))
    probe.create_subscription(
        DiagnosticArray, '/diagnostics',
        lambda a: perception.extend(s for s in a.status if 'perception' in s.name), 10)
    start_node('smc_sim.node', '-p', 'sim_node:world.arena:=natural', '-p',
               'sim_node:camera_rate:=15.0', '-p', 'sim_node:real_time_factor:=1.0')
    start_node('smc_ros.nodes.perception_node', '-p', 'perception_node:mode:=appearance',
               '-p', f'perception_node:vocabulary:={vocabulary}')
    model_path = str(tmp_path / f'{model}.sqlite')
    # the POSMDP with its goal evidence on (in five columns, placed by the colours on
    # smc/floor_colours): the same as without until the beam first breaks
    extra = ['-p', 'learner_node:learner.goal_evidence:=override',
             '-p', 'learner_node:learner.evidence_bearing:=5',
             '-p', 'learner_node:learner.evidence_localiser:=colour'] \
        if model == 'posmdp' else []
    start_node('smc_ros.nodes.learner_node', '-p', f'learner_node:learner.model:={model}',
               '-p', f'learner_node:vocabulary:={vocabulary}',
               '-p', f'learner_node:model_path:={model_path}', *extra)
    probe.spin_until(lambda: len(statuses) >= 15, 60, 'the learner deciding')
    # images that came before the first beam reading are 'unpaired' at start-up; from
    # here on none may be
    unpaired_at_start = int(_fields(statuses[-1])['unpaired'])
    probe.spin_until(lambda: perception, 5, "perception's diagnostics")
    lost_at_start = int(_fields(perception[-1])['lost'])     # gaps while starting up
    probe.spin_for(8.0)
    decided = {_fields(s)['stamp'] for s in statuses}
    first = float(_fields(statuses[0])['stamp']) + 0.5
    last = float(_fields(statuses[-1])['stamp']) - 0.5
    window = [t for t in images if first <= t <= last]
    assert len(window) >= 15 * 5                          # 15 Hz for at least 5 s
    missed = [t for t in window if f'{t:.3f}' not in decided]
    # a frame perception reports lost (between the sim and it, held to 5% below) never
    # reached the learner; every frame that did must be decided on, to 1% (a fresh-clone
    # CI run on 2026-12-23 missed 4 of 119 in one run of 0.2 s with the appearance learner)
    p = _fields(perception[-1])
    lost = int(p['lost']) - lost_at_start
    assert len(missed) <= len(window) // 100 + lost, \
        f'{len(missed)} of {len(window)} not decided, {lost} lost before perception'
    f = _fields(statuses[-1])
    assert f['dropped'] == '0' and int(f['unpaired']) == unpaired_at_start
    if model == 'posmdp':              # the MAP state and the belief, legible in the status
        top = f['belief_top'].split()
        assert 0.0 <= float(f['goal_evidence']) <= 1.0 and int(f['evidence_fits']) >= 0
        assert -1 <= int(f['evidence_column']) < 5
        # each words message found its floor colours (published just before it), to 1%
        assert int(f['colours_missing']) <= len(window) // 100, f['colours_missing']
        if f['evidence_fits'] == '0':  # no goal yet: the planner's state is the MAP state
            assert top[0].split(':')[0] == f['state'] and f['evidence_column'] == '-1'
        assert float(f['map_belief']) > 0.0
    # while committing every epoch to its model file (read here as any reader would)
    with sqlite3.connect(model_path) as db:
        assert db.execute('SELECT COUNT(*) FROM states').fetchone()[0] >= 1
        # every epoch the status has counted is on disk (later ones may be too)
        assert db.execute('SELECT COUNT(DISTINCT k) FROM epochs').fetchone()[0] >= \
            int(f['epochs'])
        if model == 'posmdp':
            evident = db.execute('SELECT COUNT(*) FROM posmdp_evident').fetchone()[0]
            assert db.execute('SELECT COUNT(*) FROM posmdp_places').fetchone()[0] + \
                evident == db.execute('SELECT COUNT(*) FROM states').fetchone()[0] >= 1
    # a frame can be lost between the sim and perception when the two cores are busy with
    # all three nodes and the test (fresh-clone CI runs lost 1 of ~120, and once 4 of 115
    # with the categories learner, on a commit that passed this test 9 of 9 times alone and
    # the whole suite on a second run): held to 5%, so a perception node that falls behind
    # (one that keeps 12 of 15 frames a second loses 20%) still fails here
    assert p['dropped'] == '0' and lost <= len(window) // 20, f'{lost} frames lost'


def test_floor_colours_in_other_classes_than_the_model_file_learned_are_refused(
        start_node, probe, tmp_path):
    """A POSMDP learner with the colour localiser learns on the perception node's default
    colour classes (chroma after the median balance) and keeps them in its model file.
    Perception is then restarted with ``appearance.floor_colour_classes: rgb`` and
    ``floor_colour_balance: none`` (the defaults before 2026-12-25), and the learner on
    the same file: it goes on deciding, refuses every frame's colours
    (``colours_refused`` in smc/status, ``colour_classes`` naming the file's), says why and
    what to do in its log, and leaves the colours the file learned as they were."""
    from diagnostic_msgs.msg import DiagnosticStatus

    from smc_msg_bridge import qos
    from smc_ros.studies.vocabulary import train_from_arena
    vocabulary = str(tmp_path / 'vocabulary.npz')
    train_from_arena(vocabulary, n_images=20, n_words=300)
    model_path = str(tmp_path / 'posmdp.sqlite')
    statuses = []
    probe.create_subscription(DiagnosticStatus, 'smc/status', statuses.append,
                              qos.image_sub('reliable', 50))
    # the shipped Ch.7 overlay (config/posmdp.yaml) after sim.yaml, with this vocabulary
    overlay = ('--params-file', os.path.join(REPO, 'config', 'posmdp.yaml'))
    learner_args = (*overlay, '-p', f'learner_node:vocabulary:={vocabulary}',
                    '-p', f'learner_node:model_path:={model_path}')
    perception_args = (*overlay, '-p', f'perception_node:vocabulary:={vocabulary}')
    start_node('smc_sim.node', *overlay, '-p', 'sim_node:real_time_factor:=1.0')
    first_eyes = start_node('smc_ros.nodes.perception_node', *perception_args, name='chroma')
    first = start_node('smc_ros.nodes.learner_node', *learner_args, name='learner_chroma')

    def last():
        return _fields(statuses[-1]) if statuses else {}

    probe.spin_until(lambda: int(last().get('epochs', 0)) >= 5, 90, 'five epochs')
    assert last()['colour_classes'] == 'chroma/median' and last()['colours_refused'] == '0'
    assert first.stop() == 0 and first_eyes.stop() == 0
    with sqlite3.connect(model_path) as db:
        assert db.execute('SELECT * FROM posmdp_colour_classes').fetchall() == \
            [(0, 'chroma/median')]
        learned = db.execute('SELECT * FROM posmdp_colours ORDER BY colour').fetchall()
    assert sum(seen for *_, seen in learned) > 0

    statuses.clear()
    start_node('smc_ros.nodes.perception_node', *perception_args,
               '-p', 'perception_node:appearance.floor_colour_classes:=rgb',
               '-p', 'perception_node:appearance.floor_colour_balance:=none', name='rgb')
    again = start_node('smc_ros.nodes.learner_node', *learner_args, name='learner_rgb')
    probe.spin_until(lambda: int(last().get('colours_refused', 0)) >= 20, 60,
                     'twenty frames refused')
    f = last()
    assert f['colour_classes'] == 'chroma/median' and f['dropped'] == '0'
    assert f['colours_missing'] == '0' and f['action'] != 'none'
    log = again.log()
    assert 'smc/floor_colours are in the classes rgb/none' in log
    assert 'start a new model_path' in log and 'Traceback' not in log
    assert again.stop() == 0
    with sqlite3.connect(model_path) as db:
        assert db.execute('SELECT * FROM posmdp_colours ORDER BY colour').fetchall() == learned
