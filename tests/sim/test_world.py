"""The simulated world's contract: Gymnasium shape, determinism, kinematics, sensors."""

import math
import os
import signal
import subprocess
import sys

import numpy as np
import pytest

from smc_sim import PioneerWorld, WorldConfig, pioneer


@pytest.fixture
def world():
    w = PioneerWorld(WorldConfig())
    yield w
    w.close()


def test_reset_and_step_follow_the_gymnasium_contract(world):
    obs, info = world.reset(seed=3)
    assert set(obs) == {'image', 'beam', 'odom'}
    assert obs['image'].shape == (120, 160, 3) and obs['image'].dtype == np.uint8
    assert isinstance(obs['beam'], bool)
    assert obs['odom'].shape == (5,)
    out = world.step((0.2, 0.0))
    assert len(out) == 5
    obs, reward, terminated, truncated, info = out
    assert reward == 0.0 and terminated is False and truncated is False
    assert math.isclose(info['sim_time'], 0.1)
    for key in ('robot_pose', 'objects', 'in_view', 'beam_broken_by', 'contacts'):
        assert key in info


def test_same_seed_same_run_other_seed_other_start():
    def run(seed):
        w = PioneerWorld(WorldConfig())
        try:
            obs, info = w.reset(seed=seed)
            poses = [info['robot_pose']]
            for a in [(0.3, 0.0)] * 10 + [(0.0, 1.0)] * 5 + [(-0.2, 0.3)] * 5:
                obs, *_, info = w.step(a)
                poses.append(info['robot_pose'])
            return np.array(poses), obs['image'], info['objects']
        finally:
            w.close()

    a, b, c = run(11), run(11), run(12)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert a[2] == b[2]
    assert not np.allclose(a[0][0], c[0][0])


def test_marker_ahead_start_faces_the_marker_with_the_way_clear():
    # start 'marker_ahead' (the approach alone, docs/studies.md): the marker start_distance
    # ahead within start_bearing_deg, in the camera's view, and no other body nearer the
    # segment between them than its own footprint
    from smc_sim.arenas import footprint_radius
    w = PioneerWorld(WorldConfig(arena='natural', start='marker_ahead'))
    try:
        radius = {o.name: footprint_radius(o) for o in w.layout.objects}
        for seed in range(12):
            _, info = w.reset(seed=seed)
            x, y, yaw = info['robot_pose']
            mx, my = info['objects']['marker']
            d = math.hypot(mx - x, my - y)
            bearing = math.atan2(my - y, mx - x) - yaw
            bearing = math.degrees(math.atan2(math.sin(bearing), math.cos(bearing)))
            assert 0.75 < d < 1.45 and abs(bearing) <= 21.0, (seed, d, bearing)
            assert 'marker' in info['in_view']
            for name, (ox, oy) in info['objects'].items():
                if name == 'marker':
                    continue
                t = max(0.0, min(1.0, ((ox - x) * (mx - x) + (oy - y) * (my - y)) / d ** 2))
                gap = math.hypot(ox - (x + t * (mx - x)), oy - (y + t * (my - y)))
                assert gap > radius[name], (seed, name, gap)
        # the default start is unchanged: anywhere, the marker seldom ahead
        w2 = PioneerWorld(WorldConfig(arena='natural'))
        try:
            seen = sum('marker' in w2.reset(seed=s)[1]['in_view'] for s in range(12))
        finally:
            w2.close()
        assert seen < 12
    finally:
        w.close()
    for bad in ((1.0, 0.5), (1.0,), (0.5, 1.0, 1.5), ('near', 'far')):
        with pytest.raises(ValueError, match='start_distance'):
            WorldConfig(start='marker_ahead', start_distance=bad)


