"""Pictures of runs: the robot's path in the arena, and what the camera saw."""

import math

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def odom_in_arena(start_pose, odom_xy_yaw):
    """Odometry (which starts at 0, 0, 0) expressed in the arena frame of ``start_pose``."""
    x0, y0, th0 = start_pose
    o = np.asarray(odom_xy_yaw, dtype=float).reshape(-1, 3)
    c, s = math.cos(th0), math.sin(th0)
    return np.column_stack([x0 + c * o[:, 0] - s * o[:, 1], y0 + s * o[:, 0] + c * o[:, 1]])


def trajectory_figure(path, half_size, true_xy, odom_xy, objects_start, objects_end,
                      beam_xy=(), title=''):
    """Arena walls, the true and the dead-reckoned path, objects at start and end."""
    fig, ax = plt.subplots(figsize=(6.4, 6.4))
    h = half_size
    ax.plot([-h, h, h, -h, -h], [-h, -h, h, h, -h], color='0.3', lw=3, label='walls')
    true_xy, odom_xy = np.asarray(true_xy), np.asarray(odom_xy)
    if len(true_xy):
        ax.plot(true_xy[:, 0], true_xy[:, 1], color='tab:blue', lw=1.5, label='robot (true)')
        ax.plot(*true_xy[0], 'o', color='tab:blue', ms=8, label='start')
        ax.plot(*true_xy[-1], 's', color='tab:blue', ms=8, label='end')
    if len(odom_xy):
        ax.plot(odom_xy[:, 0], odom_xy[:, 1], '--', color='tab:orange', lw=1,
                label='odometry (dead reckoning)')
    for name, (x, y) in objects_start.items():
        ax.plot(x, y, 'o', mfc='none', mec='tab:red', ms=10)
        ax.annotate(name, (x, y), xytext=(6, 6), textcoords='offset points', color='tab:red')
    for name, (x, y) in objects_end.items():
        ax.plot(x, y, 'o', color='tab:red', ms=10, alpha=0.7)
    beam_xy = np.asarray(beam_xy)
    if len(beam_xy):
        ax.plot(beam_xy[:, 0], beam_xy[:, 1], '*', color='gold', mec='k', ms=12,
                label='IR beam broken')
    ax.plot([], [], 'o', mfc='none', mec='tab:red', label='object at start (filled: end)')
    ax.set_aspect('equal')
    ax.set_xlim(-h - 0.2, h + 0.2)
    ax.set_ylim(-h - 0.2, h + 0.2)
    ax.set_xlabel('x (m)')
    ax.set_ylabel('y (m)')
    ax.set_title(title)
    ax.legend(loc='upper right', fontsize=7, framealpha=0.8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def camera_sheet(path, frames, captions):
    """A contact sheet of camera frames (RGB arrays) with a caption under each."""
    n = len(frames)
    if n == 0:
        return
    cols = min(4, n)
    rows = int(math.ceil(n / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.7 * rows), squeeze=False)
    for ax in axes.ravel():
        ax.axis('off')
    for ax, img, cap in zip(axes.ravel(), frames, captions):
        ax.imshow(img)
        ax.set_title(cap, fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
