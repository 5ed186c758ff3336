"""A vocabulary for the appearance perception, trained on views of the simulated natural arena.

The core's :func:`smc_ros.perception.appearance.train_vocabulary` takes any images; this is
where they come from in simulation. World seeds start at :data:`TRAINING_SEED_OFFSET`, far
above those the studies use (``1000 * seed + run``), so no study is scored on a view the
vocabulary was trained on.
"""

from smc_ros.perception.appearance import AppearanceConfig, train_vocabulary

TRAINING_SEED_OFFSET = 10_000_000     # the experiments use world seeds below this


def training_views(n_images, width=320, height=240):
    """Views of the natural arena: each of ``n_images`` poses, and the same pose turned."""
    from smc_sim import PioneerWorld, WorldConfig
    world = PioneerWorld(WorldConfig(arena='natural', image_width=width, image_height=height))
    try:
        for k in range(n_images):
            obs, _ = world.reset(seed=TRAINING_SEED_OFFSET + k)
            yield obs['image']
            for _ in range(3):                                  # and a turned view
                obs, *_ = world.step((0.0, 1.0))
            yield obs['image']
    finally:
        world.close()


def train_from_arena(out_path, n_images=100, n_words=1000, config=AppearanceConfig(),
                     progress=None) -> dict:
    """Train and write a vocabulary file from ``2 * n_images`` arena views (see above)."""
    return train_vocabulary(out_path, training_views(n_images), n_words, config, progress)
