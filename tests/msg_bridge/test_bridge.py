"""msg_bridge: round trips and bad input for every conversion."""

import array
import math

from geometry_msgs.msg import Twist
import numpy as np
import pytest
from sensor_msgs.msg import Image, PointCloud2, Range

from smc_msg_bridge.beam import beam_to_range, range_to_beam
from smc_msg_bridge.image import array_to_image, image_to_array, image_to_rgb
from smc_msg_bridge.observation import cloud_to_observation, observation_to_cloud
from smc_msg_bridge.twist import action_to_twist, twist_to_velocity, velocity_to_twist
from smc_ros.models.actions import MotorPrimitive
from smc_ros.perception.observation import ColourComponent, ColourObservation


@pytest.mark.parametrize('encoding, channels', [('rgb8', 3), ('bgr8', 3), ('rgba8', 4),
                                                ('bgra8', 4), ('mono8', 1)])
def test_image_round_trip(encoding, channels):
    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, (7, 5, channels), dtype=np.uint8)
    msg = array_to_image(img, encoding, frame_id='cam')
    assert (msg.width, msg.height, msg.step, msg.encoding) == (5, 7, 5 * channels, encoding)
    assert msg.header.frame_id == 'cam'
    np.testing.assert_array_equal(image_to_array(msg), img)


def test_rgb_from_other_encodings():
    rgb = np.random.default_rng(1).integers(0, 256, (4, 6, 3), dtype=np.uint8)
    np.testing.assert_array_equal(image_to_rgb(array_to_image(rgb[:, :, ::-1], 'bgr8')), rgb)
    rgba = np.dstack([rgb, np.full((4, 6), 255, np.uint8)])
    np.testing.assert_array_equal(image_to_rgb(array_to_image(rgba, 'rgba8')), rgb)
    bgra = np.dstack([rgb[:, :, ::-1], np.full((4, 6), 255, np.uint8)])
    np.testing.assert_array_equal(image_to_rgb(array_to_image(bgra, 'bgra8')), rgb)