def test_a_fixed_scene_keeps_the_objects_where_they_are_and_moves_only_the_robot():
    # reset option scene_seed (study --scene fixed): every reset with one scene seed has
    # its objects in the same places, the robot starts anew from the reset's seed, clear
    # of them (under 'marker_ahead', facing the marker with the way clear)
    for start in ('random', 'marker_ahead'):
        w = PioneerWorld(WorldConfig(arena='natural', start=start))
        try:
            scenes, poses = set(), set()
            for seed in range(6):
                _, info = w.reset(seed=seed, options={'scene_seed': 3})
                scenes.add(tuple(sorted((k, round(x, 6), round(y, 6))
                                        for k, (x, y) in info['objects'].items())))
                x, y, yaw = info['robot_pose']
                poses.add((round(x, 3), round(y, 3)))
                near = min(math.hypot(ox - x, oy - y) for ox, oy in info['objects'].values())
                assert near >= 0.69, (start, seed, near)
                if start == 'marker_ahead':
                    mx, my = info['objects']['marker']
                    bearing = math.atan2(my - y, mx - x) - yaw
                    bearing = math.degrees(math.atan2(math.sin(bearing), math.cos(bearing)))
                    assert 0.79 < math.hypot(mx - x, my - y) < 1.41 and abs(bearing) <= 20.5
                    assert 'marker' in info['in_view'], (seed, info['in_view'])
            assert len(scenes) == 1 and len(poses) == 6, (start, scenes, poses)
            marker = {name: (x, y) for name, x, y in next(iter(scenes))}['marker']
            other = w.reset(seed=0, options={'scene_seed': 4})[1]['objects']['marker']
            assert math.dist(other, marker) > 0.01, (start, other, marker)
        finally:
            w.close()


def test_truncated_after_max_episode_time():
    w = PioneerWorld(WorldConfig(max_episode_time=0.3))
    try:
        w.reset(seed=0)
        flags = [w.step((0.0, 0.0))[3] for _ in range(3)]
        assert flags == [False, False, True]
    finally:
        w.close()


def test_drives_differentially_at_the_commanded_speed(world):
    world.reset(seed=1, options={'robot_pose': (0.0, 0.0, 0.0), 'objects': {'marker': (1.5, 1.5)}})
    for _ in range(20):                      # 2 s at 0.3 m/s
        *_, info = world.step((0.3, 0.0))
    x, y, yaw = info['robot_pose']
    assert 0.5 < x < 0.62 and abs(y) < 0.03 and abs(yaw) < 0.05
    odom = world.odometry
    assert abs(odom.x - x) < 0.03 and abs(odom.v - 0.3) < 0.03
    for _ in range(10):                      # 1 s at 1 rad/s, counter-clockwise
        *_, info = world.step((0.0, 1.0))
    assert 0.85 < info['robot_pose'][2] < 1.1
    assert abs(world.odometry.omega - 1.0) < 0.1


def test_commands_are_clamped_and_non_finite_refused(world):
    world.reset(seed=0)
    assert world.set_command(5.0, -20.0) == (pioneer.MAX_LINEAR, -pioneer.MAX_ANGULAR)
    assert math.isclose(pioneer.MAX_ANGULAR, math.radians(300))
    with pytest.raises(ValueError, match='finite'):
        world.set_command(float('nan'), 0.0)
    with pytest.raises(ValueError, match='finite'):
        world.step((0.0, float('inf')))


def test_beam_breaks_when_the_marker_sits_in_the_gripper(world):
    grasp_x = pioneer.BEAM_X
    obs, info = world.reset(seed=0, options={'robot_pose': (0.0, 0.0, 0.0),
                                             'objects': {'marker': (grasp_x, 0.0)}})
    assert obs['beam'] is True and info['beam_broken_by'] == 'marker'
    obs, info = world.reset(seed=0, options={'robot_pose': (0.0, 0.0, 0.0),
                                             'objects': {'marker': (1.0, 0.0)}})
    assert obs['beam'] is False and info['beam_broken_by'] is None
    assert info['in_view'] == ['marker']
    # driving at it pushes it into the grasp position and breaks the beam
    for _ in range(60):
        obs, *_, info = world.step((0.15, 0.0))
        if obs['beam']:
            break
    assert obs['beam'] and info['beam_broken_by'] == 'marker'


