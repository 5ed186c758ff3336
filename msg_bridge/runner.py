"""The Jazzy shutdown idiom for our executables, with SIGTERM handled like SIGINT.

A node may define ``on_shutdown()``; it runs before the node is destroyed (the learner
publishes a zero twist there), whether the process ends by Ctrl-C, SIGTERM or a bad
parameter. A bad parameter ends the process with exit code 2 and one clear log line.
"""

import signal
import sys

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor


def run_nodes(factories, args=None) -> int:
    """Create nodes from ``factories`` (callables) and spin them on one executor."""
    rclpy.init(args=args)
    signal.signal(signal.SIGTERM, lambda *_: rclpy.try_shutdown())
    nodes = []
    code = 0
    try:
        for make in factories:
            nodes.append(make())
        executor = SingleThreadedExecutor()
        for node in nodes:
            executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ValueError as exc:
        rclpy.logging.get_logger('smc_ros').fatal(str(exc))
        code = 2
    finally:
        for node in reversed(nodes):
            hook = getattr(node, 'on_shutdown', None)
            if hook is not None and rclpy.ok():
                hook()
            node.destroy_node()
        rclpy.try_shutdown()
    return code


def main_for(node_cls):
    """A console entry point that runs one ``node_cls`` with the process's ROS arguments."""
    def main(args=None):
        sys.exit(run_nodes([node_cls], args=args))
    return main