def _raw(h, w, step, enc, nbytes):
    msg = Image()
    msg.height, msg.width, msg.step, msg.encoding = h, w, step, enc
    msg.data = array.array('B', bytes(range(256)) * (nbytes // 256) + bytes(nbytes % 256))
    return msg


def test_padded_rows_are_honoured():
    img = np.arange(3 * 4 * 3, dtype=np.uint8).reshape(3, 4, 3)
    padded = np.zeros((3, 16), np.uint8)
    padded[:, :12] = img.reshape(3, 12)
    msg = _raw(3, 4, 16, 'rgb8', 48)
    msg.data = array.array('B', padded.tobytes())
    np.testing.assert_array_equal(image_to_array(msg), img)


@pytest.mark.parametrize('msg, message', [
    (_raw(2, 2, 6, '16UC1', 12), 'unsupported image encoding'),
    (_raw(2, 2, 6, 'rgb8', 11), 'buffer holds 11 B'),
    (_raw(0, 2, 6, 'rgb8', 0), 'zero size'),
    (_raw(2, 2, 5, 'rgb8', 12), 'step 5 is shorter'),
])
def test_bad_images_are_clear_errors(msg, message):
    with pytest.raises(ValueError, match=message):
        image_to_array(msg)


def test_array_to_image_refuses_wrong_shapes():
    with pytest.raises(ValueError, match='uint8'):
        array_to_image(np.zeros((2, 2, 3), np.float32))
    with pytest.raises(ValueError, match='H x W x 3'):
        array_to_image(np.zeros((2, 2, 4), np.uint8), 'rgb8')
    with pytest.raises(ValueError, match='zero size'):
        array_to_image(np.zeros((0, 2, 3), np.uint8))


def test_image_reading_is_a_view_not_a_copy():
    msg = array_to_image(np.zeros((120, 160, 3), np.uint8))
    assert not image_to_array(msg).flags.owndata


def test_twist_round_trip_and_nan():
    v, w = twist_to_velocity(velocity_to_twist(0.25, -0.4))
    assert (v, w) == (0.25, pytest.approx(-0.4))
    msg = action_to_twist(MotorPrimitive('rotate_left', 0.0, 0.4))
    assert msg.angular.z == pytest.approx(0.4) and msg.linear.x == 0.0
    bad = Twist()
    bad.angular.z = math.nan
    with pytest.raises(ValueError, match='non-finite'):
        twist_to_velocity(bad)
    with pytest.raises(ValueError, match='non-finite'):
        velocity_to_twist(math.inf, 0.0)


def test_beam_round_trip_follows_the_fixed_distance_convention():
    broken = beam_to_range(True, frame_id='ir', length=0.2)
    assert broken.radiation_type == Range.INFRARED
    assert broken.min_range == broken.max_range == pytest.approx(0.2)
    assert broken.range == -math.inf and range_to_beam(broken) is True
    assert range_to_beam(beam_to_range(False)) is False
    for value in (math.nan, 0.1):
        msg = beam_to_range(False)
        msg.range = value
        with pytest.raises(ValueError, match='must be -inf'):
            range_to_beam(msg)


def _obs():
    comps = (ColourComponent(0, 359.0, 0.9, 0.8, 0.25, 0.75, 0.02, 0.1, 0.2),
             ColourComponent(4, 120.0, 0.6, 0.5, 0.5, 0.1, 0.005, 0.05, 0.05))
    return ColourObservation(stamp=12.5, components=comps)


def test_observation_round_trip():
    from builtin_interfaces.msg import Time
    from std_msgs.msg import Header
    header = Header(stamp=Time(sec=12, nanosec=500000000), frame_id='camera_optical_frame')
    msg = observation_to_cloud(_obs(), header)
    assert (msg.height, msg.width) == (1, 2)
    assert [f.name for f in msg.fields][:3] == ['u', 'v', 'area']
    back = cloud_to_observation(msg)
    assert back.stamp == 12.5 and len(back.components) == 2
    for a, b in zip(back.components, _obs().components):
        assert a.label == b.label
        for name in ('hue', 'saturation', 'value', 'u', 'v', 'area', 'bbox_w', 'bbox_h'):
            assert getattr(a, name) == pytest.approx(getattr(b, name), rel=1e-6)
    empty = cloud_to_observation(observation_to_cloud(ColourObservation(0.0), header))
    assert empty.components == ()


def test_bad_observation_clouds_are_clear_errors():
    from std_msgs.msg import Header
    msg = observation_to_cloud(_obs(), Header())
    short = PointCloud2(header=msg.header, height=1, width=2, fields=msg.fields,
                        point_step=msg.point_step, row_step=msg.row_step,
                        data=msg.data[:-4])
    with pytest.raises(ValueError, match='holds'):
        cloud_to_observation(short)
    missing = PointCloud2(header=msg.header, height=1, width=2, fields=msg.fields[1:],
                          point_step=msg.point_step, data=msg.data)
    with pytest.raises(ValueError, match='lacks field'):
        cloud_to_observation(missing)


@pytest.mark.parametrize('field, value', [('u', 1e38), ('v', -0.5), ('area', 2.0),
                                          ('hue', 400.0), ('saturation', -1.0)])
def test_observation_values_outside_their_range_are_refused(field, value):
    import dataclasses

    from std_msgs.msg import Header
    c = dataclasses.replace(_obs().components[0], **{field: value})
    msg = observation_to_cloud(ColourObservation(1.0, (c,)), Header())
    with pytest.raises(ValueError, match=f"field '{field}' must be in"):
        cloud_to_observation(msg)


def test_a_cloud_whose_size_says_no_points_but_carries_data_is_refused():
    from std_msgs.msg import Header
    msg = observation_to_cloud(_obs(), Header())
    msg.height = 0
    with pytest.raises(ValueError, match='0 points'):
        cloud_to_observation(msg)


def test_a_point_step_shorter_than_the_fields_is_refused():
    from std_msgs.msg import Header
    msg = observation_to_cloud(_obs(), Header())
    msg.point_step = 8
    with pytest.raises(ValueError, match='point_step'):
        cloud_to_observation(msg)


@pytest.mark.parametrize('lo, hi', [(0.2, 0.3), (math.nan, math.nan), (0.0, 0.0),
                                    (math.inf, math.inf)])
def test_a_beam_that_is_not_fixed_distance_is_refused(lo, hi):
    msg = beam_to_range(True)
    msg.min_range, msg.max_range = lo, hi
    with pytest.raises(ValueError, match='fixed-distance'):
        range_to_beam(msg)
