"""Appearance perception: vocabulary training on the natural arena, words, place recognition,
and the perception node publishing words across processes."""

import numpy as np
import pytest

from smc_ros.perception import fabmap as fm
from smc_ros.perception.appearance import AppearancePerception
from smc_ros.studies.vocabulary import train_from_arena


@pytest.fixture(scope='module')
def vocabulary(tmp_path_factory):
    path = str(tmp_path_factory.mktemp('vocab') / 'natural.npz')
    summary = train_from_arena(path, n_images=25, n_words=300, width=320, height=240)
    assert summary['descriptors'] > 1000 and summary['mean_words_per_image'] > 20
    return path


def test_word_purity_labels_every_feature_with_the_body_under_it(vocabulary, capsys):
    from smc_ros.cli import main
    from smc_ros.studies.vocabulary import camera_size, word_purity
    out = word_purity(vocabulary, n_poses=4, width=320, height=240, min_count=1)
    objects = out['objects']
    assert out['frames'] == 8 and 'walls' in objects
    assert sum(o['features'] for o in objects.values()) == \
        round(out['features_per_frame'] * out['frames'])
    assert sum(o['share_of_features'] for o in objects.values()) == pytest.approx(1, abs=1e-3)
    for o in objects.values():
        assert o['words_purity_at_least_0.8'] <= o['words_purity_at_least_0.5'] <= \
            o['words_seen_on_it']
    assert camera_size() == (160, 120)      # what the studies' vocabularies are trained at
    with pytest.raises(SystemExit):
        main(['word-purity', '--vocabulary', '/nonexistent.npz'])
    assert 'no vocabulary file' in capsys.readouterr().err


def test_train_vocabulary_makes_the_folder_it_writes_into(tmp_path, capsys):
    from smc_ros.cli import main
    out = tmp_path / 'not' / 'yet' / 'vocabulary.npz'
    assert main(['train-vocabulary', '--out', str(out), '--images', '3', '--words', '8',
                 '--cooccurrence-drives', '2']) == 0
    assert out.stat().st_size > 1000
    from smc_ros.perception.appearance import VocabularyFile
    assert VocabularyFile.load(str(out)).cooccurrence.frames == 2 * 19   # counted too
    (tmp_path / 'file').write_text('')
    with pytest.raises(SystemExit):          # refused before any view is drawn
        main(['train-vocabulary', '--out', str(tmp_path / 'file' / 'v.npz')])
    assert '--out' in capsys.readouterr().err


def test_a_trained_vocabulary_quantises_views_and_recognises_a_revisited_place(vocabulary):
    from smc_sim import PioneerWorld, WorldConfig
    perc = AppearancePerception(vocabulary)
    assert perc.vocabulary_size == 300 and perc.tree is not None and perc.index is not None
    world = PioneerWorld(WorldConfig(arena='natural', image_width=320, image_height=240))
    try:
        places, queries = [], []
        for k in range(8):                      # experiment seeds, not the training ones
            obs, _ = world.reset(seed=k)
            places.append(perc.observe(obs['image']).bag(300))
            start = np.array(world.robot_pose())
            for _ in range(5):                  # 0.5 s on: ~10 cm forward, ~5 deg turned
                obs, *_ = world.step((0.2, 0.2))
            moved = np.array(world.robot_pose()) - start
            assert np.hypot(*moved[:2]) > 0.08 and abs(moved[2]) > 0.07
            queries.append(perc.observe(obs['image']).bag(300))
    finally:
        world.close()
    a = perc.observe(np.ascontiguousarray(obs['image']))
    b = perc.observe(np.ascontiguousarray(obs['image']))
    assert np.array_equal(a.words, b.words) and len(a.words) > 10
    assert ((a.u >= 0) & (a.u <= 1) & (a.v >= 0) & (a.v <= 1)).all()
    stored = fm.SparsePlaces.from_observations(np.array(places), perc.tree)
    training = fm.SparsePlaces.from_observations(perc.training_bows, perc.tree)
    correct = 0
    for k, z in enumerate(queries):
        t0, t1 = fm.query_terms(z, perc.tree)
        post = fm.posterior(fm.loglik_sparse(t0, t1, stored),
                            fm.new_place_sampled(t0, t1, training))
        correct += int(np.argmax(post)) == k + 1
    assert correct >= 6, f'{correct} of 8 revisits recognised'


