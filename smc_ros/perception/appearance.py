"""Appearance features for the natural scenes (thesis Ch.6/7; docs/algorithms.md section 6).

MSER regions on the grey image (OpenCV defaults, as OpenFABMAP's settings) become keypoints
with a size from their area, placed where the vocabulary's :class:`KeypointConfig` says (at
the region's centroid by default; files made before it existed put them at the centre of the
region's bounding box, and keep doing so); ORB descriptors are computed there (binary,
fast; SURF, which the 2011 code used, is non-free in the OpenCV wheels: a recorded
deviation). Each descriptor is quantised to its nearest vocabulary word by the C matcher
(through the inverted-file index when the vocabulary has one), giving features (word, u, v)
with normalised image positions, and the image's bag of words for FAB-MAP.

A vocabulary file (``.npz``, no pickle) holds ``words``, optionally the index (``coarse``,
``offsets``, ``members``), the Chow-Liu tree (``cl_*``), the training BoWs
(``training_bows``, for the sampled new-place term) and the category co-occurrence counts
(``cooc_*``, :mod:`.cooccurrence`, added by :func:`write_cooccurrence`) and the keypoint
placement it was trained with (``kp_*``, :class:`KeypointConfig`);
:func:`train_vocabulary` makes one from any images (``smc-ros train-vocabulary`` uses
views of the ``natural`` arena that the experiments never use:
``smc_ros.studies.vocabulary``).
"""

from dataclasses import asdict, dataclass
import math

import cv2
import numpy as np

from ..config import spec, validate_fields
from . import bag_of_words as bow
from .fabmap import ChowLiuTree, train_chow_liu
from .floor_colour import BALANCES, COLUMNS, SPACES, classes_name, floor_colours
from .observation import AppearanceObservation


@dataclass(frozen=True)
class AppearanceConfig:
    max_features: int = spec(300, 'most MSER regions described per image', 1, 5000)
    mser_delta: int = spec(3, 'MSER delta (OpenCV default 5; 3 finds more in small images)',
                           1, 255)
    mser_min_area: int = spec(10, 'MSER minimum region area (px)', 1, 10 ** 6)
    mser_max_area: int = spec(14400, 'MSER maximum region area (px)', 2, 10 ** 7)
    nprobe: int = spec(4, 'inverted-file lists searched per descriptor', 1, 64)
    floor_colour_balance: str = spec('median', "smc/floor_colours' colour classes: after "
                                     'each channel is scaled so its median is mid-grey '
                                     "(median, which takes out a camera's white balance), "
                                     'or of the image as it comes (none); '
                                     'perception/floor_colour.py', choices=BALANCES)
    floor_colour_classes: str = spec('chroma', "smc/floor_colours' colour classes: 8 x 8 "
                                     "bins of the pixel's chromaticity, which exposure "
                                     'cannot move (chroma, meant with the median balance), '
                                     'or 4 steps of each channel (rgb); a model file keeps '
                                     'the classes it learned in; '
                                     'perception/floor_colour.py', choices=SPACES)

    def __post_init__(self):
        validate_fields(self)


KEYPOINTS = ('centroid', 'box_centre')
BORDERS = ('pad', 'drop')
ORB_PATCH = 31          # ORB's own patch size and edge threshold (OpenCV's defaults)


