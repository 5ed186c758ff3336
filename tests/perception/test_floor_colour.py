"""The near floor's colours by image column (smc_ros/perception/floor_colour.py) and their
message on smc/floor_colours (msg_bridge/observation.py)."""

import numpy as np
import pytest
from sensor_msgs.msg import PointField
from std_msgs.msg import Header

from smc_msg_bridge.observation import cloud_to_colours, colours_to_cloud
from smc_ros.perception.floor_colour import (
    CLASSES,
    COLUMNS,
    DARK_CLASS,
    balanced,
    colour_classes,
    floor_colours,
)

RED = (230, 20, 20)            # class 3 x 16 + 0 + 0 = 48
GREY = (120, 120, 120)         # class 1 x 16 + 1 x 4 + 1 = 21


def scene(patch_cols=None, patch_rows=(90, 120)):
    img = np.zeros((120, 160, 3), np.uint8)
    img[:] = GREY
    if patch_cols is not None:
        img[patch_rows[0]:patch_rows[1], patch_cols[0]:patch_cols[1]] = RED
    return img


def test_the_shares_say_which_colour_lies_in_which_column_of_the_near_floor():
    assert colour_classes(scene()[:1, :1])[0, 0] == 21
    c = floor_colours(scene((120, 160)))
    assert c.shape == (COLUMNS, CLASSES) and c.dtype == np.float32
    assert c.sum() == pytest.approx(1.0)
    red = c[:, 48]
    assert np.all(red[15:] > 0) and np.all(red[:15] == 0)          # the right quarter
    assert red.sum() == pytest.approx(40 * 30 / (160 * 60))
    above = floor_colours(scene((120, 160), patch_rows=(0, 50)))      # above the row
    assert above[:, 48].sum() == 0 and above[:, 21].sum() == pytest.approx(1.0)
    assert floor_colours(scene((0, 8)), columns=5)[0, 48] > 0


def test_a_new_white_balance_moves_the_classes_and_the_median_balance_puts_them_back():
    # a camera on auto: a gain per channel (white balance), then one for the whole image
    # (exposure). Without balance most pixels change class; with the median balance
    # (appearance.floor_colour_balance: median) all but those a rounding moves across a
    # class boundary keep theirs
    rng = np.random.default_rng(0)
    img = np.kron(rng.integers(20, 200, (12, 16, 3)), np.ones((10, 10, 1))).astype(np.uint8)
    for gains, exposure in (((1.12, 0.9, 1.05), 1.1), ((0.87, 1.1, 0.95), 0.8)):
        cam = np.clip(img * np.array(gains) * exposure + 0.5, 0, 255).astype(np.uint8)
        raw = (colour_classes(cam) == colour_classes(img)).mean()
        kept = (colour_classes(balanced(cam, 'median')) ==
                colour_classes(balanced(img, 'median'))).mean()
        assert raw < 0.6 and kept > 0.97, (raw, kept)
        same = floor_colours(cam, balance='median') - floor_colours(img, balance='median')
        assert np.abs(same).sum() < 0.1
    np.testing.assert_array_equal(balanced(img, 'none'), img)
    assert np.median(balanced(img, 'median').reshape(-1, 3), axis=0) == \
        pytest.approx([128, 128, 128], abs=1)
    with pytest.raises(ValueError, match='balance must be one of'):
        floor_colours(img, balance='grey')