@pytest.mark.ros
def test_perception_node_publishes_words_and_a_debug_image(start_node, probe, vocabulary):
    from sensor_msgs.msg import Image, PointCloud2

    from smc_msg_bridge import qos
    from smc_msg_bridge.observation import cloud_to_appearance, cloud_to_observation
    words, observations, debug = [], [], []
    probe.create_subscription(PointCloud2, 'smc/words', words.append, qos.SENSOR_SUB)
    probe.create_subscription(PointCloud2, 'smc/observation', observations.append,
                              qos.SENSOR_SUB)
    probe.create_subscription(Image, 'smc/debug_image', debug.append, qos.IMAGE_SUB)
    start_node('smc_sim.node', '-p', 'sim_node:world.arena:=natural')
    start_node('smc_ros.nodes.perception_node', '-p', 'perception_node:mode:=both', '-p',
               f'perception_node:vocabulary:={vocabulary}')
    probe.spin_until(lambda: len(words) >= 3 and observations and debug, 40,
                     'words, observations and a debug image')
    obs = cloud_to_appearance(words[-1])
    assert len(obs.words) > 5 and obs.words.max() < 300
    cloud_to_observation(observations[-1])
    assert debug[-1].encoding == 'rgb8' and debug[-1].width == 160


def _l_shaped_region():
    """A grey image with one dark L along its left and bottom edges: an MSER region whose
    bounding box is the whole image (as the floor or a wall is in the arena's views) and whose
    pixels' mean is far from the image centre."""
    img = np.full((120, 160, 3), 200, np.uint8)
    img[:, :30] = 40
    img[90:, :] = 40
    ys, xs = np.nonzero(img[:, :, 0] == 40)
    return img, (xs.mean(), ys.mean())


def _near(kps, point, tol):
    return [k for k in kps if abs(k.pt[0] - point[0]) < tol and abs(k.pt[1] - point[1]) < tol]


def test_a_region_spanning_the_image_gets_its_keypoint_where_its_pixels_are():
    from smc_ros.perception.appearance import AppearanceExtractor, KeypointConfig
    img, centroid = _l_shaped_region()
    old, _ = AppearanceExtractor(keypoints=KeypointConfig('box_centre', 1.0)).describe(img)
    assert _near(old, (80.0, 60.0), 0.6)          # the box centre: the image centre
    new, desc = AppearanceExtractor().describe(img)    # the default: the centroid
    assert KeypointConfig().keypoint == 'centroid' and len(desc) == len(new)
    assert not _near(new, (80.0, 60.0), 0.6)
    assert _near(new, centroid, 1.0)
    dropped, _ = AppearanceExtractor(keypoints=KeypointConfig(max_span=0.9)).describe(img)
    assert not _near(dropped, centroid, 3.0)      # spans the image: not a feature
    assert len(dropped) >= 1                       # the bright rest spans 81% of it: kept
    with pytest.raises(ValueError, match='max_span'):
        KeypointConfig(max_span=1.5)
    with pytest.raises(ValueError, match='keypoint'):
        KeypointConfig('corner')