def test_in_the_natural_arena_only_the_marker_breaks_the_beam():
    """The Ch.6/7 task: the goal is the beam, which only the marker can break. The panel's
    end (0.1 m, narrower than the gripper) reaches across the beam and leaves it clear."""
    w = PioneerWorld(WorldConfig(arena='natural'))
    try:
        far = {'marker': (-1.5, -1.5), 'crate': (-1.5, 1.5), 'drum': (1.5, -1.5),
               'panel': (-1.0, 0.0)}
        facing_y = {'robot_pose': (0.0, 0.0, math.pi / 2)}
        # the panel is 0.5 m long in y: its end 2 cm past the beam, its body ahead
        panel_in_gripper = {**far, 'panel': (0.0, pioneer.BEAM_X + 0.23)}
        obs, info = w.reset(seed=0, options={**facing_y, 'objects': panel_in_gripper})
        assert w.body_across_beam() == 'panel'
        assert obs['beam'] is False and info['beam_broken_by'] is None
        obs, info = w.reset(seed=0, options={**facing_y, 'objects': {
            **far, 'marker': (0.0, pioneer.BEAM_X)}})
        assert obs['beam'] is True and info['beam_broken_by'] == 'marker'
    finally:
        w.close()


def test_marker_behind_is_not_in_view(world):
    _, info = world.reset(seed=0, options={'robot_pose': (0.0, 0.0, 0.0),
                                           'objects': {'marker': (-1.0, 0.0)}})
    assert info['in_view'] == []


def test_the_camera_sees_the_red_marker_where_it_is(world):
    obs, _ = world.reset(seed=0, options={'robot_pose': (0.0, 0.0, 0.0),
                                          'objects': {'marker': (1.0, 0.3)}})
    img = obs['image'].astype(int)
    red = (img[:, :, 0] > 150) & (img[:, :, 1] < 80) & (img[:, :, 2] < 80)
    assert red.sum() > 20
    cols = np.nonzero(red)[1]
    assert cols.mean() < 80          # marker to the left (y > 0) appears left of centre


def test_the_view_label_names_what_is_in_front_of_the_camera():
    """Ground truth for Ch.7's scores: a big object close ahead is the label; with nothing
    near, the wall ahead and which third of it (wall 0 is +x, its thirds along y)."""
    w = PioneerWorld(WorldConfig(arena='natural'))
    try:
        far = {'marker': (-1.5, -1.5), 'crate': (-1.5, 1.5), 'drum': (1.5, -1.5),
               'panel': (-1.0, 0.0)}
        _, info = w.reset(seed=0, options={'robot_pose': (0.0, 0.0, 0.0),
                                           'objects': {**far, 'crate': (0.6, 0.0)}})
        assert info['view_label'] == 'crate'
        _, info = w.reset(seed=0, options={'robot_pose': (0.0, 0.0, 0.0), 'objects': far})
        assert info['view_label'] == 'wall_0/1'
        _, info = w.reset(seed=0, options={'robot_pose': (0.0, 1.2, 0.0), 'objects': far})
        assert info['view_label'] == 'wall_0/2'
        _, info = w.reset(seed=0, options={'robot_pose': (0.0, 0.0, math.pi / 2),
                                           'objects': far})
        assert info['view_label'] == 'wall_2/1'
    finally:
        w.close()


