"""Colour observations <-> sensor_msgs/PointCloud2 on ``smc/observation``.

There is no standard detection message among the common interfaces (vision_msgs has no pip
wheel), so the observation is a PointCloud2 whose "points" are the image's colour
components, one per point, with self-describing named fields (all little-endian):

=========== ======= ==============================================================
field       type    meaning
=========== ======= ==============================================================
u           float32 centroid across the image, 0 = left edge, 1 = right edge
v           float32 centroid down the image, 0 = top, 1 = bottom
area        float32 fraction of the image the component covers
hue         float32 mean hue, degrees [0, 360)
saturation  float32 mean saturation [0, 1]
value       float32 mean brightness [0, 1]
bbox_w      float32 bounding-box width, fraction of the image width
bbox_h      float32 bounding-box height, fraction of the image height
label       uint32  hue class (0 .. hue_bins-1, class 0 centred on red)
=========== ======= ==============================================================

``header`` is the source image's header (its stamp and optical frame); ``height`` is 1 and
``width`` the number of components (0 when nothing coloured is in view), largest first.

Appearance features go the same way on ``smc/words``: one point per feature with fields
``u``, ``v`` (normalised position), ``size`` (keypoint diameter / image width), all
float32, and ``word`` (uint32, the vocabulary word).

Beside them, on ``smc/floor_colours`` with the words' header, the near floor's colours
(:mod:`smc_ros.perception.floor_colour`): one point per non-empty cell, with ``column``
(uint32, 0 the left of ``COLUMNS``), the colour class (uint32) and ``share`` (float32, the
share of the near floor's pixels in that cell; a frame's shares sum to 1). The colour
field's name says which classes it holds: ``colour`` for the default ``rgb/none`` (r x 16
+ g x 4 + b, each channel in four steps), ``colour_SPACE_BALANCE`` for the others (e.g.
``colour_chroma_median``; :func:`smc_ros.perception.floor_colour.classes_name`), so a
reader never takes one space's classes for another's.
"""

import array

import numpy as np
from sensor_msgs.msg import PointCloud2, PointField

from smc_ros.perception.observation import COLOUR_CLASSES as CLASSES
from smc_ros.perception.observation import COLOUR_COLUMNS as COLUMNS
from smc_ros.perception.observation import (
    RAW_COLOUR_CLASSES,
    AppearanceObservation,
    ColourComponent,
    ColourObservation,
    classes_name,
    parse_classes,
    stamp_seconds,
)

FIELDS = (('u', np.float32), ('v', np.float32), ('area', np.float32), ('hue', np.float32),
          ('saturation', np.float32), ('value', np.float32), ('bbox_w', np.float32),
          ('bbox_h', np.float32), ('label', np.uint32))
WORD_FIELDS = (('u', np.float32), ('v', np.float32), ('size', np.float32),
               ('word', np.uint32))
_ROS_TYPE = {np.dtype(np.float32): PointField.FLOAT32, np.dtype(np.uint32): PointField.UINT32}
_NP_TYPE = {PointField.FLOAT32: '<f4', PointField.UINT32: '<u4', PointField.FLOAT64: '<f8',
            PointField.INT32: '<i4', PointField.UINT8: 'u1', PointField.INT8: 'i1',
            PointField.UINT16: '<u2', PointField.INT16: '<i2'}


# what each field can hold (inclusive bounds): a value outside is a broken publisher
BOUNDS = {'u': (0.0, 1.0), 'v': (0.0, 1.0), 'area': (0.0, 1.0), 'hue': (0.0, 360.0),
          'saturation': (0.0, 1.0), 'value': (0.0, 1.0), 'bbox_w': (0.0, 1.0),
          'bbox_h': (0.0, 1.0), 'size': (0.0, 100.0), 'share': (0.0, 1.0)}


def _dtype(spec):
    return np.dtype([(n, np.dtype(t).newbyteorder('<')) for n, t in spec])