@dataclass(frozen=True)
class KeypointConfig:
    """Where a region's keypoint goes, and which regions are too big to be features.

    A property of the vocabulary, not of the perception node: words trained on descriptors
    at one placement quantise descriptors at another poorly, so the file records the
    placement it was trained with and :class:`AppearancePerception` uses it.

    ``box_centre`` was the only placement before this class existed; it puts the keypoint of
    every region whose bounding box spans the image (the floor, a wall) at the image centre
    whatever is in view, a feature that never moves (docs/studies.md, "Keypoints at the image
    centre"). ``centroid`` puts it at the mean of the region's pixels. ``max_span`` drops
    regions whose box covers more than that fraction of the image's width or height
    (1.0 keeps all).

    ``border`` says what becomes of a keypoint nearer the image edge than ORB's patch
    reaches (its ``edgeThreshold``, 31 px). ORB drops it (``drop``, the default, and what
    every file made before this field did): at the camera's 160x120 that leaves features
    only in the middle 61% of the width and 48% of the height, a field of view of +-20
    degrees for words against the camera's +-30, so a marker 25-30 degrees off the axis
    has none in 84% of views. ``pad`` describes it on the image extended by mirroring
    (OpenCV's BORDER_REFLECT_101, which ORB uses for its own pyramid), so the whole image
    gives features; a keypoint further in gets the same descriptor bit for bit. It is not
    the default: reading B reached the goal less often with it (twice the features a
    frame, most of them the walls', and the marker's words less its own; docs/studies.md,
    "what reading B learns from the close start, and the image border")."""

    keypoint: str = spec('centroid', "where a region's keypoint goes", choices=KEYPOINTS)
    max_span: float = spec(1.0, 'drop regions whose bounding box spans more than this '
                           'fraction of the image width or height (1.0 keeps all)', 0.05, 1.0)
    border: str = spec('drop', "keypoints within ORB's patch of the image edge: dropped "
                       '(drop) or described on the image mirrored out (pad)', choices=BORDERS)
    patch: int = spec(ORB_PATCH, "ORB's patch, the square (px) a descriptor compares pixels "
                      'in, and so how near the image edge a keypoint can be described', 7, 63)

    def __post_init__(self):
        validate_fields(self)

    def arrays(self) -> dict:
        return {'kp_keypoint': np.array(self.keypoint), 'kp_max_span': np.array(self.max_span),
                'kp_border': np.array(self.border), 'kp_patch': np.array(self.patch)}

    @classmethod
    def from_arrays(cls, data, path='vocabulary') -> 'KeypointConfig':
        """The placement a vocabulary file records; :data:`LEGACY_KEYPOINTS` for a file made
        before files recorded it (all of those used it); ``drop`` for one made before the
        border was recorded, and ORB's own 31 px patch for one made before the patch was."""
        if 'kp_keypoint' not in data:
            return LEGACY_KEYPOINTS
        try:
            border = str(data['kp_border']) if 'kp_border' in data else 'drop'
            patch = int(data['kp_patch']) if 'kp_patch' in data else ORB_PATCH
            return cls(str(data['kp_keypoint']), float(data['kp_max_span']), border, patch)
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f'{path}: bad keypoint record: {exc}') from None


LEGACY_KEYPOINTS = KeypointConfig('box_centre', 1.0, 'drop', ORB_PATCH)


