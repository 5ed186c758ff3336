"""The near floor's colours, column by column: what the beam-taught colour localiser reads.

The words of the natural arena say little about *where* the goal object is: its ORB words
are the scenery's as much as its own (docs/studies.md, "Ch.7: where the goal evidence
lies"). Its colours are its own. :func:`floor_colours` summarises the image below the
row ``FLOOR_ROW`` as ``COLUMNS`` equal image columns x ``CLASSES`` colour classes (each
channel cut into ``LEVELS`` equal steps), each cell the share of that region's pixels
in that column and class, so a frame's cells sum to 1 whatever the image size. Nothing in
it names an object: which classes mark the goal is learned from the beam
(:class:`smc_ros.models.goal_evidence.ColourLocaliser`).

**Balance** (``balance``, the perception node's ``appearance.floor_colour_balance``). A
camera left on auto exposure and auto white balance scales each colour channel by a gain
of its own that changes with the light and with what is in view, which moves a thing's
pixels between classes from one run to the next. With ``median`` each channel is first
scaled so that its median over the whole image is 128: a gain per channel then cancels
exactly (apart from pixels it drives to 255), which is grey-world colour constancy with the
median for the mean. The median rather than the mean because a goal filling much of the
view pulls the mean toward its own colour and so moves its own classes (docs/studies.md,
"Ch.7: the colour localiser under a camera left on auto", measured on rendered frames).
``none`` takes the image as it comes. Online, under the simulator's camera on auto,
``median`` alone gave back what the states tell of the marker's bearing but not the goal;
``median`` with ``chroma`` classes (below) gave back the goal (docs/studies.md, same
section; docs/robot.md).

**The perception node's defaults** are ``chroma`` after ``median`` (since 2026-12-25;
before, ``rgb`` and ``none``). With the camera fixed the two did as well as each other
over thirty seeds (chroma minus rgb +2.2 s [-6.6, +10.9] in the late runs' mean time);
under a camera on auto only chroma beat random (docs/studies.md, "Which classes should be
the default"). The functions below keep ``rgb`` and ``none`` as their own defaults: the
image's own channels, with nothing done to them.

**Classes** (``space``, the perception node's ``appearance.floor_colour_classes``). ``rgb``:
each channel cut into ``LEVELS`` steps, class ``r * 16 + g * 4 + b``.
``chroma``: the pixel's chromaticity, ``CHROMA_BINS`` x ``CHROMA_BINS`` equal bins of
(R, G) / (R + G + B), class ``r * 8 + g``, which a change of exposure cannot move (it
scales the three channels alike); a pixel whose brightest channel is below
``CHROMA_DARK`` has no chromaticity to speak of and is class ``DARK_CLASS`` (63, a bin
no chromaticity can reach, as r + g <= 1). Chromaticity does move with the white balance,
so it is meant with ``median`` (docs/studies.md, "Ch.7: the colour localiser under a
camera left on auto", where both were scored on rendered frames and then online). Both
spaces have ``CLASSES`` classes, so the message is the same.

The perception node publishes it on ``smc/floor_colours`` beside ``smc/words``, with the
same stamp (docs/topics.md); the fast path carries it on the observation. Which classes a
frame is in travels with it (:func:`classes_name`: ``'space/balance'``; on the message,
in the name of its colour field), so a learner whose model file learned its goal's
colours in other classes refuses the frame's colours rather than reading them as its own
(:meth:`smc_ros.models.goal_evidence.ColourLocaliser.admit`).
"""

import numpy as np

from .observation import COLOUR_BALANCES as BALANCES  # noqa: F401  (the node's choices)
from .observation import COLOUR_CLASSES as CLASSES
from .observation import COLOUR_COLUMNS as COLUMNS
from .observation import COLOUR_LEVELS as LEVELS
from .observation import COLOUR_SPACES as SPACES  # noqa: F401
from .observation import check_classes as _check
from .observation import classes_name, parse_classes  # noqa: F401

FLOOR_ROW = 0.5                # rows below this (0 top, 1 bottom): learner.evidence_lower's
BALANCE_GREY = 128.0           # balance median: each channel's median is brought here
CHROMA_BINS = 8                # chroma: bins of r = R / (R + G + B) and of g likewise
CHROMA_DARK = 24               # chroma: a pixel whose brightest channel is below this ...
DARK_CLASS = CHROMA_BINS * CHROMA_BINS - 1      # ... is this class (r and g both >= 7/8)
assert CHROMA_BINS * CHROMA_BINS == CLASSES