DTYPE = _dtype(FIELDS)


def records_to_cloud(rec: np.ndarray, header) -> PointCloud2:
    """A PointCloud2 with one point per record of the structured array ``rec``."""
    msg = PointCloud2()
    msg.header = header
    msg.height, msg.width = 1, len(rec)
    msg.fields = [PointField(name=n, offset=rec.dtype.fields[n][1],
                             datatype=_ROS_TYPE[rec.dtype.fields[n][0].newbyteorder('=')],
                             count=1) for n in rec.dtype.names]
    msg.is_bigendian = False
    msg.point_step = rec.dtype.itemsize
    msg.row_step = rec.dtype.itemsize * len(rec)
    msg.is_dense = True
    msg.data = array.array('B', rec.tobytes())
    return msg


def cloud_to_records(msg: PointCloud2, spec) -> np.ndarray:
    """The named fields of ``spec`` from a cloud, as a structured array; ValueError when a
    field is missing, of an unsupported type, or the buffer is short."""
    if msg.is_bigendian:
        raise ValueError('big-endian clouds are not supported')
    by_name = {f.name: f for f in msg.fields}
    missing = [n for n, _ in spec if n not in by_name]
    if missing:
        raise ValueError(f'cloud lacks field(s) {missing}')
    for n, _ in spec:
        if by_name[n].datatype not in _NP_TYPE or by_name[n].count != 1:
            raise ValueError(f'cloud field {n!r} has unsupported datatype/count')
    n_points = int(msg.width) * int(msg.height)
    if n_points == 0 and len(msg.data):
        raise ValueError(f'cloud of {msg.width} x {msg.height} points carries '
                         f'{len(msg.data)} B')
    step = int(msg.point_step)
    end = max((by_name[n].offset + np.dtype(_NP_TYPE[by_name[n].datatype]).itemsize
               for n, _ in spec), default=0)
    if n_points and step < end:
        raise ValueError(f'cloud point_step {step} B is shorter than its fields ({end} B)')
    data = np.frombuffer(msg.data, dtype=np.uint8)
    if n_points and data.size < n_points * step:
        raise ValueError(f'cloud holds {data.size} B, {n_points} points of {step} B need '
                         f'{n_points * step} B')
    dtype = np.dtype({'names': [n for n, _ in spec],
                      'formats': [_NP_TYPE[by_name[n].datatype] for n, _ in spec],
                      'offsets': [by_name[n].offset for n, _ in spec], 'itemsize': step})
    if not n_points:
        return np.zeros(0, dtype)
    rec = np.frombuffer(data[:n_points * step].tobytes(), dtype=dtype)
    for n, _ in spec:
        if rec[n].dtype.kind == 'f' and not np.isfinite(rec[n]).all():
            raise ValueError(f'cloud field {n!r} has non-finite values')
        if n in BOUNDS:
            lo, hi = BOUNDS[n]
            bad = (rec[n] < lo) | (rec[n] > hi)
            if bad.any():
                raise ValueError(f'cloud field {n!r} must be in [{lo}, {hi}], got '
                                 f'{float(rec[n][bad][0])!r}')
    return rec


def observation_to_cloud(obs: ColourObservation, header) -> PointCloud2:
    rec = np.zeros(len(obs.components), dtype=DTYPE)
    for i, c in enumerate(obs.components):
        rec[i] = tuple(getattr(c, n) for n, _ in FIELDS)
    return records_to_cloud(rec, header)


def cloud_to_observation(msg: PointCloud2) -> ColourObservation:
    """Parse a cloud written by :func:`observation_to_cloud` (or any with the same fields)."""
    rec = cloud_to_records(msg, FIELDS)
    comps = []
    for r in rec:
        values = {n: float(r[n]) for n, _ in FIELDS}
        values['label'] = int(values['label'])
        comps.append(ColourComponent(**values))
    stamp = stamp_seconds(msg.header.stamp.sec, msg.header.stamp.nanosec)
    return ColourObservation(stamp=stamp, components=tuple(comps))


