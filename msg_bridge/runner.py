"""The Jazzy shutdown idiom for our executables, with SIGINT and SIGTERM stopping cleanly.

A node may define ``on_shutdown()``; it runs before the node is destroyed (the learner
publishes a zero twist there), whether the process ends by Ctrl-C, SIGTERM or a bad
parameter. A bad parameter ends the process with exit code 2 and one clear log line.

rclpy's own signal handler shuts the context down the moment SIGINT arrives, before any
node can say goodbye (``rclpy.ok()`` is already false, and publishing raises ``RCLError``).
So rclpy is initialised without it; our handler only asks the spin loop to stop, the hooks
run while the context is still valid, and then it is shut down.
"""

import signal
import sys

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

SPIN_PERIOD = 0.1           # s: how soon a signal is noticed when no callback is due


def run_nodes(factories, args=None) -> int:
    """Create nodes from ``factories`` (callables) and spin them on one executor."""
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = []

    def request_stop(signum, _frame):
        stop.append(signum)

    previous = {s: signal.signal(s, request_stop) for s in (signal.SIGINT, signal.SIGTERM)}
    nodes = []
    code = 0
    try:
        for make in factories:
            nodes.append(make())
        executor = SingleThreadedExecutor()
        for node in nodes:
            executor.add_node(node)
        while not stop and rclpy.ok():
            executor.spin_once(timeout_sec=SPIN_PERIOD)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ValueError as exc:
        rclpy.logging.get_logger('smc_ros').fatal(str(exc))
        code = 2
    finally:
        for node in reversed(nodes):
            hook = getattr(node, 'on_shutdown', None)
            if hook is not None and rclpy.ok():
                try:
                    hook()
                except Exception as exc:       # a failing goodbye must not skip the rest
                    node.get_logger().error(f'on_shutdown failed: {exc!r}')
            node.destroy_node()
        rclpy.try_shutdown()
        for s, handler in previous.items():
            signal.signal(s, handler)
    return code


def main_for(node_cls):
    """A console entry point that runs one ``node_cls`` with the process's ROS arguments."""
    def main(args=None):
        sys.exit(run_nodes([node_cls], args=args))
    return main