def test_the_bearing_to_an_object_is_from_the_camera_positive_to_the_left():
    """Ground truth for scoring whether a learner's states tell where the marker is
    (``bearing_state`` in a study's runs.csv)."""
    w = PioneerWorld(WorldConfig(arena='natural'))
    try:
        far = {'crate': (-1.5, 1.5), 'drum': (1.5, -1.5), 'panel': (-1.0, -0.5)}
        cx = w.config.camera_x
        for pose, marker, bearing in (((0.0, 0.0, 0.0), (1.0, 0.0), 0.0),
                                      ((0.0, 0.0, 0.0), (1.0 + cx, 1.0), math.pi / 4),
                                      ((-cx, 0.0, 0.0), (1.0, -1.0), -math.pi / 4),
                                      ((0.0, -cx, math.pi / 2), (1.0, 1.0), -math.pi / 4),
                                      # beside the axle: behind the camera, to the left
                                      ((0.0, 0.0, 0.0), (cx - 0.5, 0.5), 3 * math.pi / 4)):
            w.reset(seed=0, options={'robot_pose': pose, 'objects': {**far, 'marker': marker}})
            assert w.bearing_to('marker') == pytest.approx(bearing, abs=1e-3), (pose, marker)
        assert w.camera_pose() == pytest.approx((cx, 0.0, 0.0), abs=1e-3)
    finally:
        w.close()


def test_the_checker_arena_paints_the_marker_alone_black_and_white():
    """``natural_checker``: the marker in a pattern no other body has; everything else as
    in ``natural``, so the same pose shows the same scenery."""
    far = {'marker': (1.0, 0.0), 'crate': (-1.5, 1.5), 'drum': (1.5, -1.5),
           'panel': (-1.0, 0.0)}
    views = {}
    for arena in ('natural', 'natural_checker'):
        w = PioneerWorld(WorldConfig(arena=arena))
        try:
            obs, _ = w.reset(seed=0, options={'robot_pose': (0.0, 0.0, 0.0), 'objects': far})
            img = obs['image']
            vv, uu = np.mgrid[:img.shape[0], :img.shape[1]]
            labels = np.asarray(w.labels_at((uu.ravel() + 0.5) / img.shape[1],
                                            (vv.ravel() + 0.5) / img.shape[0]))
            labels = labels.reshape(img.shape[:2])
            views[arena] = img.astype(int), labels
        finally:
            w.close()
    (a, la), (b, lb) = views['natural'], views['natural_checker']
    assert (la == lb).all() and (la == 'marker').sum() > 50

    def grey(img, mask):                   # share of the pixels without colour
        px = img[mask]
        return float((px.max(axis=1) - px.min(axis=1) < 30).mean())
    marker = la == 'marker'
    assert grey(b, marker) > 0.9 > 0.5 > grey(a, marker)
    assert b[marker].mean(axis=1).std() > 40         # dark and light squares, not one grey
    assert np.array_equal(a[~marker], b[~marker])


@pytest.mark.parametrize('arena', ['single_object', 'multi_object', 'natural',
                                   'natural_checker'])
def test_every_arena_builds_and_renders(arena):
    w = PioneerWorld(WorldConfig(arena=arena))
    try:
        obs, info = w.reset(seed=5)
        assert obs['image'].std() > 1.0
        assert 'marker' in info['objects']
        h = w.layout.half_size
        for x, y in info['objects'].values():
            assert abs(x) < h and abs(y) < h
    finally:
        w.close()


def test_natural_arena_has_texture_for_feature_detectors():
    import cv2
    counts = {}
    for arena in ('single_object', 'natural'):
        w = PioneerWorld(WorldConfig(arena=arena, image_width=320, image_height=240))
        try:
            n = []
            for seed in range(3):
                obs, _ = w.reset(seed=seed)
                gray = cv2.cvtColor(obs['image'], cv2.COLOR_RGB2GRAY)
                n.append(len(cv2.ORB_create(500).detect(gray, None)))
            counts[arena] = np.mean(n)
        finally:
            w.close()
    assert counts['natural'] > 100 and counts['natural'] > 5 * max(counts['single_object'], 1)


