"""``make bench``: one table of the foundation's speeds, with ratios to a baseline measured
in the same run. It measures and prints; it never fails on a time.

rows: physics steps/s and real-time factor; camera render fps at two resolutions; image
rate and latency between two processes over DDS; bridge conversion time per image against
a per-element Python conversion.
"""

import os
import statistics
import subprocess
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROWS = []


def row(name, value, unit, baseline_name='', ratio=None):
    ROWS.append((name, value, unit, baseline_name, ratio))


def best_of(fn, repeats=5):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def bench_world():
    from smc_sim import PioneerWorld, WorldConfig
    w = PioneerWorld(WorldConfig())
    w.reset(seed=0)
    w.set_command(0.3, 0.2)
    n = 2400
    t = best_of(lambda: w.advance(n / w.config.physics_hz), 3)
    steps = n / t
    row('physics steps per second (240 Hz steps, robot driving)', steps, 'steps/s')
    row('physics real-time factor', steps / w.config.physics_hz, 'x real time')
    w.close()
    fps = {}
    for (width, height) in ((160, 120), (320, 240)):
        w = PioneerWorld(WorldConfig(image_width=width, image_height=height))
        w.reset(seed=0)
        k = 30
        t = best_of(lambda: [w.render() for _ in range(k)], 3)
        fps[width] = k / t
        w.close()
    row('render 160x120 (TinyRenderer)', fps[160], 'frames/s')
    row('render 320x240 (TinyRenderer)', fps[320], 'frames/s', 'render 160x120',
        fps[320] / fps[160])


def bench_bridge():
    from smc_msg_bridge.image import array_to_image, image_to_array
    for (width, height) in ((160, 120), (320, 240)):
        img = np.random.default_rng(0).integers(0, 256, (height, width, 3), dtype=np.uint8)
        msg = array_to_image(img)
        k = 200
        to_msg = best_of(lambda: [array_to_image(img) for _ in range(k)]) / k
        to_arr = best_of(lambda: [np.array(image_to_array(msg)) for _ in range(k)]) / k
        naive_pub = best_of(lambda: setattr(msg, 'data', img.ravel().tolist()), 3)
        naive_sub = best_of(lambda: np.array(list(msg.data), np.uint8).reshape(img.shape), 3)
        row(f'bridge ndarray->Image {width}x{height}', to_msg * 1e6, 'us/image',
            'per-element list', naive_pub / to_msg)
        row(f'bridge Image->ndarray {width}x{height} (with copy)', to_arr * 1e6, 'us/image',
            'per-element list', naive_sub / to_arr)


def bench_transport(seconds=5.0, rate=30.0):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import Image

    from smc_msg_bridge import qos
    env = dict(os.environ, ROS_DOMAIN_ID=str(40 + os.getpid() % 50),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    for (width, height) in ((160, 120), (320, 240)):
        ctx = rclpy.Context()
        rclpy.init(context=ctx, domain_id=int(env['ROS_DOMAIN_ID']))
        node = rclpy.create_node('bench_image_subscriber', context=ctx)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        arrivals, latencies = [], []

        def on_image(msg):
            now = node.get_clock().now().nanoseconds
            stamp = msg.header.stamp.sec * 10 ** 9 + msg.header.stamp.nanosec
            arrivals.append(time.monotonic())
            latencies.append((now - stamp) * 1e-6)

        node.create_subscription(Image, 'bench/image', on_image, qos.IMAGE_PUB)
        pub = subprocess.Popen([sys.executable, os.path.join(HERE, 'image_publisher.py'),
                                str(width), str(height), str(rate), str(seconds)], env=env)
        while pub.poll() is None:
            ex.spin_once(timeout_sec=0.01)
        for _ in range(20):
            ex.spin_once(timeout_sec=0.01)
        node.destroy_node()
        ex.shutdown()
        rclpy.shutdown(context=ctx)
        if len(arrivals) < 3:
            row(f'image stream {width}x{height} at {rate:.0f} Hz', float('nan'), 'no images')
            continue
        measured = (len(arrivals) - 1) / (arrivals[-1] - arrivals[0])
        lat = sorted(latencies[1:])
        row(f'image rate between processes {width}x{height}', measured, 'Hz',
            f'publisher {rate:.0f} Hz', measured / rate)
        row(f'image latency {width}x{height} p50', statistics.median(lat), 'ms')
        row(f'image latency {width}x{height} p95', lat[int(0.95 * (len(lat) - 1))], 'ms')


def main():
    print('smc_ros bench: foundation (world, bridge, transport)', flush=True)
    for part in (bench_world, bench_bridge, bench_transport):
        print(f'  running {part.__name__} ...', flush=True)
        part()
    width = max(len(r[0]) for r in ROWS)
    print()
    print(f'{"measure".ljust(width)}  {"value":>10}  {"unit":<12}  ratio to baseline')
    print('-' * (width + 48))
    for name, value, unit, base, ratio in ROWS:
        r = f'{ratio:.2f}x {base}' if ratio is not None else ''
        print(f'{name.ljust(width)}  {value:10.1f}  {unit:<12}  {r}')


if __name__ == '__main__':
    main()
