"""A pybullet world with a Pioneer 3-DX, in the shape of a Gymnasium environment.

``reset(seed=...) -> (obs, info)`` and ``step(action) -> (obs, reward, terminated, truncated,
info)``, where ``action`` is a (v [m/s], omega [rad/s]) command held for ``control_dt``
seconds. ``obs`` is a dict of what the robot senses: ``image`` (H x W x 3 uint8, RGB),
``beam`` (bool, True = IR beam broken) and ``odom`` (x, y, yaw, v, omega dead-reckoned from
the wheels). The world has no task, so ``reward`` is always 0.0 and ``terminated`` False;
tasks are the learner's business (goal conditions on the senses). ``truncated`` becomes True
after ``max_episode_time`` if one is set.

``info`` carries ground truth for evaluation only (the learner never sees it): ``sim_time``,
``robot_pose`` (x, y, yaw in the arena frame), ``objects`` ({name: (x, y)}), ``in_view``
(names of objects covering at least ``view_min_pixels`` pixels), ``beam_broken_by`` (the
name of the body across the beam, or None), ``contacts`` (objects touching the robot) and
``view_label`` (what is in front of the camera: :meth:`PioneerWorld.view_label`).

The same seed gives the same run: ``reset`` rebuilds the simulation from nothing, so no
solver state survives from an earlier episode. No ROS here: ``sim/node.py`` wraps the world.
"""

import contextlib
from dataclasses import dataclass, field, fields
import math
import os
import sys
import tempfile

import numpy as np
import pybullet
from pybullet_utils import bullet_client

from . import arenas, pioneer

ROBOT_CLEARANCE = 0.35      # m: the footprint other bodies keep from the robot at a reset


def _way_disc(x, y, mx, my):
    """(cx, cy, r): the disc over the segment from (x, y) to the marker at (mx, my), kept
    clear of other bodies under start 'marker_ahead'."""
    return (x + mx) / 2, (y + my) / 2, math.hypot(mx - x, my - y) / 2


def spec(default, description, lo=None, hi=None, choices=None):
    """A config field whose metadata documents and bounds it (read by the ROS parameter layer).

    A list or tuple default becomes a tuple field (each element bounded by ``lo``/``hi``).
    """
    meta = {'description': description, 'range': (lo, hi), 'choices': choices}
    if isinstance(default, (list, tuple)):
        value = tuple(default)
        return field(default_factory=lambda: value, metadata=meta)
    return field(default=default, metadata=meta)


def validate_fields(obj) -> None:
    """Check every field of a dataclass built with :func:`spec` (each element of a numeric
    tuple) against its range or choices; the error names the parameter, its value and what
    is accepted."""
    for f in fields(obj):
        value, meta = getattr(obj, f.name), f.metadata
        choices = meta.get('choices')
        lo, hi = meta.get('range', (None, None))
        if choices is not None and value not in choices:
            raise ValueError(f'{f.name} must be one of {list(choices)}, got {value!r}')
        items = value if isinstance(value, tuple) else (value,)
        for item in items:
            if isinstance(item, bool) or not isinstance(item, (int, float)):
                continue
            if not math.isfinite(item):
                raise ValueError(f'{f.name} must be finite, got {value!r}')
            if (lo is not None and item < lo) or (hi is not None and item > hi):
                raise ValueError(f'{f.name} must be in [{lo}, {hi}], got {value!r}')


@contextlib.contextmanager
def _quiet_stdout():
    """File descriptor 1 to /dev/null for the duration (C code printing there would
    corrupt a command's JSON on stdout)."""
    sys.stdout.flush()
    saved = os.dup(1)
    null = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(null, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(null)


AUTO_EXPOSURE_TARGET = 128.0     # the mean brightness auto_exposure holds (of 255)


def camera_response(rgb, channel_gain=None, auto_exposure=False) -> np.ndarray:
    """What a camera makes of the rendered light: each channel scaled by ``channel_gain``
    (white balance), then, with ``auto_exposure``, the whole image by AUTO_EXPOSURE_TARGET
    over its mean brightness (the mean of the three channels), clipped to 0-255. With
    neither, the image is returned as it is."""
    if channel_gain is None and not auto_exposure:
        return rgb
    img = rgb.astype(np.float32)
    if channel_gain is not None:
        img *= np.asarray(channel_gain, np.float32)
    if auto_exposure:
        img *= AUTO_EXPOSURE_TARGET / max(float(img.mean()), 1.0)
    return np.clip(img + 0.5, 0.0, 255.0).astype(np.uint8)


@dataclass(frozen=True)
class WorldConfig:
    """Everything that shapes the world; every value is range-checked on construction."""

    arena: str = spec('single_object', 'arena to build', choices=arenas.ARENAS)
    arena_size: float = spec(4.0, 'distance between opposite walls (m)', 2.0, 20.0)
    image_width: int = spec(160, 'camera image width (px); 160x120 renders in ~5 ms', 16, 1920)
    image_height: int = spec(120, 'camera image height (px)', 12, 1080)
    hfov_deg: float = spec(60.0, 'camera horizontal field of view (deg)', 10.0, 170.0)
    camera_x: float = spec(0.12, 'camera position ahead of the wheel axle (m)', -0.3, 0.3)
    camera_z: float = spec(0.30, 'camera height above the floor (m)', 0.05, 1.0)
    camera_pitch_deg: float = spec(12.0, 'camera tilt below horizontal (deg)', -45.0, 80.0)
    physics_hz: float = spec(240.0, 'physics steps per simulated second', 60.0, 2000.0)
    control_dt: float = spec(0.1, 'duration of one step(action) (s)', 0.001, 5.0)
    spawn_half_extent: float = spec(1.4, 'robot and objects start within +-this (m)', 0.0, 9.7)
    min_object_distance: float = spec(0.7, 'minimum start distance robot-object (m)', 0.0, 20.0)
    start: str = spec('random', "where a reset puts the robot: 'random' (anywhere, any "
                      "heading), or 'marker_ahead' (the marker start_distance ahead within "
                      "start_bearing_deg of the heading, nothing else between them)",
                      choices=('random', 'marker_ahead'))
    start_distance: tuple = spec((0.8, 1.4), 'marker_ahead: the marker this far ahead, drawn '
                                 'uniformly between the two (m)')
    start_bearing_deg: float = spec(20.0, 'marker_ahead: the marker at most this far off the '
                                    'heading (deg)', 0.0, 90.0)
    max_episode_time: float = spec(0.0, 'truncate episodes after this (s); 0 = never', 0.0, 1e6)
    view_min_pixels: int = spec(4, 'pixels an object must cover to count as in view', 1, 10 ** 6)
    label_min_fraction: float = spec(0.08, 'share of the image an object must cover to be '
                                     'the view label (else the wall ahead)', 0.0, 1.0)
    wall_segments: int = spec(3, 'views per wall in the view label', 1, 100)
    auto_exposure: bool = spec(False, 'scale each image so its mean brightness is '
                               'AUTO_EXPOSURE_TARGET, as a camera left on auto-exposure does '
                               '(the colours of a thing then shift with what else is in view)')
    white_balance_jitter: float = spec(0.0, "each reset draws each colour channel's gain "
                                       'from U(1 - j, 1 + j): a camera whose white balance '
                                       'is not fixed, a new light each run', 0.0, 0.5)

    def __post_init__(self):
        validate_fields(self)
        if self.spawn_half_extent > self.arena_size / 2 - 0.3:
            raise ValueError(f'spawn_half_extent must be at most arena_size/2 - 0.3 = '
                             f'{self.arena_size / 2 - 0.3}, got {self.spawn_half_extent}')
        try:
            lo, hi = (float(d) for d in self.start_distance)
        except (TypeError, ValueError):
            raise ValueError(f'start_distance must be two numbers (low, high), got '
                             f'{self.start_distance!r}') from None
        if not 0.3 <= lo <= hi <= 2.0 * self.spawn_half_extent:
            raise ValueError(f'start_distance must be (low, high) with 0.3 <= low <= high <= '
                             f'2 * spawn_half_extent, got {self.start_distance}')
        if self.control_dt * self.physics_hz < 1.0:
            raise ValueError(f'control_dt must be at least one physics step (1/physics_hz = '
                             f'{1 / self.physics_hz:.4g} s), got {self.control_dt}')

    @property
    def vfov_deg(self) -> float:
        half = math.radians(self.hfov_deg) / 2.0
        return math.degrees(2.0 * math.atan(math.tan(half) * self.image_height / self.image_width))

    def intrinsics(self) -> tuple:
        """Pinhole (fx, fy, cx, cy) in pixels of the rendered camera."""
        fx = self.image_width / 2.0 / math.tan(math.radians(self.hfov_deg) / 2.0)
        return fx, fx, self.image_width / 2.0, self.image_height / 2.0

    @classmethod
    def from_dict(cls, values: dict) -> 'WorldConfig':
        """Build from a mapping, refusing unknown keys by name."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(f'unknown world parameter(s) {unknown}; known: {sorted(known)}')
        return cls(**values)


class PioneerWorld:
    """The simulated robot in its arena. Hold one per test or process; several may coexist."""

    def __init__(self, config: WorldConfig = WorldConfig()):
        self.config = config
        self.layout = arenas.layout(config.arena, config.arena_size)
        with _quiet_stdout():           # pybullet prints 'argv[0]=' to fd 1 on connect
            self._client = bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
        self._dt = 1.0 / config.physics_hz
        self._steps_per_control = max(1, round(config.control_dt / self._dt))
        self._projection = self._client.computeProjectionMatrixFOV(
            fov=config.vfov_deg, aspect=config.image_width / config.image_height,
            nearVal=0.02, farVal=3.0 * config.arena_size)
        self._command = (0.0, 0.0)
        self._bodies = {}
        self._names = {}
        self._robot = None
        self.sim_time = 0.0
        self.odometry = pioneer.Odometry()
        self._wheel_angles = (0.0, 0.0)
        self._last_mask = None
        self._rng = np.random.default_rng()
        self._channel_gain = None             # white_balance_jitter's gains of this reset

    # --- Gymnasium-shaped contract ---------------------------------------------------------

    def reset(self, seed=None, options=None):
        """Rebuild the world and place robot and objects at random within the bounds.

        ``options`` may give ``robot_pose`` (x, y, yaw) and ``objects`` ({name: (x, y)}) to
        place things exactly instead. With ``start`` 'marker_ahead' the robot faces the
        marker (:meth:`_pose_with_marker_ahead`) unless the options place either of them.

        ``options['scene_seed']`` (an int) fixes the scene: the objects are placed from that
        seed alone, apart from one another, and the robot is then placed among them from
        ``seed`` (facing the marker with the way clear under 'marker_ahead'), so resets that
        share a scene seed differ only in the robot's start.
        """
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        options = options or {}
        p = self._client
        p.resetSimulation()
        p.setGravity(0, 0, -9.81)
        p.setTimeStep(self._dt)
        p.setPhysicsEngineParameter(deterministicOverlappingPairs=1)
        # pybullet reads a texture or a URDF when it is loaded, so their files live only
        # while the scene is built: a process killed later leaves nothing in the temp dir
        with tempfile.TemporaryDirectory(prefix='smc_sim_tex_') as files:
            self._bodies = arenas.build(p, self.layout, files)
            self._robot = p.loadURDF(self._urdf_file(files),
                                     [0, 0, pioneer.WHEEL_RADIUS + 0.002],
                                     flags=p.URDF_USE_INERTIA_FROM_FILE)
        self._bodies['robot'] = self._robot
        self._names = {v: k for k, v in self._bodies.items()}
        self._joints = {p.getJointInfo(self._robot, j)[1].decode(): j
                        for j in range(p.getNumJoints(self._robot))}
        self._wheels = [self._joints['left_wheel_joint'], self._joints['right_wheel_joint']]
        for link in range(-1, p.getNumJoints(self._robot)):
            p.changeDynamics(self._robot, link, lateralFriction=0.0, rollingFriction=0.0,
                             spinningFriction=0.0)
        for j in self._wheels:
            p.changeDynamics(self._robot, j, lateralFriction=1.0)
        p.changeDynamics(self._robot, self._joints['left_paddle_joint'], lateralFriction=0.3)
        p.changeDynamics(self._robot, self._joints['right_paddle_joint'], lateralFriction=0.3)

        given = dict(options.get('objects') or {})
        scene_seed = options.get('scene_seed')
        if scene_seed is not None:
            self._place_scene_then_robot(int(scene_seed), given, options.get('robot_pose'))
        else:
            self._place_robot_then_scene(given, options.get('robot_pose'))
        self.sim_time = 0.0
        self._command = (0.0, 0.0)
        self.odometry = pioneer.Odometry()
        self._apply_command()
        for _ in range(int(0.2 * self.config.physics_hz)):      # let contacts settle
            p.stepSimulation()
        self._wheel_angles = self._read_wheel_angles()
        j = self.config.white_balance_jitter
        # drawn last, so a world without the jitter places everything as it always did
        self._channel_gain = 1.0 + self._rng.uniform(-j, j, 3) if j > 0 else None
        return self._observe(), self._info()

    def step(self, action):
        """Hold ``action`` = (v, omega) for ``control_dt`` s; see the module doc for returns."""
        v, omega = (float(a) for a in action)
        self.set_command(v, omega)
        self.advance(self.config.control_dt)
        obs = self._observe()
        limit = self.config.max_episode_time
        truncated = bool(limit > 0.0 and self.sim_time >= limit - 1e-9)
        return obs, 0.0, False, truncated, self._info()

    def close(self):
        if self._client is not None:
            self._client.disconnect()
            self._client = None

    # --- lower-level interface, for the ROS node -------------------------------------------

    def set_command(self, v: float, omega: float) -> tuple:
        """Set the held (v, omega) command, clamped to the Pioneer's limits; returns it."""
        self._command = pioneer.clamp_command(v, omega)
        self._apply_command()
        return self._command

    @property
    def command(self) -> tuple:
        return self._command

    def advance(self, duration: float) -> int:
        """Step physics for ``duration`` seconds (whole physics steps); return steps taken."""
        n = max(0, round(duration / self._dt))
        for _ in range(n):
            self._client.stepSimulation()
        self.sim_time += n * self._dt
        if n:
            angles = self._read_wheel_angles()
            self.odometry.integrate(angles[0] - self._wheel_angles[0],
                                    angles[1] - self._wheel_angles[1], n * self._dt)
            self._wheel_angles = angles
        return n

    def render(self) -> np.ndarray:
        """The forward camera's RGB image, H x W x 3 uint8."""
        p = self._client
        pos, orn = p.getBasePositionAndOrientation(self._robot)
        rot = np.array(p.getMatrixFromQuaternion(orn)).reshape(3, 3)
        cfg = self.config
        eye = np.array(pos) + rot @ [cfg.camera_x, 0.0, cfg.camera_z - pioneer.WHEEL_RADIUS]
        pitch = math.radians(cfg.camera_pitch_deg)
        forward = rot @ [math.cos(pitch), 0.0, -math.sin(pitch)]
        up = rot @ [math.sin(pitch), 0.0, math.cos(pitch)]
        view = p.computeViewMatrix(eye.tolist(), (eye + forward).tolist(), up.tolist())
        w, h, rgba, _, mask = p.getCameraImage(
            cfg.image_width, cfg.image_height, view, self._projection,
            renderer=p.ER_TINY_RENDERER, shadow=0, lightDirection=[0.4, 0.3, 1.0])
        self._last_mask = np.asarray(mask, dtype=np.int32).reshape(h, w)
        rgb = np.ascontiguousarray(np.asarray(rgba, dtype=np.uint8).reshape(h, w, 4)[:, :, :3])
        return camera_response(rgb, self._channel_gain, cfg.auto_exposure)

    def body_across_beam(self):
        """Name of the first body across the gripper's IR beam, whatever the arena's beam
        objects, or None."""
        p = self._client
        pos, orn = p.getBasePositionAndOrientation(self._robot)
        rot = np.array(p.getMatrixFromQuaternion(orn)).reshape(3, 3)
        half = pioneer.GRIPPER_OPENING / 2.0
        z = pioneer.BEAM_Z - pioneer.WHEEL_RADIUS
        a = np.array(pos) + rot @ [pioneer.BEAM_X, half, z]
        b = np.array(pos) + rot @ [pioneer.BEAM_X, -half, z]
        body = p.rayTest(a.tolist(), b.tolist())[0][0]
        if body < 0 or body == self._robot:
            return None
        return self._names.get(body, f'body_{body}')

    def beam_broken_by(self):
        """Name of the body across the gripper's IR beam, or None when the beam is clear.

        In an arena whose layout names ``beam_objects``, only those break it: another body
        first across the beam leaves it clear."""
        name = self.body_across_beam()
        if name is not None and self.layout.beam_objects and \
                name not in self.layout.beam_objects:
            return None
        return name

    def beam(self) -> bool:
        return self.beam_broken_by() is not None

    def robot_pose(self) -> tuple:
        """Ground-truth (x, y, yaw) of the axle centre in the arena frame."""
        pos, orn = self._client.getBasePositionAndOrientation(self._robot)
        return pos[0], pos[1], self._client.getEulerFromQuaternion(orn)[2]

    def camera_pose(self) -> tuple:
        """Ground-truth (x, y, yaw) of the camera, ``camera_x`` ahead of the axle."""
        x, y, yaw = self.robot_pose()
        return (x + self.config.camera_x * math.cos(yaw),
                y + self.config.camera_x * math.sin(yaw), yaw)

    def bearing_to(self, name: str) -> float:
        """The bearing of object ``name`` from the camera (radians in (-pi, pi], positive to
        the left), for scoring only."""
        x, y, yaw = self.camera_pose()
        pos, _ = self._client.getBasePositionAndOrientation(self._bodies[name])
        b = math.atan2(pos[1] - y, pos[0] - x) - yaw
        return math.atan2(math.sin(b), math.cos(b))

    def object_positions(self) -> dict:
        out = {}
        for obj in self.layout.objects:
            pos, _ = self._client.getBasePositionAndOrientation(self._bodies[obj.name])
            out[obj.name] = (pos[0], pos[1])
        return out

    def contacts(self) -> list:
        """Names of the arena's objects (not walls or floor) touching the robot."""
        names = set()
        for obj in self.layout.objects:
            if self._client.getContactPoints(self._robot, self._bodies[obj.name]):
                names.add(obj.name)
        return sorted(names)

    def labels_at(self, u, v) -> list:
        """The names of the bodies at normalised image positions (``u``, ``v``) of the last
        rendered image ('' where nothing was rendered), from its segmentation mask: ground
        truth for scoring perception, never given to a learner."""
        if self._last_mask is None:
            raise RuntimeError('labels_at needs a rendered image first')
        h, w = self._last_mask.shape
        px = np.clip((np.asarray(u, float) * w).astype(int), 0, w - 1)
        py = np.clip((np.asarray(v, float) * h).astype(int), 0, h - 1)
        ids = self._last_mask[py, px] & ((1 << 24) - 1)
        return [self._names.get(int(i), '') if i >= 0 else '' for i in ids]

    def in_view(self) -> list:
        """Objects visible in the last rendered image (from its segmentation mask)."""
        if self._last_mask is None:
            return []
        ids, counts = np.unique(self._last_mask & ((1 << 24) - 1), return_counts=True)
        seen = {self._names.get(int(i)): c for i, c in zip(ids, counts) if i >= 0}
        return sorted(o.name for o in self.layout.objects
                      if seen.get(o.name, 0) >= self.config.view_min_pixels)

    def view_label(self) -> str:
        """What is in front of the camera in the last rendered image, for scoring only (the
        ground truth of Ch.7's precision and recall): the object covering the most of the
        image if it covers at least ``label_min_fraction`` of it, else the wall the camera
        heads at and which of its ``wall_segments`` equal stretches (``wall_2/1``: the
        middle third of wall 2), from the camera's heading."""
        if self._last_mask is not None:
            ids, counts = np.unique(self._last_mask & ((1 << 24) - 1), return_counts=True)
            frac = dict(zip((self._names.get(int(i)) for i in ids), counts / self._last_mask.size))
            best = max((o.name for o in self.layout.objects), key=lambda n: frac.get(n, 0.0))
            if frac.get(best, 0.0) >= self.config.label_min_fraction:
                return best
        x, y, yaw = self.camera_pose()
        h = self.layout.half_size
        c, s = math.cos(yaw), math.sin(yaw)
        hits = []                      # (distance, wall, coordinate along it)
        if c > 1e-9:
            hits.append(((h - x) / c, 0, 'y'))
        if c < -1e-9:
            hits.append(((-h - x) / c, 1, 'y'))
        if s > 1e-9:
            hits.append(((h - y) / s, 2, 'x'))
        if s < -1e-9:
            hits.append(((-h - y) / s, 3, 'x'))
        dist, wall, axis = min(hits)
        along = (y + dist * s) if axis == 'y' else (x + dist * c)
        k = self.config.wall_segments
        seg = min(k - 1, max(0, int((along + h) / (2 * h) * k)))
        return f'wall_{wall}/{seg}'

    # --- internals -------------------------------------------------------------------------

    def _observe(self) -> dict:
        return {'image': self.render(), 'beam': self.beam(), 'odom': self.odometry.as_array()}

    def _info(self) -> dict:
        return {'sim_time': self.sim_time, 'robot_pose': self.robot_pose(),
                'objects': self.object_positions(), 'in_view': self.in_view(),
                'beam_broken_by': self.beam_broken_by(), 'contacts': self.contacts(),
                'command': self._command, 'view_label': self.view_label()}

    def _apply_command(self):
        left, right = pioneer.wheel_speeds(*self._command)
        self._client.setJointMotorControlArray(
            self._robot, self._wheels, self._client.VELOCITY_CONTROL,
            targetVelocities=[left, right], forces=[pioneer.WHEEL_MAX_TORQUE] * 2)

    def _read_wheel_angles(self):
        states = self._client.getJointStates(self._robot, self._wheels)
        return states[0][0], states[1][0]

    def _place_robot(self, x, y, yaw):
        p = self._client
        p.resetBasePositionAndOrientation(self._robot, [x, y, pioneer.WHEEL_RADIUS + 0.002],
                                          p.getQuaternionFromEuler([0, 0, yaw]))

    def _place_robot_then_scene(self, given, robot_pose):
        """The robot first, then each object clear of it (and, under 'marker_ahead', clear of
        the way to the marker), all from this reset's seed."""
        # start 'marker_ahead' unless the options place the robot or the marker themselves
        ahead = self.config.start == 'marker_ahead' and 'marker' in self._bodies and \
            not robot_pose and 'marker' not in given
        if ahead:
            x, y, yaw, given['marker'] = self._pose_with_marker_ahead()
        else:
            x, y, yaw = robot_pose or self._random_pose()
        self._place_robot(x, y, yaw)
        placed = [(x, y, ROBOT_CLEARANCE)]
        if ahead:
            placed.append(_way_disc(x, y, *given['marker']))
        for obj in self.layout.objects:
            r = arenas.footprint_radius(obj)
            xy = given.get(obj.name) or self._random_free_xy(r, placed)
            self._put_object(obj, xy)
            placed.append((xy[0], xy[1], r))

    def _place_scene_then_robot(self, scene_seed, given, robot_pose):
        """The objects first, from ``scene_seed`` alone, then the robot among them from this
        reset's seed: a scene that stays while the robot's start changes."""
        rng, self._rng = self._rng, np.random.default_rng([scene_seed, 0x5CE4E])
        try:
            objects = []
            for obj in self.layout.objects:
                r = arenas.footprint_radius(obj)
                xy = given.get(obj.name) or self._random_free_xy(r, objects)
                objects.append((*(float(v) for v in xy), r))
        finally:
            self._rng = rng
        for obj, (ox, oy, _) in zip(self.layout.objects, objects):
            self._put_object(obj, (ox, oy))
        if robot_pose:
            self._place_robot(*robot_pose)
            return
        c = self.config
        marker = next(((ox, oy) for o, (ox, oy, _) in zip(self.layout.objects, objects)
                       if o.name == 'marker'), None)
        ahead = c.start == 'marker_ahead' and marker is not None
        others = [o for o, obj in zip(objects, self.layout.objects) if obj.name != 'marker'] \
            if ahead else objects
        for _ in range(1000):
            if ahead:       # the marker start_distance ahead, within start_bearing_deg
                d = self._rng.uniform(*c.start_distance)
                b = self._rng.uniform(-math.pi, math.pi)
                x, y = marker[0] - d * math.cos(b), marker[1] - d * math.sin(b)
                yaw = b - math.radians(self._rng.uniform(-c.start_bearing_deg,
                                                         c.start_bearing_deg))
                yaw = math.atan2(math.sin(yaw), math.cos(yaw))
                clear = [(x, y, ROBOT_CLEARANCE), _way_disc(x, y, *marker)]
            else:
                x, y, yaw = self._random_pose()
                clear = [(x, y, ROBOT_CLEARANCE)]
            e = c.spawn_half_extent
            if abs(x) <= e and abs(y) <= e and all(self._apart(px, py, pr, others)
                                                   for px, py, pr in clear):
                self._place_robot(float(x), float(y), float(yaw))
                return
        raise RuntimeError(f'no start for the robot clear of the objects of scene '
                           f'{scene_seed}; lower min_object_distance or start_distance')

    def _put_object(self, obj, xy):
        z = obj.size[1] / 2.0 if obj.shape == 'cylinder' else obj.size[2]
        self._client.resetBasePositionAndOrientation(
            self._bodies[obj.name], [float(xy[0]), float(xy[1]), z],
            self._client.getQuaternionFromEuler([0, 0, 0]))

    def _random_pose(self):
        e = self.config.spawn_half_extent
        x, y = self._rng.uniform(-e, e, 2)
        return float(x), float(y), float(self._rng.uniform(-math.pi, math.pi))

    def _pose_with_marker_ahead(self):
        """(x, y, yaw, marker xy): a random pose with the marker start_distance ahead and
        within start_bearing_deg of the heading, both inside spawn_half_extent."""
        c, e = self.config, self.config.spawn_half_extent
        for _ in range(1000):
            x, y, yaw = self._random_pose()
            d = self._rng.uniform(*c.start_distance)
            b = yaw + math.radians(self._rng.uniform(-c.start_bearing_deg, c.start_bearing_deg))
            mx, my = x + d * math.cos(b), y + d * math.sin(b)
            if abs(mx) <= e and abs(my) <= e:
                return x, y, yaw, (float(mx), float(my))
        raise RuntimeError('could not put the marker ahead of the robot within '
                           'spawn_half_extent; lower start_distance')

    def _apart(self, x, y, radius, placed):
        """True if a body of ``radius`` at (x, y) keeps min_object_distance, and the two
        footprints with 5 cm between, from each of ``placed`` [(x, y, radius)]."""
        return all(math.hypot(x - px, y - py) >= max(self.config.min_object_distance,
                                                      radius + pr + 0.05)
                   for px, py, pr in placed)

    def _random_free_xy(self, radius, placed):
        """A place within spawn_half_extent at least min_object_distance, and the two
        footprints with 5 cm between, from each of ``placed`` [(x, y, radius)]."""
        e = self.config.spawn_half_extent
        for _ in range(1000):
            x, y = self._rng.uniform(-e, e, 2)
            if self._apart(x, y, radius, placed):
                return float(x), float(y)
        raise RuntimeError('could not place the objects apart within spawn_half_extent; '
                           'lower min_object_distance or enlarge the arena')

    @staticmethod
    def _urdf_file(folder):
        path = os.path.join(folder, 'pioneer3dx.urdf')
        with open(path, 'w') as f:
            f.write(pioneer.urdf())
        return path