def test_a_camera_on_auto_shifts_the_colours_and_leaves_the_world_as_it_was():
    # --camera auto (docs/studies.md): the same seed puts everything where the fixed camera's
    # world puts it; each image comes out at one mean brightness; each reset draws a white
    # balance of its own, the same for the same seed
    def first_images(config, seed):
        w = PioneerWorld(config)
        try:
            obs, info = w.reset(seed=seed)
            images = [obs['image']]
            for _ in range(8):
                obs, *_, info = w.step((0.0, 0.8))
                images.append(obs['image'])
            return np.array(images, np.float64), info['robot_pose'], info['objects']
        finally:
            w.close()

    fixed = WorldConfig(arena='natural')
    auto = WorldConfig(arena='natural', auto_exposure=True, white_balance_jitter=0.15)
    plain, pose, objects = first_images(fixed, 4)
    shifted, pose_auto, objects_auto = first_images(auto, 4)
    again = first_images(auto, 4)[0]
    other, other_plain = first_images(auto, 5)[0], first_images(fixed, 5)[0]
    np.testing.assert_array_equal(pose, pose_auto)
    assert objects == objects_auto
    np.testing.assert_array_equal(shifted, again)
    means = shifted.mean(axis=(1, 2, 3))
    assert np.all(np.abs(means - 128.0) < 2.0), means
    assert np.ptp(plain.mean(axis=(1, 2, 3))) > np.ptp(means)
    ratio = lambda imgs: imgs.mean(axis=(0, 1, 2)) / imgs.mean()          # noqa: E731
    # the channels' balance moved from the rendered one, and by another white balance for
    # another seed
    balance, balance_other = ratio(shifted) / ratio(plain), ratio(other) / ratio(other_plain)
    assert np.abs(balance - 1.0).max() > 0.02
    assert np.abs(balance - balance_other).max() > 0.02
    with pytest.raises(ValueError, match='white_balance_jitter must be in'):
        WorldConfig(white_balance_jitter=0.9)


@pytest.mark.parametrize('bad, message', [
    ({'arena': 'moon'}, 'arena must be one of'),
    ({'image_width': 0}, 'image_width must be in'),
    ({'hfov_deg': float('nan')}, 'hfov_deg must be finite'),
    ({'spawn_half_extent': 1.9}, 'spawn_half_extent must be at most'),
])
def test_bad_world_config_is_refused_by_name(bad, message):
    with pytest.raises(ValueError, match=message):
        WorldConfig(**bad)


def test_unknown_world_parameter_is_refused():
    with pytest.raises(ValueError, match='unknown world parameter'):
        WorldConfig.from_dict({'arena': 'natural', 'gravity': 3})


def test_two_worlds_coexist():
    a, b = PioneerWorld(WorldConfig()), PioneerWorld(WorldConfig(arena='natural'))
    try:
        a.reset(seed=1)
        b.reset(seed=1)
        a.step((0.3, 0.0))
        assert a.sim_time > b.sim_time
    finally:
        a.close()
        b.close()


def test_a_simulator_killed_mid_run_leaves_no_files_in_the_temp_dir(tmp_path):
    # the fault tests and a user's Ctrl-\ kill the sim without its close(); the textures
    # and URDF it wrote to build the scene must not pile up in /tmp over many such runs
    script = ('import sys\n'
              'from smc_sim import PioneerWorld, WorldConfig\n'
              'w = PioneerWorld(WorldConfig(arena="natural"))\n'
              'w.reset(seed=2)\n'
              'w.reset(seed=3)\n'
              'obs, *_ = w.step((0.2, 0.3))\n'
              'assert obs["image"].std() > 0\n'
              'print("running", flush=True)\n'
              'sys.stdin.read()\n')
    proc = subprocess.Popen([sys.executable, '-c', script], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, env={**os.environ, 'TMPDIR': str(tmp_path)},
                            text=True)
    try:
        assert proc.stdout.readline().strip() == 'running'
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    assert proc.returncode == -signal.SIGKILL
    assert sorted(p.name for p in tmp_path.iterdir()) == []
