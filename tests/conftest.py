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
