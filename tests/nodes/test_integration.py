"""The loop across processes: sim, perception and learner as separate ``python -m`` nodes.

Each test runs in its own ROS_DOMAIN_ID with discovery on localhost; it waits on real
topics (never a fixed sleep) and measures what a user watching the topics would see.
"""

import math
import os
import re
import signal
import time

from conftest import REPO
import pytest

pytestmark = pytest.mark.ros

CAMERA_RATE = 15.0      # config/sim.yaml
CMD_TIMEOUT = 0.5       # config/sim.yaml
# Latency allowance for "stops within cmd_timeout": one 50 Hz sim tick, one odom message,
# the wheels' deceleration and DDS delivery.
STOP_SLACK = 0.15


def _yaw(q):
    return 2.0 * math.atan2(q.z, q.w)


def test_loop_across_processes(start_node, probe):
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import Image, PointCloud2

    from smc_msg_bridge import qos
    from smc_msg_bridge.observation import cloud_to_observation
    from smc_ros.perception.observation import stamp_seconds

    images, odoms, cmds, observations, image_stamps = [], [], [], [], set()

    def on_image(m):
        images.append((time.monotonic(), m))
        image_stamps.add((m.header.stamp.sec, m.header.stamp.nanosec))

    # reliable, as the perception node: every frame the sim sends is seen here too
    probe.create_subscription(Image, 'camera/image_raw', on_image,
                              qos.image_sub('reliable', 10))
    probe.create_subscription(Odometry, 'odom',
                              lambda m: odoms.append((time.monotonic(), m)), qos.SENSOR_SUB)
    probe.create_subscription(Twist, 'cmd_vel',
                              lambda m: cmds.append((time.monotonic(), m)), qos.COMMAND)
    probe.create_subscription(PointCloud2, 'smc/observation',
                              lambda m: observations.append(m), qos.SENSOR_SUB)

    sim = start_node('smc_sim.node')
    perception = start_node('smc_ros.nodes.perception_node')
    learner = start_node('smc_ros.nodes.learner_node')

    probe.spin_until(lambda: len(images) >= 3, 30, 'camera images')
    probe.spin_until(lambda: observations, 20, 'observations from the perception node')
    probe.spin_until(lambda: any(abs(m.linear.x) + abs(m.angular.z) > 0 for _, m in cmds), 20,
                     'a non-zero command from the learner')

    # 1. camera rate, from arrival times over a 4 s window
    images.clear()
    probe.spin_for(4.0)
    rate = (len(images) - 1) / (images[-1][0] - images[0][0])
    assert abs(rate - CAMERA_RATE) <= 0.1 * CAMERA_RATE, f'image rate {rate:.2f} Hz'
    img = images[-1][1]
    assert (img.encoding, img.width, img.height) == ('rgb8', 160, 120)
    assert img.header.frame_id == 'camera_optical_frame'

    # every observation carries the stamp of an image the sim sent (from the first image
    # this probe saw: discovery may match it after the perception node)
    first = min(image_stamps)
    seen = [(o.header.stamp.sec, o.header.stamp.nanosec) for o in observations]
    seen = [s for s in seen if s >= first]
    assert len(seen) > 10 and all(s in image_stamps for s in seen), \
        [s for s in seen if s not in image_stamps][:5]
    cloud_to_observation(observations[-1])       # parses

    # 2. odometry moves under the learner's commands
    odoms.clear()
    probe.spin_for(3.0)
    first, last = odoms[0][1].pose.pose, odoms[-1][1].pose.pose
    moved = math.hypot(last.position.x - first.position.x, last.position.y - first.position.y)
    turned = abs(math.remainder(_yaw(last.orientation) - _yaw(first.orientation), math.tau))
    assert moved > 0.05 or turned > 0.2, f'moved {moved:.3f} m, turned {turned:.3f} rad'
    assert odoms[-1][1].header.frame_id == 'odom' and odoms[-1][1].child_frame_id == 'base_link'

    # 3. kill the learner: the robot stops within cmd_timeout of its last command. Timed in
    # the sim's own clock (odometry stamps), which is what its watchdog counts; on a loaded
    # machine the sim may briefly run slower than the wall, so the wall-clock check below
    # allows more slack.
    def still(m):
        return abs(m.twist.twist.linear.x) < 0.01 and abs(m.twist.twist.angular.z) < 0.02

    def stamp(m):
        return stamp_seconds(m.header.stamp.sec, m.header.stamp.nanosec)

    probe.spin_until(lambda: not still(odoms[-1][1]), 10, 'robot moving')
    moving_stamp = stamp(odoms[-1][1])
    learner.signal(signal.SIGKILL)
    t_kill = time.monotonic()
    learner.proc.wait(5)
    odoms.clear()
    probe.spin_until(lambda: odoms and still(odoms[-1][1]), 10 + CMD_TIMEOUT,
                     'the robot to stop after the learner was killed')
    probe.spin_for(0.5)
    late_cmds = [(round(t - t_kill, 3), m.linear.x, m.angular.z) for t, m in cmds
                 if t > t_kill + 0.2]
    assert not late_cmds, f'cmd_vel still arriving after the kill (another publisher?): ' \
                          f'{late_cmds[:5]}'
    first_still = next(i for i, (_, m) in enumerate(odoms) if still(m))
    assert all(still(m) for _, m in odoms[first_still:]), 'robot moved again'
    t_stop, m_stop = odoms[first_still]
    sim_delay = stamp(m_stop) - moving_stamp
    assert sim_delay <= CMD_TIMEOUT + STOP_SLACK, f'stopped {sim_delay:.3f} s (sim) after ' \
                                                  f'the last moving odometry'
    # the learner's last command came at most one period (0.1 s) before that odometry
    assert sim_delay >= CMD_TIMEOUT - 0.15, 'stopped before the timeout: not the watchdog'
    # In wall time, allow for the sim's own reported lag: a SIGKILLed reader can stall Fast
    # DDS writers (here the sim's, towards the dead learner) until its lease runs out, and
    # the sim's clock, which the robot moves in, then falls behind the wall; the sim warns
    # 'simulation behind the wall clock by X s'. A watchdog that failed would show as a
    # delay the reported lag does not explain.
    last_cmd = max(t for t, _ in cmds)
    lags = [float(x) for x in re.findall(r'behind the wall clock by ([0-9.]+) s', sim.log())]
    lag = max(lags, default=0.0)
    assert t_stop - last_cmd <= CMD_TIMEOUT + 0.5 + lag, \
        f'stopped {t_stop - last_cmd:.3f} s (wall) after the last command, sim lag {lag} s'
    assert 'no cmd_vel for 0.5 s: robot stopped' in sim.log()

    # 4. a NaN command is refused and counted; the robot stays still
    pub = probe.create_publisher(Twist, 'cmd_vel', qos.COMMAND)
    probe.spin_until(lambda: pub.get_subscription_count() > 0, 10, 'sim subscribing cmd_vel')
    bad = Twist()
    bad.linear.x = float('nan')
    odoms.clear()
    for _ in range(5):
        pub.publish(bad)
        probe.spin_for(0.1)
    probe.spin_for(0.3)
    assert all(abs(m.twist.twist.linear.x) < 0.01 for _, m in odoms)
    probe.spin_until(lambda: 'refused cmd_vel' in sim.log(), 5, 'the refusal in the sim log')
    assert perception.proc.poll() is None and sim.proc.poll() is None