class AppearanceExtractor:
    def __init__(self, config: AppearanceConfig = AppearanceConfig(),
                 keypoints: KeypointConfig = KeypointConfig()):
        self.cfg = config
        self.keypoints = keypoints
        self._mser = cv2.MSER_create(delta=config.mser_delta, min_area=config.mser_min_area,
                                     max_area=config.mser_max_area)
        self._orb = cv2.ORB_create(nfeatures=config.max_features, edgeThreshold=keypoints.patch,
                                   patchSize=keypoints.patch)

    def describe(self, rgb: np.ndarray):
        """(keypoints, descriptors uint8 K x 32) at MSER regions of an RGB image."""
        if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
            raise ValueError(f'expected an H x W x 3 uint8 RGB image, got {rgb.dtype} '
                             f'{rgb.shape}')
        grey = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2GRAY)
        regions, boxes = self._mser.detectRegions(grey)
        height, width = grey.shape
        max_w, max_h = self.keypoints.max_span * width, self.keypoints.max_span * height
        kept = [i for i, (_, _, w, h) in enumerate(boxes) if w <= max_w and h <= max_h]
        if self.keypoints.keypoint == 'centroid':
            centres = _centroids([regions[i] for i in kept])
        else:
            centres = [(x + w / 2.0, y + h / 2.0) for x, y, w, h in (boxes[i] for i in kept)]
        kps = []
        for i, (cx, cy) in zip(kept, centres):
            _, _, w, h = boxes[i]
            size = max(8.0, 2.0 * math.sqrt(w * h / math.pi))
            kps.append(cv2.KeyPoint(float(cx), float(cy), size))
        kps.sort(key=lambda k: -k.size)
        kps = kps[:self.cfg.max_features]
        if not kps:
            return [], np.zeros((0, 32), np.uint8)
        if self.keypoints.border == 'pad':
            return self._describe_padded(grey, kps)
        kps, desc = self._orb.compute(grey, kps)
        if desc is None:
            return [], np.zeros((0, 32), np.uint8)
        return kps, desc

    def _describe_padded(self, grey, kps):
        """ORB descriptors at ``kps`` on ``grey`` mirrored out by ORB's edge threshold, so
        that none is dropped for being near the edge (:class:`KeypointConfig` ``border``);
        the keypoints come back in the unpadded image's coordinates."""
        e = self._orb.getEdgeThreshold()
        e += e % 2         # even: ORB rounds a half-pixel keypoint to even, so 31 would move it
        padded = cv2.copyMakeBorder(grey, e, e, e, e, cv2.BORDER_REFLECT_101)
        shifted = [cv2.KeyPoint(k.pt[0] + e, k.pt[1] + e, k.size) for k in kps]
        shifted, desc = self._orb.compute(padded, shifted)
        if desc is None:
            return [], np.zeros((0, 32), np.uint8)
        return [cv2.KeyPoint(k.pt[0] - e, k.pt[1] - e, k.size, k.angle, k.response,
                             k.octave, k.class_id) for k in shifted], desc


def _centroids(regions) -> np.ndarray:
    """The mean (x, y) of each region's pixels, in one pass over all of them (a numpy call
    per region cost 2.6 ms a 320x240 frame, half of MSER's own time; this 0.5 ms)."""
    if not regions:
        return np.zeros((0, 2))
    counts = np.fromiter((len(r) for r in regions), np.int64, len(regions))
    starts = np.concatenate(([0], np.cumsum(counts)[:-1]))
    sums = np.add.reduceat(np.concatenate(regions), starts, axis=0, dtype=np.int64)
    return sums / counts[:, None]


@dataclass
class VocabularyFile:
    """What a learner needs of a vocabulary file: its ``words``, the Chow-Liu ``tree``
    (None if the file has none), the training BoWs (None if absent) and the category
    co-occurrence counts (None if absent); no detector."""

    words: np.ndarray
    tree: object
    training_bows: object
    cooccurrence: object = None
    keypoints: KeypointConfig = LEGACY_KEYPOINTS

    @classmethod
    def load(cls, path) -> 'VocabularyFile':
        data = bow.load_vocabulary(path)
        return cls(data['words'], ChowLiuTree.from_arrays(data) if 'cl_parent' in data
                   else None, data.get('training_bows'), load_cooccurrence(path, data),
                   KeypointConfig.from_arrays(data, path))


def load_cooccurrence(path, data):
    """The file's :class:`~smc_ros.perception.cooccurrence.Cooccurrence`, None if it has
    none; a clear error if its counts do not fit its words."""
    from .cooccurrence import Cooccurrence
    if 'cooc_totals' not in data:
        return None
    try:
        cooc = Cooccurrence.from_arrays(data)
    except (KeyError, ValueError) as exc:
        raise ValueError(f'{path}: {exc}') from None
    _check_fits(path, cooc, data['words'])
    return cooc


def _check_fits(path, cooccurrence, words):
    if cooccurrence.vocabulary_size != len(words):
        raise ValueError(f'{path}: co-occurrence counts for {cooccurrence.vocabulary_size} '
                         f'words, the vocabulary has {len(words)}')