def appearance_to_cloud(obs: AppearanceObservation, header) -> PointCloud2:
    """Appearance features on ``smc/words``: fields u, v, size (float32), word (uint32)."""
    rec = np.zeros(len(obs.words), dtype=_dtype(WORD_FIELDS))
    rec['u'], rec['v'], rec['size'], rec['word'] = obs.u, obs.v, obs.size, obs.words
    return records_to_cloud(rec, header)


def cloud_to_appearance(msg: PointCloud2) -> AppearanceObservation:
    rec = cloud_to_records(msg, WORD_FIELDS)
    stamp = stamp_seconds(msg.header.stamp.sec, msg.header.stamp.nanosec)
    return AppearanceObservation(stamp, rec['word'].astype(np.int32), rec['u'].astype(np.float32),
                                 rec['v'].astype(np.float32), rec['size'].astype(np.float32))


def colour_field(classes: str = RAW_COLOUR_CLASSES) -> str:
    """The name of the colour field for floor colours in ``classes`` (module doc)."""
    space, balance = parse_classes(classes)
    return 'colour' if classes == RAW_COLOUR_CLASSES else f'colour_{space}_{balance}'


def _field_classes(msg: PointCloud2) -> tuple:
    """(field name, classes) of a floor-colours cloud's one colour field."""
    names = [f.name for f in msg.fields if f.name == 'colour' or f.name.startswith('colour_')]
    if len(names) != 1:
        raise ValueError(f'floor colours need one colour field (colour or '
                         f'colour_SPACE_BALANCE), got {names}')
    if names[0] == 'colour':
        return 'colour', RAW_COLOUR_CLASSES
    space, _, balance = names[0][len('colour_'):].partition('_')
    try:
        return names[0], classes_name(space, balance)
    except ValueError as exc:
        raise ValueError(f'floor colour field {names[0]!r}: {exc}') from None


def colours_to_cloud(colours, header, classes: str = RAW_COLOUR_CLASSES) -> PointCloud2:
    """The floor colours (``COLUMNS`` x ``CLASSES`` shares, in ``classes``) on
    ``smc/floor_colours``: one point per non-empty cell."""
    colours = np.asarray(colours)
    if colours.shape != (COLUMNS, CLASSES):
        raise ValueError(f'floor colours must be {COLUMNS} x {CLASSES}, got {colours.shape}')
    field = colour_field(classes)
    col, cls = np.nonzero(colours)
    rec = np.zeros(len(col), dtype=_dtype(_colour_fields(field)))
    rec['column'], rec[field], rec['share'] = col, cls, colours[col, cls]
    return records_to_cloud(rec, header)


def _colour_fields(field: str) -> tuple:
    return (('column', np.uint32), (field, np.uint32), ('share', np.float32))


def cloud_to_colours(msg: PointCloud2) -> tuple:
    """(stamp, ``COLUMNS`` x ``CLASSES`` float32 shares, classes) of a cloud written by
    :func:`colours_to_cloud`; a cell outside the grid or named twice is refused, and so is
    a colour field that names no classes."""
    field, classes = _field_classes(msg)
    rec = cloud_to_records(msg, _colour_fields(field))
    col, cls = rec['column'].astype(np.int64), rec[field].astype(np.int64)
    if len(rec) and (col.max() >= COLUMNS or cls.max() >= CLASSES):
        raise ValueError(f'floor colour cell outside the {COLUMNS} x {CLASSES} grid')
    cells = col * CLASSES + cls
    if len(np.unique(cells)) != len(cells):
        raise ValueError('floor colour cell given twice')
    out = np.zeros(COLUMNS * CLASSES, np.float32)
    out[cells] = rec['share']
    stamp = stamp_seconds(msg.header.stamp.sec, msg.header.stamp.nanosec)
    return stamp, out.reshape(COLUMNS, CLASSES), classes