def test_learner_publishes_zero_on_shutdown_and_when_inputs_stale(start_node, probe):
    from geometry_msgs.msg import Twist
    from rosgraph_msgs.msg import Clock

    from smc_msg_bridge import qos

    # The learner runs on the sim's /clock (config/sim.yaml: use_sim_time), so its
    # input_timeout (1.0 s) is simulated time; under load the sim runs slower than the wall,
    # and a wall-time margin then fails a learner that is right. Each command is kept with
    # the /clock last heard when it arrived.
    clock = [None]
    probe.create_subscription(Clock, '/clock', lambda m: clock.__setitem__(
        0, m.clock.sec + m.clock.nanosec * 1e-9), qos.CLOCK_PUB)
    cmds = []                 # (sim time, twist); -inf for one before any /clock
    probe.create_subscription(Twist, 'cmd_vel', lambda m: cmds.append(
        (-math.inf if clock[0] is None else clock[0], m)), qos.COMMAND)
    sim = start_node('smc_sim.node')
    perception = start_node('smc_ros.nodes.perception_node')
    learner = start_node('smc_ros.nodes.learner_node')
    probe.spin_until(lambda: clock[0] is not None and
                     any(abs(m.linear.x) + abs(m.angular.z) > 0 for _, m in cmds), 30,
                     'the learner acting')
    # the perception node dies: observations go stale, the learner holds still
    perception.signal(signal.SIGKILL)
    sim_kill = clock[0]
    probe.spin_until(lambda: cmds[-1][0] > sim_kill + 1.5, 20, 'commands 1.5 s (sim) after '
                     'the kill')
    late = [m for t, m in cmds if t > sim_kill + 1.3]   # input_timeout 1.0 s + margin
    assert late and all(m.linear.x == 0.0 and m.angular.z == 0.0 for m in late)
    assert 'inputs stale (observation)' in learner.log()
    # SIGINT: the last word of the learner is a zero twist
    n = len(cmds)
    assert learner.stop() == 0
    probe.spin_for(0.5)
    assert len(cmds) >= n and cmds[-1][1].linear.x == 0.0 and cmds[-1][1].angular.z == 0.0
    assert sim.proc.poll() is None