def test_chromaticity_classes_keep_through_exposure_and_with_the_median_through_white_balance():
    # appearance.floor_colour_classes: chroma. A pixel's class is its bin of (R, G) / sum,
    # so an exposure (one gain for all three channels) keeps it; a white balance moves it,
    # and the median balance puts it back. The RGB classes lose most pixels to either.
    assert colour_classes(scene()[:1, :1], space='chroma')[0, 0] == 2 * 8 + 2
    assert colour_classes(np.full((1, 1, 3), RED, np.uint8), space='chroma')[0, 0] == 6 * 8
    assert colour_classes(np.full((1, 1, 3), 10, np.uint8), space='chroma')[0, 0] == DARK_CLASS
    rng = np.random.default_rng(1)
    img = np.kron(rng.integers(30, 200, (12, 16, 3)), np.ones((10, 10, 1))).astype(np.uint8)
    x = img.reshape(-1, 3).astype(float)        # the definition, in floats
    r, g = (np.minimum(np.floor(x[:, k] / x.sum(axis=1) * 8), 7) for k in (0, 1))
    np.testing.assert_array_equal(colour_classes(img, space='chroma').ravel(), r * 8 + g)

    def kept(a, b, **kw):
        return (colour_classes(a, **kw) == colour_classes(b, **kw)).mean()
    for exposure in (0.7, 1.25):
        cam = np.clip(img * exposure + 0.5, 0, 255).astype(np.uint8)
        assert kept(cam, img, space='chroma') > 0.9 > 0.6 > kept(cam, img)
    cam = np.clip(img * np.array((1.12, 0.88, 1.0)) + 0.5, 0, 255).astype(np.uint8)
    assert kept(cam, img, space='chroma') < 0.7
    assert kept(cam, img, space='chroma', balance='median') > 0.95
    f = floor_colours(cam, balance='median', space='chroma')
    assert f.shape == (COLUMNS, CLASSES) and f.sum() == pytest.approx(1.0)
    with pytest.raises(ValueError, match='classes must be one of'):
        floor_colours(img, space='hsv')


def test_bad_images_and_settings_are_refused():
    for bad in (np.zeros((120, 160), np.uint8), np.zeros((120, 160, 3), np.float32),
                np.zeros((120, 160, 4), np.uint8)):
        with pytest.raises(ValueError, match='H x W x 3 uint8'):
            floor_colours(bad)
    with pytest.raises(ValueError, match='columns'):
        floor_colours(scene(), columns=161)
    with pytest.raises(ValueError, match='floor row'):
        floor_colours(scene(), lower=1.0)


def test_the_floor_colours_message_round_trips_and_refuses_cells_off_the_grid():
    c = floor_colours(scene((50, 90)))
    h = Header()
    h.stamp.sec, h.stamp.nanosec = 12, 500_000_000
    msg = colours_to_cloud(c, h)
    assert msg.width == np.count_nonzero(c)
    stamp, back, classes = cloud_to_colours(msg)
    assert stamp == 12.5 and np.array_equal(back, c) and classes == 'rgb/none'
    # the colour field's name says which classes it holds (the default's as before)
    for name, field in (('rgb/none', 'colour'), ('rgb/median', 'colour_rgb_median'),
                        ('chroma/median', 'colour_chroma_median'),
                        ('chroma/none', 'colour_chroma_none')):
        named = colours_to_cloud(c, h, name)
        assert [f.name for f in named.fields] == ['column', field, 'share']
        assert cloud_to_colours(named)[2] == name
        assert np.array_equal(cloud_to_colours(named)[1], c)
    with pytest.raises(ValueError, match='balance must be one of'):
        colours_to_cloud(c, h, 'rgb/grey')
    for fields, match in ((('colour_hsv_none',), "'colour_hsv_none'.*one of"),
                          (('colour', 'colour_chroma_median'), 'one colour field'),
                          ((), 'one colour field')):
        odd = colours_to_cloud(c, h)
        odd.fields = [odd.fields[0], *[PointField(name=n, offset=4, datatype=PointField.UINT32,
                                                  count=1) for n in fields], odd.fields[2]]
        with pytest.raises(ValueError, match=match):
            cloud_to_colours(odd)
    with pytest.raises(ValueError, match='must be'):
        colours_to_cloud(c[:5], h)
    for field, value, match in (('column', COLUMNS, 'outside'), ('colour', CLASSES, 'outside'),
                                ('share', 1.5, 'share'), ('share', np.nan, 'non-finite')):
        rec = np.frombuffer(bytes(msg.data), np.dtype([('column', '<u4'), ('colour', '<u4'),
                                                       ('share', '<f4')])).copy()
        rec[field][0] = value
        bad = colours_to_cloud(c, h)
        bad.data = rec.tobytes()
        with pytest.raises(ValueError, match=match):
            cloud_to_colours(bad)
    rec = np.frombuffer(bytes(msg.data), np.dtype([('column', '<u4'), ('colour', '<u4'),
                                                   ('share', '<f4')])).copy()
    rec[1] = rec[0]
    twice = colours_to_cloud(c, h)
    twice.data = rec.tobytes()
    with pytest.raises(ValueError, match='twice'):
        cloud_to_colours(twice)
