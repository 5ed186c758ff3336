"""smc_sim: a pybullet Pioneer 3-DX and the thesis's arenas, with no ROS (``node`` aside).

Installed under the import name ``smc_sim`` (the source folder is ``sim/``), so it cannot
shadow another package called ``sim``.
"""

from .world import PioneerWorld, WorldConfig

__all__ = ['PioneerWorld', 'WorldConfig']
