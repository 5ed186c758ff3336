"""The three arenas of the thesis's experiments, built into a pybullet client.

* ``single_object`` (Ch.4): a walled square arena, grey walls and floor, one red marker
  (a light cylinder the robot can push).
* ``multi_object`` (Ch.5): the same marker, each wall a distinct colour and a coloured floor,
  so several stimuli are in view at once.
* ``multi_object_cyan`` (Ch.5's bootstrapping): ``multi_object`` with the marker painted
  cyan, a hue no wall or floor has, so the learner meets a new component.
* ``natural`` (Ch.6/7): procedurally textured walls and several textured objects, so feature
  detectors (MSER, ORB) find structure; the textures are fixed (seeded by the arena, not by
  ``reset``), so the scene looks the same in every run. Only the marker breaks the beam.
* ``natural_checker`` (Ch.6/7): ``natural`` with the marker in a black-and-white checker
  pattern no other body has. In ``natural`` every textured body is drawn by the same
  generator, so the marker's ORB words are shared with the scenery (docs/studies.md: at most
  5 of its words mostly its own); here the goal object has an appearance of its own, as a
  real object among others does.

An arena is described by an :class:`ArenaLayout` (plain data, used for placement and plots)
and built by :func:`build`.
"""

from dataclasses import dataclass, field
import os

import numpy as np

ARENAS = ('single_object', 'multi_object', 'multi_object_cyan', 'natural', 'natural_checker')

WALL_HEIGHT = 0.5
WALL_THICKNESS = 0.05


@dataclass(frozen=True)
class ObjectSpec:
    """A movable object: a cylinder (``size`` = (radius, height)) or a box (half extents)."""

    name: str
    shape: str                     # 'cylinder' or 'box'
    size: tuple
    mass: float
    rgba: tuple
    texture: bool = False
    movable: bool = True
    pattern: str = 'shapes'        # the texture: 'shapes' (make_texture) or 'checker'


@dataclass(frozen=True)
class ArenaLayout:
    name: str
    half_size: float                          # walls at +-half_size in x and y (metres)
    wall_rgba: tuple                          # one colour per wall: +x, -x, +y, -y
    floor_rgba: tuple
    objects: tuple = field(default_factory=tuple)
    textured_walls: bool = False
    # names of the bodies the gripper's IR beam responds to; empty = any body across it
    beam_objects: tuple = ()


MARKER = ObjectSpec('marker', 'cylinder', (0.06, 0.25), 0.3, (0.9, 0.08, 0.08, 1.0))
GREY = (0.62, 0.62, 0.6, 1.0)


def layout(name: str, arena_size: float) -> ArenaLayout:
    """The arena called ``name`` with walls ``arena_size`` metres apart."""
    half = arena_size / 2.0
    if name == 'single_object':
        return ArenaLayout(name, half, (GREY,) * 4, (0.45, 0.45, 0.45, 1.0), (MARKER,))
    if name in ('multi_object', 'multi_object_cyan'):
        walls = ((0.1, 0.3, 0.9, 1.0), (0.1, 0.75, 0.2, 1.0),
                 (0.95, 0.85, 0.1, 1.0), (0.7, 0.2, 0.8, 1.0))
        marker = MARKER if name == 'multi_object' else \
            ObjectSpec('marker', 'cylinder', (0.06, 0.25), 0.3, (0.08, 0.85, 0.85, 1.0))
        return ArenaLayout(name, half, walls, (0.55, 0.4, 0.25, 1.0), (marker,))
    if name in ('natural', 'natural_checker'):
        objects = (
            ObjectSpec('marker', 'cylinder', (0.06, 0.25), 0.3, (1, 1, 1, 1), texture=True,
                       pattern='checker' if name == 'natural_checker' else 'shapes'),
            ObjectSpec('crate', 'box', (0.15, 0.15, 0.15), 3.0, (1, 1, 1, 1), texture=True),
            ObjectSpec('drum', 'cylinder', (0.12, 0.35), 2.0, (1, 1, 1, 1), texture=True),
            ObjectSpec('panel', 'box', (0.05, 0.25, 0.3), 5.0, (1, 1, 1, 1), texture=True,
                       movable=False),
        )
        # the task (issue 13, thesis Ch.6): the goal is the beam, which only the marker can
        # break; the crate's corner or the panel's edge fits between the paddles, so here
        # the beam sees the marker alone (the others are scenery: across it, the beam
        # stays clear). Before this, 44 of 74 goals in the Ch.6/7 studies were the
        # panel's or the crate's, so "the goal" was three different things.
        return ArenaLayout(name, half, ((1, 1, 1, 1),) * 4, (0.5, 0.5, 0.5, 1.0), objects,
                           textured_walls=True, beam_objects=('marker',))
    raise ValueError(f'arena must be one of {ARENAS}, got {name!r}')


def checker_texture(size: int = 256, squares: int = 8) -> np.ndarray:
    """A black-and-white checkerboard of ``squares`` x ``squares`` cells (RGB)."""
    k = max(1, size // squares)
    yy, xx = np.mgrid[:size, :size]
    img = np.full((size, size, 3), 20, np.uint8)
    img[((yy // k + xx // k) % 2).astype(bool)] = 235
    return img


def make_texture(seed: int, size: int = 256) -> np.ndarray:
    """A deterministic RGB texture of random coloured rectangles and discs over noise.

    Edges and blobs at several scales give MSER regions and ORB corners; flat colours alone
    give ORB only ~15 keypoints per frame (STACK.md).
    """
    import cv2
    rng = np.random.default_rng(seed)
    img = np.empty((size, size, 3), np.uint8)
    img[:] = rng.integers(60, 200, 3)
    for _ in range(int(rng.integers(18, 30))):
        colour = tuple(int(c) for c in rng.integers(0, 256, 3))
        x, y = (int(v) for v in rng.integers(0, size, 2))
        s = int(rng.integers(size // 16, size // 4))
        if rng.random() < 0.5:
            cv2.rectangle(img, (x, y), (x + s, y + int(rng.integers(s // 2, 2 * s))), colour, -1)
        else:
            cv2.circle(img, (x, y), s // 2, colour, -1)
    # small blobs, dark on light or light on dark: stable extremal regions for MSER
    for _ in range(int(rng.integers(60, 90))):
        x, y = (int(v) for v in rng.integers(0, size, 2))
        r = int(rng.integers(size // 64, size // 20))
        under = img[min(y, size - 1), min(x, size - 1)].astype(int)
        colour = tuple(int(c) for c in np.where(under.mean() > 128, rng.integers(0, 70, 3),
                                                rng.integers(185, 256, 3)))
        cv2.circle(img, (x, y), max(r, 2), colour, -1)
    return img


def build(client, spec: ArenaLayout, texture_dir: str) -> dict:
    """Create floor, walls and objects in ``client``; return {name: body id}.

    Objects are created at the origin; the world places them on reset. Walls and floor are
    named ``wall_0``..``wall_3`` and ``floor``.
    """
    import cv2
    p = client
    bodies = {}
    h = spec.half_size
    floor_col = p.createCollisionShape(p.GEOM_BOX, halfExtents=[h + 0.5, h + 0.5, 0.05])
    floor_vis = p.createVisualShape(p.GEOM_BOX, halfExtents=[h + 0.5, h + 0.5, 0.05],
                                    rgbaColor=spec.floor_rgba)
    bodies['floor'] = p.createMultiBody(0, floor_col, floor_vis, [0, 0, -0.05])
    p.changeDynamics(bodies['floor'], -1, lateralFriction=1.0)

    def texture(seed, pattern='shapes'):
        path = os.path.join(texture_dir, f'{spec.name}_{pattern}_{seed}.png')
        if not os.path.exists(path):
            img = checker_texture() if pattern == 'checker' else make_texture(seed)
            cv2.imwrite(path, img[:, :, ::-1])
        return p.loadTexture(path)

    t = WALL_THICKNESS / 2.0
    walls = (([h + t, 0], [t, h + 2 * t, WALL_HEIGHT / 2]),
             ([-h - t, 0], [t, h + 2 * t, WALL_HEIGHT / 2]),
             ([0, h + t], [h + 2 * t, t, WALL_HEIGHT / 2]),
             ([0, -h - t], [h + 2 * t, t, WALL_HEIGHT / 2]))
    for i, ((x, y), half_ext) in enumerate(walls):
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half_ext)
        vis = -1 if spec.textured_walls else p.createVisualShape(
            p.GEOM_BOX, halfExtents=half_ext, rgbaColor=spec.wall_rgba[i])
        bodies[f'wall_{i}'] = p.createMultiBody(0, col, vis, [x, y, WALL_HEIGHT / 2])
        if spec.textured_walls:
            # a texture maps once onto a box face: tile the wall with ~0.5 m panels, each
            # textured, so the texture's scale on screen stays that of a poster, not a blur
            along = 1 if half_ext[1] > half_ext[0] else 0
            n = max(1, int(round(2 * half_ext[along] / 0.5)))
            seg = list(half_ext)
            seg[along] = half_ext[along] / n
            seg[1 - along] = t * 0.5
            inward = -1.0 if (x + y) > 0 else 1.0
            for j in range(n):
                pos = [x, y, WALL_HEIGHT / 2]
                pos[along] = -half_ext[along] + (2 * j + 1) * seg[along]
                pos[1 - along] += inward * t * 1.01
                v = p.createVisualShape(p.GEOM_BOX, halfExtents=seg, rgbaColor=(1, 1, 1, 1))
                panel = p.createMultiBody(0, -1, v, pos)
                p.changeVisualShape(panel, -1, textureUniqueId=texture(100 + (7 * i + j) % 12))

    for k, obj in enumerate(spec.objects):
        if obj.shape == 'cylinder':
            radius, height = obj.size
            col = p.createCollisionShape(p.GEOM_CYLINDER, radius=radius, height=height)
            vis = p.createVisualShape(p.GEOM_CYLINDER, radius=radius, length=height,
                                      rgbaColor=obj.rgba)
            z = height / 2.0
        else:
            col = p.createCollisionShape(p.GEOM_BOX, halfExtents=list(obj.size))
            vis = p.createVisualShape(p.GEOM_BOX, halfExtents=list(obj.size), rgbaColor=obj.rgba)
            z = obj.size[2]
        body = p.createMultiBody(obj.mass if obj.movable else 0.0, col, vis, [0, 0, z])
        p.changeDynamics(body, -1, lateralFriction=0.4, rollingFriction=0.001,
                         spinningFriction=0.001)
        if obj.texture:
            p.changeVisualShape(body, -1, textureUniqueId=texture(200 + k, obj.pattern))
        bodies[obj.name] = body
    return bodies


def footprint_radius(obj: ObjectSpec) -> float:
    """Radius of the circle that holds the object's footprint (for placement)."""
    if obj.shape == 'cylinder':
        return obj.size[0]
    return float(np.hypot(obj.size[0], obj.size[1]))
