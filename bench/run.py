"""``make bench``: one table of the foundation's speeds, with ratios to a baseline measured
in the same run. It measures and prints; it never fails on a time.

rows: physics steps/s and real-time factor; camera render fps at two resolutions; image
rate and latency between two processes over DDS; bridge conversion time per image against
a per-element Python conversion; value iteration and decision latency; quantisation; FAB-MAP
likelihoods (dense, sparse, the inverted index at M = 5,000 and 100,000 places), adding a
place and updating a state against rebuilding the index, memory per place; Chow-Liu
training time and peak memory, dense and pruned; distributed decisions (Ch.5: 6 components
of 500 states); appearance-state matching (Ch.6) and the POSMDP update (Ch.7) at 500
states against perceiving the frame.

``python bench/run.py likelihood chow_liu`` runs only the named parts.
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


def random_graph(num_states, num_links, seed=0):
    """A synthetic experience graph: prototypes over the image, links mostly between
    nearby states (as driving makes them), 4 actions."""
    from smc_ros.models.experience_graph import ExperienceGraph, Prototype
    rng = np.random.default_rng(seed)
    g = ExperienceGraph(('forward', 'backward', 'rotate_left', 'rotate_right'), 0.01)
    for s in range(num_states):
        g.add_state(Prototype(1, *rng.uniform(0, 1, 2), int(s % 97 == 0)))
    src = rng.integers(0, num_states, num_links)
    dst = (src + rng.integers(-20, 21, num_links)) % num_states
    for s, a, d, n, y in zip(src, rng.integers(0, 4, num_links), dst,
                             rng.integers(1, 6, num_links), rng.uniform(0.2, 6.0, num_links)):
        g.set_link(int(s), int(a), int(d), int(n), float(y))
    return g


def bench_planner():
    from smc_ros.models.planner import Goal, value_iteration
    g = random_graph(10_000, 50_000)
    R, terminal = Goal('beam').rewards(*g.prototype_arrays())
    args = (g.num_states, 4, R, terminal, 0.96, 0.5)
    cold_plan = [None]

    def cold():
        cold_plan[0] = value_iteration(*g.links(), *args, tol=1e-4, max_sweeps=5000)

    t_cold = best_of(cold, 3)
    # warm: one more traversal of one link, then re-solve from the previous values
    i = g.num_links // 2
    g.record(int(g.src[i]), int(g.act[i]), int(g.dst[i]), 1.0)
    warm_plan = [None]

    def warm():
        warm_plan[0] = value_iteration(*g.links(), *args, V0=cold_plan[0].V, tol=1e-4,
                                       max_sweeps=5000)

    t_warm = best_of(warm, 5)
    row(f'value iteration 10k states, 50k links, cold ({cold_plan[0].sweeps} sweeps)',
        t_cold * 1e3, 'ms')
    row(f'value iteration 10k states, 50k links, warm ({warm_plan[0].sweeps} sweeps)',
        t_warm * 1e3, 'ms', 'cold', t_cold / t_warm)


def bench_decision():
    import tempfile

    from smc_ros.models.agent import LearnerConfig, SMDPAgent
    from smc_ros.models.exploration import default_primitives
    from smc_ros.models.model_store import ModelStore
    from smc_ros.models.planner import Goal
    from smc_ros.perception.observation import ColourComponent, ColourObservation

    rng = np.random.default_rng(1)

    def observation(u, v):
        return ColourObservation(0.0, (ColourComponent(0, 0.0, 1.0, 1.0, float(u), float(v),
                                                       0.01, 0.1, 0.1),))

    base = random_graph(1000, 5000, seed=2)
    protos = base.prototype_arrays()
    streams = {
        # worst case: every observation is somewhere new, so every step is an epoch that
        # adds a state with untried (optimistic) actions
        'new state every step': [observation(*rng.uniform(0, 1, 2)) for _ in range(600)],
        # the running case: observations near known prototypes, an epoch whenever the
        # state changes
        'known states': [observation(protos[1][k], protos[2][k])
                         for k in rng.integers(0, 1000, 600)],
    }
    for label, obs in streams.items():
        for persist in (False, True):
            g = random_graph(1000, 5000, seed=2)
            store = None
            with tempfile.TemporaryDirectory() as tmp:
                if persist:
                    store, g2 = ModelStore.open(f'{tmp}/bench.sqlite', g.actions, g.r_state)
                    for p in g.prototypes:
                        g2.add_state(p)
                    src, act, dst, n, y = g.links()
                    for k in range(g.num_links):
                        g2.set_link(int(src[k]), int(act[k]), int(dst[k]), int(n[k]),
                                    float(y[k]))
                    store.commit_epoch(g2, None, 0, 0.0, 0)
                    g = g2
                agent = SMDPAgent(default_primitives(), LearnerConfig(epsilon=0.0),
                                  Goal('beam'), graph=g, store=store)
                agent.step(0.0, obs[0], False)
                agent.replan()
                times = []
                for k, o in enumerate(obs[1:], 1):
                    t0 = time.perf_counter()
                    agent.step(0.1 * k, o, False)
                    times.append((time.perf_counter() - t0) * 1e3)
                if store is not None:
                    store.close()
            times.sort()
            p50, p99 = times[len(times) // 2], times[int(0.99 * (len(times) - 1))]
            where = 'SQLite commit per epoch' if persist else 'in memory'
            row(f'decision latency, 1,000 states, {label}, {where}, p50', p50, 'ms')
            row(f'decision latency, 1,000 states, {label}, {where}, p99', p99, 'ms')


def bench_distributed_decision():
    """The distributed learner (Ch.5) with 6 components of 500 states each: every step
    moves one component to another known state (an epoch: six links recorded, plans
    updated, arbitration), in memory. The baseline is one component of 500 states."""
    from smc_ros.models.agent import LearnerConfig
    from smc_ros.models.distributed import DistributedAgent
    from smc_ros.models.exploration import default_primitives
    from smc_ros.models.planner import Goal
    from smc_ros.perception.observation import ColourComponent, ColourObservation

    def latencies(k_components, arbitration):
        graphs = {f'hue{2 * i}': random_graph(500, 2500, seed=10 + i)
                  for i in range(k_components)}
        agent = DistributedAgent(default_primitives(), LearnerConfig(
            model='distributed', epsilon=0.0, arbitration=arbitration), Goal('beam'),
            components=graphs)
        rng = np.random.default_rng(3)
        protos = {k: g.prototype_arrays() for k, g in graphs.items()}

        def observation():
            comps = []
            for name, (v, x, y, h) in protos.items():
                j = int(rng.integers(0, 500))
                comps.append(ColourComponent(int(name[3:]), 0.0, 1.0, 1.0, float(x[j]),
                                             float(y[j]), 0.01, 0.1, 0.1))
            return ColourObservation(0.0, tuple(comps))
        obs = [observation() for _ in range(400)]
        agent.step(0.0, obs[0], False)
        times = []
        for k, o in enumerate(obs[1:], 1):
            t0 = time.perf_counter()
            agent.step(0.1 * k, o, False)
            times.append((time.perf_counter() - t0) * 1e3)
        times.sort()
        return times[len(times) // 2], times[int(0.99 * (len(times) - 1))]
    one = latencies(1, 'affordance')
    for arbitration in ('affordance', 'max'):
        p50, p99 = latencies(6, arbitration)
        row(f'distributed decision, 6 components x 500 states, {arbitration}, p50', p50, 'ms',
            '1 component', one[0] / p50)
        row(f'distributed decision, 6 components x 500 states, {arbitration}, p99', p99, 'ms',
            '1 component', one[1] / p99)


def natural_orb(n_images, per_image=300, seed=0):
    """ORB descriptors from rendered views of the natural arena (320x240)."""
    import cv2

    from smc_sim import PioneerWorld, WorldConfig
    w = PioneerWorld(WorldConfig(arena='natural', image_width=320, image_height=240))
    orb = cv2.ORB_create(per_image)
    out = []
    try:
        for k in range(n_images):
            obs, _ = w.reset(seed=seed + k)
            _, d = orb.detectAndCompute(cv2.cvtColor(obs['image'], cv2.COLOR_RGB2GRAY), None)
            if d is not None:
                out.append(d)
    finally:
        w.close()
    return np.concatenate(out)


def bench_quantise():
    import cv2

    from smc_ros.perception import bag_of_words as bow
    train = natural_orb(120)
    query = natural_orb(3, seed=5000)[:300]
    matcher = cv2.BFMatcher(cv2.NORM_HAMMING)
    for v in (1000, 10000):
        if v > len(train):
            raise RuntimeError(f'{len(train)} training descriptors cannot make {v} words')
        words = bow.k_majority(train, v, iterations=4)
        exact_i, exact_d = bow.hamming_nearest(query, words)
        t_c = best_of(lambda: bow.hamming_nearest(query, words), 5)
        t_np = best_of(lambda: bow.hamming_nearest_numpy(query, words), 1)
        t_cv = best_of(lambda: matcher.match(query, words), 5)
        row(f'quantise 300 ORB -> {v} words: C brute force', t_c * 1e3, 'ms', 'numpy',
            t_np / t_c)
        row(f'quantise 300 ORB -> {v} words: cv2.BFMatcher', t_cv * 1e3, 'ms', 'C brute force',
            t_c / t_cv)
        index = bow.HammingIndex.build(words)       # 4 sqrt(V) lists, 3 lists per word
        for nprobe in (4, 6, 8):
            index.nprobe = nprobe
            t_ivf = best_of(lambda: index.nearest(query), 5)
            _, d = index.nearest(query)
            agree = float(np.mean(d == exact_d)) * 100
            row(f'quantise 300 ORB -> {v} words: C index nprobe {nprobe} '
                f'({agree:.1f}% agree)', t_ivf * 1e3, 'ms', 'C brute force', t_c / t_ivf)


def per_call(fn, number, repeats=5):
    """Best of ``repeats`` mean times of ``number`` calls (fast calls are timed in batches)."""
    best = float('inf')
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - t0) / number)
    return best


def random_places(rng, m, v, density, chunk=5000):
    """CSR word lists of ``m`` random binary places (no M x V matrix held at once)."""
    ptr, words = [np.zeros(1, np.int64)], []
    for i0 in range(0, m, chunk):
        r, c = np.nonzero(rng.random((min(chunk, m - i0), v)) < density)
        ptr.append(ptr[-1][-1] + np.cumsum(np.bincount(r, minlength=min(chunk, m - i0))))
        words.append(c.astype(np.int32))
    return np.concatenate(ptr), np.concatenate(words)


def bench_likelihood():
    from smc_ros.perception import fabmap as fm
    rng = np.random.default_rng(0)
    for v in (1000, 10000):
        Z = rng.random((500, v)) < 0.05
        tree = fm.train_chow_liu(Z)
        for density in (0.05, 0.2):
            for m in (100, 1000, 5000):
                places = fm.SparsePlaces.from_observations(rng.random((m, v)) < density, tree)
                z = rng.random(v) < density
                t0, t1 = fm.query_terms(z, tree)
                t_s = per_call(lambda: fm.loglik_sparse(t0, t1, places), 3)
                inv = fm.InvertedPlaces(places, tree)
                words = np.flatnonzero(z)
                t_w = per_call(lambda: inv.loglik_words(words), 50)
                label = f'likelihood V={v} M={m} {int(density * 100)}% present'
                G = places.dense()                    # dense at every size (5000 x 10000: 400 MB)
                t_d = per_call(lambda: fm.loglik_dense(t0, t1, G), 1, 3)
                t_n = per_call(lambda: fm.loglik_dense_numpy(t0, t1, G), 1, 1)
                row(f'{label}: C inverted, from word ids, terms included', t_w * 1e3, 'ms',
                    'C dense', t_d / t_w)
                row(f'{label}: C sparse', t_s * 1e3, 'ms', 'C dense', t_d / t_s)
                row(f'{label}: C dense', t_d * 1e3, 'ms', 'numpy dense', t_n / t_d)
                if v == 10000 and m == 5000:
                    bench_growth(fm, rng, tree, places, inv, density)
    bench_many_places(fm, rng, tree)


def bench_growth(fm, rng, tree, places, inv, density):
    """Adding a place and updating a state, against rebuilding the index (the previous
    form: a new place meant a new index)."""
    v = len(tree.parent)
    t_rebuild = per_call(lambda: fm.InvertedPlaces(places, tree), 1, 3)
    new = [np.flatnonzero(rng.random(v) < density) for _ in range(200)]
    it = iter(new)
    t_add = per_call(lambda: inv.add(next(it)), 40)
    label = f'V={v} M=5000 {int(density * 100)}%'
    row(f'{label}: add one place', t_add * 1e3, 'ms', 'index rebuilt', t_rebuild / t_add)
    scene = rng.random(v) < density     # a state re-observed: 80% of its words, 1% noise

    def view():
        return np.flatnonzero((scene & (rng.random(v) < 0.8)) | (rng.random(v) < 0.01))
    state = inv.add(view())
    for _ in range(9):
        inv.observe(state, view())
    views = iter([view() for _ in range(100)])
    t_obs = per_call(lambda: inv.observe(state, next(views)), 20)
    row(f'{label}: a 10-observation state gains one', t_obs * 1e3, 'ms', 'index rebuilt',
        t_rebuild / t_obs)


def bench_many_places(fm, rng, tree, m=100000, density=0.05):
    v = len(tree.parent)
    ptr, words = random_places(rng, m, v, density)
    one = fm.SparsePlaces.from_observations(np.zeros((1, v), bool), tree)
    places = fm.SparsePlaces(ptr, words, one.defaults, np.zeros(m, np.int32), np.empty(0),
                             one.present)
    inv = fm.InvertedPlaces(places, tree)
    del words
    z = np.flatnonzero(rng.random(v) < density)
    t_w = per_call(lambda: inv.loglik_words(z), 10)
    t0, t1 = fm.query_terms(np.isin(np.arange(v), z), tree)
    t_s = per_call(lambda: fm.loglik_sparse(t0, t1, places), 1, 3)
    label = f'likelihood V={v} M={m} {int(density * 100)}% present'
    row(f'{label}: C inverted, from word ids, terms included', t_w * 1e3, 'ms', 'C sparse',
        t_s / t_w)
    row(f'index memory per place, M={m} {int(density * 100)}% present', inv.nbytes() / m,
        'B/place')


def bench_chow_liu():
    import tracemalloc

    from smc_ros.perception import fabmap as fm
    rng = np.random.default_rng(0)
    for v in (1000, 5000, 10000):
        Z = rng.random((500, v)) < 0.05
        tracemalloc.start()
        t = per_call(lambda: fm.train_chow_liu(Z), 1, 1)
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        mi = fm.mutual_information(Z)
        t_prim = per_call(lambda: fm.maximum_spanning_tree(mi), 1, 1)
        t_prim_np = per_call(lambda: fm.maximum_spanning_tree_numpy(mi), 1, 1)
        row(f'Chow-Liu training V={v} from 500 images', t, 's')
        row(f'Chow-Liu training V={v}: peak memory', peak / 2 ** 20, 'MiB')
        row(f'Chow-Liu V={v}: spanning tree (Prim in C)', t_prim, 's', 'Prim in numpy',
            t_prim_np / t_prim)
        if v == 10000:
            tracemalloc.start()
            t_p = per_call(lambda: fm.train_chow_liu(Z, lower_bound=0.005), 1, 1)
            peak = tracemalloc.get_traced_memory()[1]
            tracemalloc.stop()
            row(f'Chow-Liu V={v}, pairs below 0.005 nats pruned', t_p, 's', 'dense', t / t_p)
            row(f'Chow-Liu V={v}, pruned: peak memory', peak / 2 ** 20, 'MiB')


def bench_perception():
    """The perception node's work per frame at 320x240: colour components plus the full
    appearance pipeline (MSER, ORB at the regions, C quantisation through the index)."""
    import tempfile

    from smc_ros.perception.appearance import AppearancePerception
    from smc_ros.perception.colour import find_components
    from smc_ros.studies.vocabulary import train_from_arena
    from smc_sim import PioneerWorld, WorldConfig
    with tempfile.TemporaryDirectory() as tmp:
        path = f'{tmp}/vocab.npz'
        train_from_arena(path, n_images=60, n_words=1000)
        perc = AppearancePerception(path)
    w = PioneerWorld(WorldConfig(arena='natural', image_width=320, image_height=240))
    frames = []
    for k in range(20):
        obs, _ = w.reset(seed=k)
        frames.append(obs['image'])
    w.close()

    def colour_only():
        for f in frames:
            find_components(f)

    def full():
        for f in frames:
            find_components(f)
            perc.observe(f)

    t_colour = best_of(colour_only, 3) / len(frames)
    t_full = best_of(full, 3) / len(frames)
    row('perception 320x240, colour components', 1.0 / t_colour, 'frames/s')
    row('perception 320x240, colour + appearance words', 1.0 / t_full, 'frames/s',
        'colour only', t_colour / t_full)

    # the keypoint at the region's centroid (the mean of its pixels) against the box centre
    from smc_ros.perception.appearance import LEGACY_KEYPOINTS, AppearanceExtractor
    by_centroid, by_box = AppearanceExtractor(), AppearanceExtractor(keypoints=LEGACY_KEYPOINTS)
    t_centroid = best_of(lambda: [by_centroid.describe(f) for f in frames], 5) / len(frames)
    t_box = best_of(lambda: [by_box.describe(f) for f in frames], 5) / len(frames)
    row('MSER + ORB 320x240, keypoints at region centroids', t_centroid * 1e3, 'ms',
        'at box centres', t_centroid / t_box)


def natural_frames(perc, n, seed=0):
    """``n`` perceived frames of the natural arena at the studies' 160x120, one every 5
    steps of random driving, restarting from a new pose every 200 steps."""
    from smc_ros.models.exploration import default_primitives
    from smc_sim import PioneerWorld, WorldConfig
    prims = default_primitives()
    rng = np.random.default_rng(seed)
    w = PioneerWorld(WorldConfig(arena='natural'))
    out, k, p = [], 0, prims[0]
    obs, _ = w.reset(seed=seed)
    while len(out) < n:
        if k % 200 == 0:
            obs, _ = w.reset(seed=seed + k)
        if k % 15 == 0:
            p = prims[rng.integers(len(prims))]
        if k % 5 == 0:
            out.append(perc.observe(obs['image'], 0.1 * k))
        obs, *_ = w.step((p.v, p.omega))
        k += 1
    w.close()
    return out


def bench_states():
    """Ch.6 and Ch.7 per frame at 500 states, against perceiving the frame: matching a
    frame's features against 500 appearance states; the full POSMDP update (likelihood by
    the inverted index, recursive prior, belief, open set, generator update) with and
    without the location term, and with the dense likelihood as its baseline."""
    import copy
    from dataclasses import replace
    import tempfile

    from smc_ros.models.appearance_states import (
        AppearanceGraph,
        AppearanceStateConfig,
        CategorySimilarity,
    )
    from smc_ros.models.posmdp import PosmdpConfig, PosmdpEstimator
    from smc_ros.perception import fabmap as fm
    from smc_ros.perception.appearance import AppearancePerception
    from smc_ros.studies.vocabulary import train_from_arena
    with tempfile.TemporaryDirectory() as tmp:
        path = f'{tmp}/vocab.npz'
        train_from_arena(path, n_images=60, n_words=500, cooccurrence_drives=30)
        perc = AppearancePerception(path)
    frames = natural_frames(perc, 700)
    build, probe = frames[:600], frames[600:]
    from smc_sim import PioneerWorld, WorldConfig
    w = PioneerWorld(WorldConfig(arena='natural'))
    images = []
    for k in range(20):
        obs, _ = w.reset(seed=100 + k)
        images.append(obs['image'])
    w.close()
    t_perceive = best_of(lambda: [perc.observe(im) for im in images], 3) / len(images)
    row('perceive one 160x120 frame (MSER, ORB, words, floor colours)', t_perceive * 1e3,
        'ms')
    from smc_ros.perception.floor_colour import floor_colours
    t_floor = best_of(lambda: [floor_colours(im) for im in images], 3) / len(images)
    row("the near floor's colours of a frame (smc/floor_colours), its part", t_floor * 1e3,
        'ms', 'perceiving it', t_floor / t_perceive)
    t_median = best_of(lambda: [floor_colours(im, balance='median') for im in images],
                       3) / len(images)
    row('... with appearance.floor_colour_balance: median', t_median * 1e3, 'ms',
        'without it', t_median / t_floor)
    t_chroma = best_of(lambda: [floor_colours(im, balance='median', space='chroma')
                                for im in images], 3) / len(images)
    row('... and appearance.floor_colour_classes: chroma', t_chroma * 1e3, 'ms',
        'perceiving the frame', t_chroma / t_perceive)

    # Ch.6: 500 states, made by forcing every built frame new, then the default rule
    cfg = AppearanceStateConfig()
    g = AppearanceGraph(('a', 'b', 'c', 'd'), replace(cfg, t_matches=1000))
    for o in build:
        if g.num_states >= 500:
            break
        g.state_for(o, 0)
    g.cfg = cfg
    n_states = g.num_states

    def match():
        gg = copy.deepcopy(g)
        t0 = time.perf_counter()
        for o in probe:
            gg.state_for(o, 0)
        return (time.perf_counter() - t0) / len(probe)
    t_match = min(match() for _ in range(3))
    row(f'appearance states: match a frame against {n_states}', t_match * 1e3, 'ms',
        'perceiving it', t_match / t_perceive)
    # the same states, categories matched through the co-occurrence similarity at T_I 0.1
    # (each word matches its partners too: more candidate features a frame)
    g.similarity = CategorySimilarity.from_cooccurrence(perc.cooccurrence, 0.1)
    t_cooc = min(match() for _ in range(3))
    row(f'appearance states: match against {n_states}, co-occurrence I (T_I 0.1)',
        t_cooc * 1e3, 'ms', 'the same word only', t_cooc / t_match)

    # Ch.7: 500 states seen several times each (continuous generators), belief spread
    def estimator(c):
        est = PosmdpEstimator(perc.tree, c, perc.training_bows, 4)
        for o in build[:500]:
            s = est._new_state(*_present(o), 0)
            est.belief = np.full(est.num_states, 1.0 / est.num_states)
        for i, o in enumerate(build):
            present, xy = _present(o)
            s = i % 500
            est.places.observe(s, present)
            est.positions.update(s, present, np.array([x[0] for x in xy]))
            est.frames[s] += 1
            est._counts[(s, 0)] = {s: 10, (s + 1) % 500: 1}
            est._totals[(s, 0)] = 11
        est.map_state = 0
        return est

    def update(est):
        e = copy.deepcopy(est)
        t0 = time.perf_counter()
        for i, o in enumerate(probe):
            e.update(o.words, o.u, o.v, 0, i % 4, 0.1 * i)
        return (time.perf_counter() - t0) / len(probe)
    base = PosmdpConfig(belief='recursive')
    for label, c in (('recursive', base), ('recursive + location', replace(base, location=True))):
        est = estimator(c)
        t = min(update(est) for _ in range(3))
        row(f'posmdp update at {est.num_states} states, {label}', t * 1e3, 'ms',
            'perceiving the frame', t / t_perceive)
        if label == 'recursive':
            t_update = t
            t_commit = _posmdp_commit(est, probe)
            row('posmdp: commit an epoch of 10 frames to the model file', t_commit * 1e3,
                'ms', 'updating those frames', t_commit / (10 * t))
    # baseline: the same likelihood computed densely over the M x V generators
    est = estimator(base)
    G = est.places.dense()
    t0s = []
    for o in probe:
        z = np.zeros(est.v, bool)
        z[o.words] = True
        t0s.append(fm.query_terms(z, est.tree, base.pzge, base.pzgne))
    t_dense = best_of(lambda: [fm.loglik_dense(a, b, G) for a, b in t0s], 3) / len(probe)
    t_inv = best_of(lambda: [est.places.loglik_words(np.unique(o.words)) for o in probe],
                    3) / len(probe)
    row('posmdp likelihood of 500 states, inverted index', t_inv * 1e3, 'ms',
        'dense (FabMap1)', t_inv / t_dense)
    _goal_evidence(build + probe, t_update)


def _goal_evidence(frames, t_update):
    """The goal evidence (learner.goal_evidence): reading a frame, against the POSMDP
    update; a warm refit (100 gradient steps) on a long life's examples (20,000 of each
    class, the most it keeps), which happens at a beam break or a reset, against the same
    steps on the dense examples x vocabulary matrix (goal_evidence.fit_dense, the
    reference), the two compared over 10 steps each, setting up included."""
    from smc_ros.models.goal_evidence import GoalEvidence, fit_dense
    ev = GoalEvidence(500)
    feats = [ev.features(o.words, o.v) for o in frames]
    for k in range(ev.keep):                         # the examples: the frames, over again
        ev.examples[0].append(feats[k % len(feats)])
        ev.examples[1].append(feats[(7 * k + 3) % len(feats)])
    ev.fit()
    t_read = best_of(lambda: [ev.observe(0.1 * i, o.words, o.v, False)
                              for i, o in enumerate(frames)], 3) / len(frames)
    row('goal evidence: read a frame (near-floor words, teacher)', t_read * 1e3, 'ms',
        'posmdp update', t_read / t_update)
    t_col = best_of(lambda: [ev.column(o.words, o.u, o.v, 5) for o in frames], 3) / len(frames)
    row('goal evidence: the column its evidence lies in (evidence_bearing 5)', t_col * 1e3,
        'ms', 'reading the frame', t_col / t_read)
    from smc_ros.models.goal_evidence import ColourLocaliser
    loc = ColourLocaliser()
    for i, o in enumerate(frames):                   # a break every 40 frames
        loc.observe(0.1 * i, o.colours, i % 40 == 39)
    t_loc = best_of(lambda: [loc.column(o.colours, 5) for o in frames], 3) / len(frames)
    row('goal evidence: the column its colours give (evidence_localiser colour)',
        t_loc * 1e3, 'ms', 'reading the frame', t_loc / t_read)
    t_fit = best_of(ev.fit, 3)
    steps, ev.iters = ev.iters, 10                   # the ratio: 10 steps of each
    t_ten = best_of(ev.fit, 3)
    t_dense = best_of(lambda: fit_dense(ev.examples, 500, ev.w, ev.b, 10), 1)
    row(f'goal evidence: warm refit on 40,000 examples ({steps} steps)', t_fit * 1e3, 'ms',
        'the dense reference (10 steps each)', t_ten / t_dense)


def _posmdp_commit(est, probe):
    """Per epoch, what a POSMDP with a model file adds: the rows its last 10 frames changed
    (generators, word positions, T) written in one SQLite transaction."""
    import copy
    import tempfile

    from smc_ros.models.model_store import ModelStore
    from smc_ros.models.posmdp import PosmdpGraph, PosmdpState
    actions = ('a', 'b', 'c', 'd')
    times = []
    with tempfile.TemporaryDirectory() as tmp:
        store, _ = ModelStore.open(f'{tmp}/posmdp.sqlite', actions, 0.05, model='posmdp')
        e = copy.deepcopy(est)
        g = PosmdpGraph(actions, e)
        e._dirty['places'].update(range(e.num_states))
        for q, entry in e.positions._rows.items():
            e._dirty['positions'].update((q, s) for s in entry['state'])
        for s in range(e.num_states):
            g.add_state(PosmdpState(e.h[s]))
        store.commit_epoch(g, None, 0, 0.0, 0)          # the model so far, untimed
        for k in range(0, len(probe) - 9, 10):
            for i, o in enumerate(probe[k:k + 10]):
                e.update(o.words, o.u, o.v, 0, i % 4, 0.1 * (k + i))
            while g.num_states < e.num_states:
                g.add_state(PosmdpState(e.h[g.num_states]))
            t0 = time.perf_counter()
            store.commit_epoch(g, None, k + 1, 0.1 * k, 0)
            times.append(time.perf_counter() - t0)
        store.close()
    return statistics.median(times)


def _present(o):
    present, inverse = np.unique(np.asarray(o.words, np.int64), return_inverse=True)
    xy = np.column_stack([o.u, o.v]).astype(np.float64)
    return present, [xy[inverse == k] for k in range(len(present))]


def main():
    print('smc_ros bench: world, bridge, transport, planner, decisions, bag of words',
          flush=True)
    parts = (bench_world, bench_bridge, bench_transport, bench_planner, bench_decision,
             bench_distributed_decision, bench_quantise, bench_likelihood, bench_chow_liu,
             bench_perception, bench_states)
    chosen = [p for p in parts if not sys.argv[1:] or p.__name__[6:] in sys.argv[1:]]
    for part in chosen:
        print(f'  running {part.__name__} ...', flush=True)
        part()
    width = max(len(r[0]) for r in ROWS)
    print()
    print(f'{"measure".ljust(width)}  {"value":>10}  {"unit":<12}  ratio to baseline')
    print('-' * (width + 48))
    for name, value, unit, base, ratio in ROWS:
        r = f'{ratio:.2f}x {base}' if ratio is not None else ''
        shown = f'{value:10.3f}' if abs(value) < 10 else f'{value:10.1f}'
        print(f'{name.ljust(width)}  {shown}  {unit:<12}  {r}')


if __name__ == '__main__':
    main()