class AppearancePerception:
    """Image -> AppearanceObservation, with a vocabulary loaded from a file (whose keypoint
    placement, :class:`KeypointConfig`, the extractor takes)."""

    def __init__(self, vocabulary_path: str, config: AppearanceConfig = AppearanceConfig()):
        data = bow.load_vocabulary(vocabulary_path)
        self.words = data['words']
        if self.words.dtype != np.uint8 or self.words.ndim != 2:
            raise ValueError(f'{vocabulary_path}: words must be binary (uint8 V x B)')
        self.index = None
        if {'coarse', 'offsets', 'members'} <= set(data):
            self.index = bow.HammingIndex(self.words, data['coarse'], data['offsets'],
                                          data['members'], config.nprobe)
        self.tree = ChowLiuTree.from_arrays(data) if 'cl_parent' in data else None
        self.training_bows = data.get('training_bows')
        self.cooccurrence = load_cooccurrence(vocabulary_path, data)
        self.keypoints = KeypointConfig.from_arrays(data, vocabulary_path)
        self.extractor = AppearanceExtractor(config, self.keypoints)
        self.colour_balance = config.floor_colour_balance
        self.colour_space = config.floor_colour_classes
        self.colour_classes = classes_name(self.colour_space, self.colour_balance)

    @property
    def vocabulary_size(self) -> int:
        return len(self.words)

    def observe(self, rgb, stamp=0.0) -> AppearanceObservation:
        h, w = rgb.shape[:2]
        kps, desc = self.extractor.describe(rgb)
        if len(desc):
            idx = (self.index.nearest(desc) if self.index is not None
                   else bow.hamming_nearest(desc, self.words))[0]
        else:
            idx = np.zeros(0, np.int32)
        u = np.array([k.pt[0] / w for k in kps], np.float32)
        v = np.array([k.pt[1] / h for k in kps], np.float32)
        size = np.array([k.size / w for k in kps], np.float32)
        colours = floor_colours(rgb, balance=self.colour_balance, space=self.colour_space) \
            if w >= COLUMNS else None                            # too narrow to split
        return AppearanceObservation(stamp, idx.astype(np.int32), u, v, size, colours,
                                     self.colour_classes)


def train_vocabulary(out_path, images, n_words=1000, config=AppearanceConfig(),
                     progress=None, keypoints=KeypointConfig()):
    """Describe ``images`` (an iterable of RGB arrays), cluster (k-majority), index, build
    BoWs and the Chow-Liu tree; write everything to ``out_path``. Returns a summary dict.

    Where the images come from is the caller's business (the core renders nothing):
    ``smc_ros.studies.vocabulary`` feeds it views of the simulated natural arena."""
    ex = AppearanceExtractor(config, keypoints)
    descs, per_image = [], []
    for img in images:
        _, d = ex.describe(img)
        descs.append(d)
        per_image.append(len(d))
        if progress:
            progress(1)
    if not descs:
        raise ValueError('no training images given')
    all_desc = np.concatenate(descs)
    if len(all_desc) < n_words:
        raise ValueError(f'only {len(all_desc)} descriptors from {len(descs)} images: fewer '
                         f'than the {n_words} words asked for')
    words = bow.k_majority(all_desc, n_words, iterations=6)
    index = bow.HammingIndex.build(words, nprobe=config.nprobe)
    bows = np.zeros((len(descs), n_words), bool)
    for i, d in enumerate(descs):
        if len(d):
            bows[i, index.nearest(d)[0]] = True
    tree = train_chow_liu(bows)
    bow.save_vocabulary(out_path, words, coarse=index.coarse, offsets=index.offsets,
                        members=index.members, training_bows=bows, **tree.arrays(),
                        **keypoints.arrays())
    return {'images': len(descs), 'descriptors': int(len(all_desc)), 'words': n_words,
            'mean_words_per_image': float(bows.sum(1).mean()), **asdict(keypoints)}


def write_cooccurrence(path, cooccurrence) -> None:
    """Put ``cooccurrence``'s counts into the vocabulary file at ``path`` (replacing any it
    had), atomically: the file is whole before and after."""
    import os
    import tempfile
    data = bow.load_vocabulary(path)
    _check_fits(path, cooccurrence, data['words'])
    data = {k: v for k, v in data.items() if not k.startswith('cooc_')}
    data.update(cooccurrence.arrays())
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(dir=folder, suffix='.npz')
    try:
        with os.fdopen(fd, 'wb') as f:
            np.savez(f, **data)
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise
