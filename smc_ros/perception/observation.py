"""The plain types that cross from perception to the learner (and through msg_bridge).

Image positions are normalised: ``u`` across (0 = left edge, 1 = right), ``v`` down
(0 = top, 1 = bottom), so the model does not depend on the camera's resolution.
"""

from dataclasses import dataclass
from typing import Optional

import numpy as np


@dataclass(frozen=True)
class ColourComponent:
    """A connected region of one hue class in the image (thesis Ch.4/5 colour features).

    ``label`` is the hue class (0..hue_bins-1; class 0 is centred on red), ``hue`` the mean
    hue in degrees, ``saturation``/``value`` means in [0, 1], ``u``/``v`` the centroid,
    ``area`` the fraction of the image it covers, ``bbox_w``/``bbox_h`` its bounding box as
    fractions of the image width/height.
    """

    label: int
    hue: float
    saturation: float
    value: float
    u: float
    v: float
    area: float
    bbox_w: float
    bbox_h: float


@dataclass(frozen=True)
class ColourObservation:
    """All components of one image, largest first, stamped with the image's time (s)."""

    stamp: float
    components: tuple = ()

    def largest(self, label=None):
        """The largest component (of hue class ``label`` if given), or None."""
        for c in self.components:
            if label is None or c.label == label:
                return c
        return None


# the grid of the near floor's colours (smc_ros/perception/floor_colour.py, smc/floor_colours)
COLOUR_LEVELS = 4                       # steps per channel
COLOUR_CLASSES = COLOUR_LEVELS ** 3     # colour classes: r x 16 + g x 4 + b, each in 0..3
COLOUR_COLUMNS = 20                     # image columns (8 px each at 160 px wide)
# which classes a frame's floor colours are in: 'space/balance', the perception node's
# appearance.floor_colour_classes and floor_colour_balance (floor_colour.py's module doc)
COLOUR_SPACES = ('rgb', 'chroma')
COLOUR_BALANCES = ('none', 'median')
RAW_COLOUR_CLASSES = 'rgb/none'     # the image's own channels, no balance: the message's
                                    # plain 'colour' field, and the perception node's
                                    # default until 2026-12-25 (now chroma/median)


def check_classes(balance, space='rgb') -> None:
    if balance not in COLOUR_BALANCES:
        raise ValueError(f'floor colour balance must be one of {COLOUR_BALANCES}, got '
                         f'{balance!r}')
    if space not in COLOUR_SPACES:
        raise ValueError(f'floor colour classes must be one of {COLOUR_SPACES}, got '
                         f'{space!r}')


def classes_name(space: str = 'rgb', balance: str = 'none') -> str:
    """The name of the floor-colour classes ``space`` after ``balance`` give:
    ``'space/balance'`` (by default RAW_COLOUR_CLASSES)."""
    check_classes(balance, space)
    return f'{space}/{balance}'


def parse_classes(name: str) -> tuple:
    """(space, balance) of a :func:`classes_name`; ValueError for any other string."""
    space, _, balance = str(name).partition('/')
    if not balance:
        raise ValueError(f"floor colour classes are named 'space/balance', got {name!r}")
    check_classes(balance, space)
    return space, balance


@dataclass(frozen=True)
class AppearanceObservation:
    """Appearance features of one image (Ch.6/7): ``words`` (int32 vocabulary words),
    positions ``u``, ``v`` in [0, 1], ``size`` (keypoint diameter / image width), stamp (s);
    ``colours`` the near floor's colours by image column (COLOUR_COLUMNS x COLOUR_CLASSES
    shares, :func:`smc_ros.perception.floor_colour.floor_colours`), None when not given;
    ``colour_classes`` which classes they are in (``'space/balance'``,
    :func:`smc_ros.perception.floor_colour.classes_name`)."""

    stamp: float
    words: np.ndarray
    u: np.ndarray
    v: np.ndarray
    size: np.ndarray
    colours: Optional[np.ndarray] = None
    colour_classes: str = RAW_COLOUR_CLASSES

    def bag(self, vocabulary_size: int) -> np.ndarray:
        """FAB-MAP's binary observation Z: which words are present."""
        z = np.zeros(vocabulary_size, bool)
        z[self.words] = True
        return z


def f32(x: float) -> float:
    """``x`` rounded to float32, the precision of the observation topic's fields: offline
    runs then see exactly the numbers a ROS run sees."""
    return float(np.float32(x))


def stamp_seconds(sec: int, nanosec: int) -> float:
    """A ROS time stamp in seconds, computed one way everywhere (bridge and fast path)."""
    return sec + nanosec * 1e-9


def ros_time(t: float) -> tuple:
    """(sec, nanosec) of a time in seconds, as a stamp carries it."""
    ns = int(round(t * 1e9))
    return ns // 1_000_000_000, ns % 1_000_000_000
