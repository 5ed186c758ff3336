"""Faults from outside the learner node: bad stamps, a silent sensor, stopping while driving.

A probe node in the test plays the robot's sensors: ``/clock`` (sim time), ``ir_bump`` at
50 Hz and ``smc/observation`` at 10 Hz, one coloured component sweeping across the image
so the learner keeps changing state (and so deciding). The learner runs as its own process
with ``config/sim.yaml`` (``use_sim_time: true``), as in the field.
"""

import signal
import time

from conftest import FakeSensors
import pytest

pytestmark = pytest.mark.ros


def _fields(status):
    return {kv.key: kv.value for kv in status.values}


@pytest.fixture
def learner_rig(start_node, probe):
    """(probe, sensors, learner process, statuses, cmds): the learner deciding on fakes."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from geometry_msgs.msg import Twist

    from smc_msg_bridge import qos
    statuses, cmds, diags = [], [], []
    probe.create_subscription(DiagnosticStatus, 'smc/status',
                              lambda m: statuses.append((time.monotonic(), _fields(m))),
                              qos.SENSOR_SUB)
    probe.create_subscription(Twist, 'cmd_vel', lambda m: cmds.append((time.monotonic(), m)),
                              qos.COMMAND)
    probe.create_subscription(DiagnosticArray, '/diagnostics',
                              lambda m: diags.append(_fields(m.status[0])), 10)
    sensors = FakeSensors(probe)
    learner = start_node('smc_ros.nodes.learner_node')
    probe.spin_until(lambda: len(statuses) >= 10, 40, 'the learner deciding')
    return probe, sensors, learner, statuses, cmds, diags


@pytest.mark.parametrize('ahead', [10.0, 2.0 ** 31])
def test_an_observation_stamped_in_the_future_is_refused_and_freezes_nothing(learner_rig,
                                                                           ahead):
    probe, sensors, learner, statuses, _, _ = learner_rig
    sensors.extra.append(sensors.now() + ahead)
    t_sent = time.monotonic()
    probe.spin_until(lambda: 'in the future' in learner.log(), 10, 'the refusal logged')
    # decisions go on at once: the next ones come within a second of the outlier
    probe.spin_until(lambda: sum(t > t_sent for t, _ in statuses) >= 5, 3,
                     'decisions after the outlier')
    assert int(statuses[-1][1]['dropped']) >= 1


def test_a_silent_beam_stops_the_robot_and_teaches_the_model_nothing(learner_rig):
    probe, sensors, learner, statuses, cmds, diags = learner_rig
    probe.spin_until(lambda: len(diags) >= 2, 5, 'diagnostics')
    # /diagnostics carries the stamp of the last decision (in the sensors' sim time)
    assert abs(float(diags[-1]['stamp']) - sensors.now()) < 3.0
    sensors.beam_on = False
    t_off = time.monotonic()
    probe.spin_until(lambda: 'inputs stale (ir_bump)' in learner.log(), 5, 'the beam going '
                     'stale (input_timeout 1.0 s, config/sim.yaml)')
    probe.spin_for(1.2)                          # a /diagnostics (1 Hz) from after that
    epochs_held = int(diags[-1]['epochs'])
    probe.spin_for(3.0)
    late = [m for t, m in cmds if t > t_off + 1.3]
    assert late and all(m.linear.x == 0.0 and m.angular.z == 0.0 for m in late)
    assert int(diags[-1]['epochs']) == epochs_held, 'epochs learned while held still'
    assert 'inputs stale (ir_bump)' in learner.log()
    sensors.beam_on = True
    t_on = time.monotonic()
    probe.spin_until(lambda: sum(t > t_on for t, _ in statuses) >= 5, 10, 'acting again')
    assert int(statuses[-1][1]['held']) > 0


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_stopping_a_driving_learner_puts_a_zero_twist_on_cmd_vel(learner_rig, sig):
    probe, sensors, learner, statuses, cmds, _ = learner_rig

    def moving():
        return cmds and (cmds[-1][1].linear.x != 0.0 or cmds[-1][1].angular.z != 0.0)

    probe.spin_until(moving, 20, 'the learner driving')
    learner.signal(sig)
    t_sig = time.monotonic()
    assert learner.proc.wait(10) == 0
    probe.spin_for(0.5)
    after = [m for t, m in cmds if t > t_sig]
    assert after, 'nothing on cmd_vel after the signal'
    assert after[-1].linear.x == 0.0 and after[-1].angular.z == 0.0
    log = learner.log()
    assert 'zero twist sent' in log and 'Traceback' not in log and 'RCLError' not in log


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_the_sim_stops_cleanly_on_a_signal(start_node, probe, sig):
    from sensor_msgs.msg import Image

    from smc_msg_bridge import qos
    images = []
    probe.create_subscription(Image, 'camera/image_raw', images.append, qos.IMAGE_SUB)
    sim = start_node('smc_sim.node')
    probe.spin_until(lambda: len(images) >= 3, 30, 'camera images')
    sim.signal(sig)
    assert sim.proc.wait(10) == 0
    assert 'Traceback' not in sim.log() and 'RCLError' not in sim.log()


def test_a_640x480_camera_at_30_hz_is_perceived_or_every_loss_counted(start_node, probe):
    from diagnostic_msgs.msg import DiagnosticArray
    import numpy as np
    from sensor_msgs.msg import Image

    from smc_msg_bridge import qos
    from smc_msg_bridge.image import array_to_image
    from smc_ros.perception.observation import ros_time
    diags = []
    probe.create_subscription(DiagnosticArray, '/diagnostics',
                              lambda m: diags.append(_fields(m.status[0])), 10)
    pub = probe.create_publisher(Image, 'camera/image_raw', qos.IMAGE_PUB)   # as a driver
    # wall time (no params file, so no use_sim_time): nothing here publishes /clock
    perception = start_node('smc_ros.nodes.perception_node', params_file=None)
    probe.spin_until(lambda: pub.get_subscription_count() > 0, 30, 'perception subscribing')
    assert probe.count_publishers('smc/words') == 0          # colour mode makes no words
    frame = np.zeros((480, 640, 3), np.uint8)
    frame[200:280, 300:340] = (230, 20, 20)
    sent, t0 = [0], time.monotonic()
    WARM, N = 15, 150                     # warm-up frames (matching, the period), measured

    def publish():
        if sent[0] < WARM + N:            # 0.5 s, then 5 s at 30 Hz
            sec, nsec = ros_time(1.0 + sent[0] / 30)
            from builtin_interfaces.msg import Time
            pub.publish(array_to_image(frame, 'rgb8', Time(sec=sec, nanosec=nsec), 'camera'))
            sent[0] += 1

    def counted():
        return int(diags[-1]['frames']) + int(diags[-1]['lost']) if diags else 0

    probe.create_timer(1 / 30, publish)
    probe.spin_until(lambda: sent[0] >= WARM and counted() >= 1, 20, 'the first frames')
    start, n_start = counted(), sent[0]
    probe.spin_until(lambda: sent[0] >= WARM + N, 20, f'{N} frames sent')
    expected = start + (WARM + N - n_start)
    try:
        # every frame sent after the first ones arrived is perceived or counted lost
        probe.spin_until(lambda: counted() >= expected, 10, 'frames perceived or counted')
    except AssertionError as exc:
        raise AssertionError(f'{exc} ({expected} expected); last diagnostics {diags[-1:]}') \
            from None
    frames, lost = int(diags[-1]['frames']), int(diags[-1]['lost'])
    print(f'640x480 at 30 Hz: {frames} of {sent[0]} perceived, {lost} counted lost, '
          f'{time.monotonic() - t0:.1f} s')
    assert perception.proc.poll() is None