def test_bad_parameter_is_refused_by_name(start_node):
    # (no params file: its node-specific values would take precedence over a global -p)
    sim = start_node('smc_sim.node', '-p', 'world.arena:=moon', name='bad_sim',
                     params_file=None)
    code = sim.proc.wait(60)
    assert code == 2
    assert ("arena must be one of ['single_object', 'multi_object', 'multi_object_cyan', "
            "'natural', 'natural_checker'], got 'moon'") in sim.log()


def test_a_namespaced_node_takes_its_values_from_the_shipped_parameter_file_form(
        start_node, probe, tmp_path):
    # config/*.yaml key their sections '/**/NODE:' so a namespace does not lose them
    from rcl_interfaces.srv import GetParameters
    params = tmp_path / 'p.yaml'
    params.write_text('/**:\n  ros__parameters:\n    use_sim_time: false\n'
                      '/**/learner_node:\n  ros__parameters:\n    goal_pause: 42.0\n'
                      '    learner:\n      epsilon: 0.25\n')
    start_node('smc_ros.nodes.learner_node', '-r', '__ns:=/robot1', params_file=str(params))
    client = probe.create_client(GetParameters, '/robot1/learner_node/get_parameters')
    probe.spin_until(client.service_is_ready, 30, 'the namespaced learner')
    # a request sent before the service's reply path is matched can be lost (DDS discovery
    # of the two halves of a service is not atomic): ask again, as a client would
    for attempt in range(3):
        future = client.call_async(GetParameters.Request(names=['goal_pause',
                                                                'learner.epsilon']))
        try:
            probe.spin_until(future.done, 10, 'its parameters')
            break
        except AssertionError:
            client.remove_pending_request(future)
            if attempt == 2:
                raise
    values = [v.double_value for v in future.result().values]
    assert values == [42.0, 0.25]
    with open(os.path.join(REPO, 'config', 'sim.yaml')) as f:
        keys = [line.split(':')[0] for line in f if line[:1] not in (' ', '#', '\n')]
    assert keys == ['/**', '/**/sim_node', '/**/perception_node', '/**/learner_node']
