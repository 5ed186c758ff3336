"""sensor_msgs/Image <-> numpy arrays, without per-pixel Python.

Reading uses the buffer protocol (``np.frombuffer`` over the message's ``array('B')``) and
honours ``step`` (row padding). Writing hands the message an ``array('B')`` built from the
array's bytes, which rosidl accepts without iterating. Only 8-bit encodings are supported;
anything else, a zero size, a short buffer or a step shorter than a row is a ValueError.
"""

import array

import numpy as np
from sensor_msgs.msg import Image

CHANNELS = {'rgb8': 3, 'bgr8': 3, 'rgba8': 4, 'bgra8': 4, 'mono8': 1}


def image_to_array(msg: Image) -> np.ndarray:
    """The image as an H x W x C (C = 1 for mono8) uint8 array in the message's encoding.

    The result is a read-only view of the message buffer when rows are unpadded.
    """
    enc = msg.encoding
    if enc not in CHANNELS:
        raise ValueError(f'unsupported image encoding {enc!r}; supported: {sorted(CHANNELS)}')
    c = CHANNELS[enc]
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    if h <= 0 or w <= 0:
        raise ValueError(f'image has zero size ({w}x{h})')
    if step < w * c:
        raise ValueError(f'image step {step} is shorter than a row of {w} px x {c} B')
    data = np.frombuffer(msg.data, dtype=np.uint8)
    if data.size < h * step:
        raise ValueError(f'image buffer holds {data.size} B, {w}x{h} {enc} with step {step} '
                         f'needs {h * step} B')
    rows = data[:h * step].reshape(h, step)
    return rows[:, :w * c].reshape(h, w, c)


def image_to_rgb(msg: Image) -> np.ndarray:
    """The image as H x W x 3 RGB uint8, converting bgr8/rgba8/bgra8/mono8 as needed."""
    img = image_to_array(msg)
    enc = msg.encoding
    if enc == 'rgb8':
        return img
    if enc == 'bgr8':
        return img[:, :, ::-1]
    if enc == 'rgba8':
        return img[:, :, :3]
    if enc == 'bgra8':
        return img[:, :, 2::-1]
    return np.repeat(img, 3, axis=2)


def array_to_image(img: np.ndarray, encoding: str = 'rgb8', stamp=None,
                   frame_id: str = '') -> Image:
    """An Image message holding ``img`` (H x W x C or H x W uint8) with the given encoding."""
    if encoding not in CHANNELS:
        raise ValueError(f'unsupported image encoding {encoding!r}; supported: {sorted(CHANNELS)}')
    img = np.asarray(img)
    if img.dtype != np.uint8:
        raise ValueError(f'image must be uint8, got {img.dtype}')
    if img.ndim == 2:
        img = img[:, :, None]
    c = CHANNELS[encoding]
    if img.ndim != 3 or img.shape[2] != c:
        raise ValueError(f'{encoding} needs an H x W x {c} array, got shape {img.shape}')
    h, w = img.shape[:2]
    if h == 0 or w == 0:
        raise ValueError(f'image has zero size ({w}x{h})')
    msg = Image()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.height, msg.width, msg.encoding = h, w, encoding
    msg.is_bigendian = 0
    msg.step = w * c
    msg.data = array.array('B', np.ascontiguousarray(img).tobytes())
    return msg
