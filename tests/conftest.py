"""Shared fixtures: a private ROS domain per test, node processes, a probe node."""

import os
import signal
import subprocess
import sys
import time

import pytest

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CONFIG = os.path.join(REPO, 'config', 'sim.yaml')
_next_domain = [1 + os.getpid() % 90]


def fresh_domain() -> int:
    """A ROS_DOMAIN_ID no other test of this session uses (1..101)."""
    d = _next_domain[0]
    _next_domain[0] = 1 + d % 100
    return d


@pytest.fixture
def ros_env(tmp_path):
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(fresh_domain()), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               ROS_LOG_DIR=str(tmp_path / 'ros_log'), PYTHONUNBUFFERED='1')
    env.pop('ROS_LOCALHOST_ONLY', None)
    return env


class NodeProcess:
    """A node started as ``python -m MODULE`` in its own session, its output in a file."""

    def __init__(self, module, ros_args, env, log_path):
        self.log_path = log_path
        self._log = open(log_path, 'w')
        self.proc = subprocess.Popen([sys.executable, '-m', module, '--ros-args', *ros_args],
                                     env=env, stdout=self._log, stderr=subprocess.STDOUT,
                                     start_new_session=True,
                                     # not the repository: 'python -m' puts the working
                                     # directory first on sys.path, and the installed
                                     # package (with its C extension) must be the one run
                                     cwd=os.path.dirname(log_path))

    def log(self) -> str:
        if not self._log.closed:
            self._log.flush()
        with open(self.log_path) as f:
            return f.read()

    def signal(self, sig):
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, sig)

    def stop(self, timeout=10.0):
        self.signal(signal.SIGINT)
        try:
            self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.signal(signal.SIGKILL)
            self.proc.wait(5)
        self._log.close()
        return self.proc.returncode


@pytest.fixture
def start_node(ros_env, tmp_path):
    started = []

    def start(module, *ros_args, name=None, params_file=CONFIG):
        name = name or module.rsplit('.', 1)[-1]
        files = ['--params-file', params_file] if params_file else []
        p = NodeProcess(module, [*files, *ros_args], ros_env,
                        str(tmp_path / f'{name}.log'))
        started.append(p)
        return p

    yield start
    for p in started:
        p.stop()


@pytest.fixture
def probe(ros_env):
    """An rclpy node in this process, in the test's domain, with a spin-until helper."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=int(ros_env['ROS_DOMAIN_ID']))
    node = rclpy.create_node('test_probe', context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)

    def spin_until(predicate, timeout, what='condition'):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.02)
            if predicate():
                return
        raise AssertionError(f'timed out after {timeout} s waiting for {what}')

    node.spin_until = spin_until
    node.spin_for = lambda seconds: _spin_for(executor, seconds)
    yield node
    node.destroy_node()
    executor.shutdown()
    rclpy.shutdown(context=ctx)


def _spin_for(executor, seconds):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.02)


class FakeSensors:
    """Publishes clock, beam and observations from the probe's own timer."""

    def __init__(self, probe):
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import PointCloud2, Range

        from smc_msg_bridge import qos
        self.probe = probe
        self.pub_clock = probe.create_publisher(Clock, '/clock', 10)
        self.pub_beam = probe.create_publisher(Range, 'ir_bump', qos.SENSOR_PUB)
        self.pub_obs = probe.create_publisher(PointCloud2, 'smc/observation', qos.SENSOR_PUB)
        self.t0 = time.monotonic()
        self.ticks = 0
        self.beam_on = True
        self.obs_on = True
        self.extra = []          # (stamp seconds) observations to send once, out of turn
        probe.create_timer(0.02, self._tick)

    def now(self) -> float:
        return 100.0 + time.monotonic() - self.t0        # sim time, well away from 0

    def _tick(self):
        from builtin_interfaces.msg import Time
        from rosgraph_msgs.msg import Clock
        from std_msgs.msg import Header

        from smc_msg_bridge.beam import beam_to_range
        from smc_msg_bridge.observation import observation_to_cloud
        from smc_ros.perception.observation import ColourComponent, ColourObservation, ros_time
        t = self.now()
        sec, nsec = ros_time(t)
        stamp = Time(sec=sec, nanosec=nsec)
        self.pub_clock.publish(Clock(clock=stamp))
        if self.beam_on:
            self.pub_beam.publish(beam_to_range(False, stamp))
        self.ticks += 1
        if self.ticks % 5 == 0 and self.obs_on:
            u = 0.05 + 0.9 * ((self.ticks // 5) % 10) / 9       # a new state each time
            comp = ColourComponent(0, 0.0, 0.9, 0.8, u, 0.5, 0.02, 0.1, 0.1)
            self.pub_obs.publish(observation_to_cloud(
                ColourObservation(t, (comp,)), Header(stamp=stamp, frame_id='camera')))
        while self.extra:
            ts = self.extra.pop()
            sec, nsec = ros_time(ts) if ts < 2 ** 31 else (2 ** 31 - 1, 0)
            comp = ColourComponent(0, 0.0, 0.9, 0.8, 0.5, 0.5, 0.02, 0.1, 0.1)
            self.pub_obs.publish(observation_to_cloud(
                ColourObservation(ts, (comp,)),
                Header(stamp=Time(sec=sec, nanosec=nsec), frame_id='camera')))