def test_a_vocabulary_file_carries_its_keypoint_placement_to_the_perception(tmp_path):
    from smc_ros.perception import bag_of_words as bow
    from smc_ros.perception.appearance import LEGACY_KEYPOINTS, KeypointConfig, VocabularyFile
    from smc_ros.studies.vocabulary import train_from_arena
    path = str(tmp_path / 'v.npz')
    train_from_arena(path, n_images=3, n_words=8, keypoints=KeypointConfig(max_span=0.9))
    assert VocabularyFile.load(path).keypoints == KeypointConfig('centroid', 0.9)
    perc = AppearancePerception(path)
    assert perc.extractor.keypoints == KeypointConfig('centroid', 0.9)
    img, centroid = _l_shaped_region()
    seen = perc.observe(img)                      # the L dropped, the bright rest kept
    assert len(seen.words) >= 1
    assert not [(u, v) for u, v in zip(seen.u, seen.v)
                if abs(u * 160 - centroid[0]) < 3 and abs(v * 120 - centroid[1]) < 3]
    data = bow.load_vocabulary(path)              # a file from before the record existed
    old = {k: v for k, v in data.items() if not k.startswith('kp_')}
    bow.save_vocabulary(str(tmp_path / 'old.npz'), **old)
    assert AppearancePerception(str(tmp_path / 'old.npz')).keypoints == LEGACY_KEYPOINTS
    assert LEGACY_KEYPOINTS == KeypointConfig('box_centre', 1.0, 'drop')
    old.update(kp_keypoint=np.array('middle'), kp_max_span=np.array(1.0))
    bow.save_vocabulary(str(tmp_path / 'bad.npz'), **old)
    with pytest.raises(ValueError, match='bad.npz: bad keypoint record'):
        AppearancePerception(str(tmp_path / 'bad.npz'))


def _squares_to_the_edges():
    """A grey image with dark squares in a row from the left edge to the right one."""
    img = np.full((120, 160, 3), 210, np.uint8)
    for x in range(2, 150, 16):
        img[52:62, x:x + 8] = 30
    return img


def test_features_near_the_image_edge_are_described_on_the_mirrored_image():
    from smc_ros.perception.appearance import AppearanceExtractor, KeypointConfig
    img = _squares_to_the_edges()
    padded, pdesc = AppearanceExtractor(keypoints=KeypointConfig(border='pad')).describe(img)
    dropped, ddesc = AppearanceExtractor(keypoints=KeypointConfig(border='drop')).describe(img)
    assert KeypointConfig().border == 'drop'
    xs = sorted(k.pt[0] for k in padded)
    # every square a feature, at its centre in the unpadded image's coordinates
    for x in range(2, 150, 16):
        assert [k for k in padded if abs(k.pt[0] - (x + 3.5)) < 1.5 and abs(k.pt[1] - 56.5) < 1.5]
    assert xs[0] < 10 and xs[-1] > 145
    # ORB's own compute drops what is within its 31 px patch of the edge
    assert all(31 <= k.pt[0] <= 129 for k in dropped) and 0 < len(dropped) < len(padded)
    same = {(k.pt, tuple(d)) for k, d in zip(padded, pdesc)}
    assert all((k.pt, tuple(d)) in same for k, d in zip(dropped, ddesc))   # inside: identical
    with pytest.raises(ValueError, match='border'):
        KeypointConfig(border='wrap')


def test_a_smaller_orb_patch_describes_features_nearer_the_edge(tmp_path):
    from smc_ros.perception import bag_of_words as bow
    from smc_ros.perception.appearance import AppearanceExtractor, KeypointConfig
    img = _squares_to_the_edges()
    wide, _ = AppearanceExtractor().describe(img)
    small, desc = AppearanceExtractor(keypoints=KeypointConfig(patch=15)).describe(img)
    assert KeypointConfig().patch == 31 and len(desc) == len(small)
    assert all(31 <= k.pt[0] <= 129 for k in wide)
    assert all(15 <= k.pt[0] <= 145 for k in small) and len(small) > len(wide)
    assert min(k.pt[0] for k in small) < 31 and max(k.pt[0] for k in small) > 129
    with pytest.raises(ValueError, match='patch must be in'):
        KeypointConfig(patch=3)
    path = str(tmp_path / 'v.npz')              # the file records it, the perception uses it
    train_from_arena(path, n_images=3, n_words=8, keypoints=KeypointConfig(patch=15))
    perc = AppearancePerception(path)
    assert perc.keypoints == KeypointConfig(patch=15)
    seen = perc.observe(img)
    assert (seen.u < 31 / 160).any() and ((seen.u >= 15 / 160) & (seen.u <= 145 / 160)).all()
    data = bow.load_vocabulary(path)            # a file from before the patch was recorded
    bow.save_vocabulary(str(tmp_path / 'old.npz'),
                        **{k: v for k, v in data.items() if k != 'kp_patch'})
    assert AppearancePerception(str(tmp_path / 'old.npz')).keypoints.patch == 31