def _median_luts(rgb) -> np.ndarray:
    """3 x 256 uint8: each channel's balanced value of every level (module doc). The median
    is the lowest level at which the channel's count reaches half its pixels, read off
    its histogram (a uint8 channel has 256 levels, so no sort is needed)."""
    flat = rgb.reshape(-1, 3)
    levels = np.arange(256, dtype=np.float32)
    luts = np.empty((3, 256), np.uint8)
    for c in range(3):
        counts = np.bincount(flat[:, c], minlength=256)
        med = int(np.searchsorted(np.cumsum(counts), (len(flat) + 1) // 2))
        gain = BALANCE_GREY / max(med, 1)
        luts[c] = np.clip(levels * gain + 0.5, 0.0, 255.0).astype(np.uint8)
    return luts


def balanced(rgb, balance: str = 'none') -> np.ndarray:
    """The image with ``balance`` applied (module doc): ``none`` returns it as it is;
    ``median`` scales each channel so its median over the image is BALANCE_GREY (a channel
    whose median is 0 is scaled as if it were 1), rounded and clipped to uint8."""
    _check(balance)
    rgb = _image(rgb)
    if balance == 'none':
        return rgb
    return _through(rgb, _median_luts(rgb))


def _through(rgb, luts) -> np.ndarray:
    """``rgb`` with each channel c mapped through ``luts[c]``."""
    return np.stack([luts[c][rgb[..., c]] for c in range(3)], axis=-1)


def _image(rgb) -> np.ndarray:
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f'colour classes need an H x W x 3 uint8 image, got shape '
                         f'{rgb.shape} dtype {rgb.dtype}')
    return rgb


def colour_classes(rgb, balance: str = 'none', space: str = 'rgb') -> np.ndarray:
    """Each pixel's colour class (0 .. CLASSES-1) of an RGB uint8 image (H x W x 3), after
    ``balance``, in ``space`` (module doc): the classes of :func:`balanced`'s image."""
    _check(balance, space)
    rgb = _image(rgb)
    return _classes(rgb, _median_luts(rgb) if balance == 'median' else None, space)


def _classes(rgb, luts, space) -> np.ndarray:
    """The classes of ``rgb`` (checked), each channel first through ``luts`` (None: as
    it is)."""
    if space == 'chroma':
        x = (rgb if luts is None else _through(rgb, luts)).astype(np.int32)
        total = np.maximum(x.sum(axis=2), 1)
        r = np.minimum(x[..., 0] * CHROMA_BINS // total, CHROMA_BINS - 1)
        g = np.minimum(x[..., 1] * CHROMA_BINS // total, CHROMA_BINS - 1)
        cls = r * CHROMA_BINS + g
        cls[x.max(axis=2) < CHROMA_DARK] = DARK_CLASS
        return cls
    if luts is None:
        q = rgb >> 6                              # 0..3 per channel (256 / LEVELS = 64)
        return q[..., 0].astype(np.int32) * (LEVELS * LEVELS) + q[..., 1] * LEVELS + q[..., 2]
    step = (luts >> 6).astype(np.int32) * np.array([[LEVELS * LEVELS], [LEVELS], [1]], np.int32)
    return step[0][rgb[..., 0]] + step[1][rgb[..., 1]] + step[2][rgb[..., 2]]


def floor_colours(rgb, lower: float = FLOOR_ROW, columns: int = COLUMNS,
                  balance: str = 'none', space: str = 'rgb') -> np.ndarray:
    """``columns`` x CLASSES float32: the share of the pixels below row ``lower`` that lie
    in each image column (0 the left) and colour class, after ``balance`` (over the whole
    image), in ``space`` (module doc). Sums to 1."""
    if not 0.0 <= lower < 1.0:
        raise ValueError(f'floor row must be in [0, 1), got {lower}')
    _check(balance, space)
    rgb = _image(rgb)
    h, w = rgb.shape[:2]
    if not 1 <= columns <= w:
        raise ValueError(f'floor colours need 1 to {w} columns, got {columns}')
    luts = _median_luts(rgb) if balance == 'median' else None
    low = _classes(rgb[min(int(lower * h), h - 1):], luts, space)
    col = (np.arange(w) * columns) // w                       # each pixel column's column
    cells = col[None, :] * CLASSES + low
    counts = np.bincount(cells.ravel(), minlength=columns * CLASSES)
    return (counts / cells.size).astype(np.float32).reshape(columns, CLASSES)