def test_a_vocabulary_file_without_a_border_record_drops_edge_features(tmp_path):
    from smc_ros.perception import bag_of_words as bow
    from smc_ros.perception.appearance import KeypointConfig
    path = str(tmp_path / 'v.npz')
    train_from_arena(path, n_images=3, n_words=8, keypoints=KeypointConfig(border='pad'))
    assert AppearancePerception(path).keypoints == KeypointConfig('centroid', 1.0, 'pad')
    data = bow.load_vocabulary(path)
    old = {k: v for k, v in data.items() if k != 'kp_border'}
    bow.save_vocabulary(str(tmp_path / 'old.npz'), **old)
    perc = AppearancePerception(str(tmp_path / 'old.npz'))
    assert perc.keypoints == KeypointConfig('centroid', 1.0, 'drop')
    seen = perc.observe(_squares_to_the_edges())
    assert len(seen.words) and ((seen.u >= 31 / 160) & (seen.u <= 129 / 160)).all()
    bow.save_vocabulary(str(tmp_path / 'bad.npz'), **old, kp_border=np.array('wrap'))
    with pytest.raises(ValueError, match='bad.npz: bad keypoint record'):
        AppearancePerception(str(tmp_path / 'bad.npz'))


def test_train_vocabulary_refuses_a_bad_span(tmp_path, capsys):
    from smc_ros.cli import main
    with pytest.raises(SystemExit):
        main(['train-vocabulary', '--out', str(tmp_path / 'v.npz'), '--max-span', '0'])
    assert 'max_span' in capsys.readouterr().err and not (tmp_path / 'v.npz').exists()


def test_train_vocabulary_records_the_border_it_was_asked_for(tmp_path, capsys):
    import json

    from smc_ros.cli import main
    from smc_ros.studies.runner import describe_vocabulary
    out = str(tmp_path / 'v.npz')
    assert main(['train-vocabulary', '--out', out, '--images', '2', '--words', '8',
                 '--border', 'pad', '--cooccurrence-drives', '0']) == 0
    assert json.loads(capsys.readouterr().out)['border'] == 'pad'
    assert describe_vocabulary(out)['border'] == 'pad'
    assert AppearancePerception(out).keypoints.border == 'pad'
    with pytest.raises(SystemExit):
        main(['train-vocabulary', '--out', str(tmp_path / 'w.npz'), '--border', 'wrap'])
    assert 'wrap' in capsys.readouterr().err and not (tmp_path / 'w.npz').exists()


def test_the_one_pass_centroids_equal_each_regions_own_mean():
    import cv2

    from smc_ros.perception.appearance import AppearanceConfig, _centroids
    from smc_sim import PioneerWorld, WorldConfig
    c = AppearanceConfig()
    mser = cv2.MSER_create(delta=c.mser_delta, min_area=c.mser_min_area,
                           max_area=c.mser_max_area)
    world = PioneerWorld(WorldConfig(arena='natural'))
    try:
        regions = []
        for k in range(3):
            obs, _ = world.reset(seed=k)
            regions += list(mser.detectRegions(cv2.cvtColor(obs['image'],
                                                            cv2.COLOR_RGB2GRAY))[0])
    finally:
        world.close()
    assert len(regions) > 50
    assert np.array_equal(_centroids(regions), np.array([r.mean(axis=0) for r in regions]))
    assert _centroids([]).shape == (0, 2)
