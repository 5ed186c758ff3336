"""A vocabulary for the appearance perception, trained on views of the simulated natural arena.

The core's :func:`smc_ros.perception.appearance.train_vocabulary` takes any images; this is
where they come from in simulation. World seeds start at :data:`TRAINING_SEED_OFFSET`, far
above those the studies use (``1000 * seed + run``), so no study is scored on a view the
vocabulary was trained on.
"""

from smc_ros.perception.appearance import AppearanceConfig, KeypointConfig, train_vocabulary

TRAINING_SEED_OFFSET = 10_000_000     # the experiments use world seeds below this


def camera_size() -> tuple:
    """(width, height) of the simulated camera's images, as the studies and the sim node
    render them by default: a vocabulary is trained on views of that size, since words
    learned at another scale quantise the camera's features poorly (docs/studies.md)."""
    from smc_sim import WorldConfig
    return WorldConfig.image_width, WorldConfig.image_height


def training_views(n_images, width=None, height=None, arena='natural'):
    """Views of ``arena`` (a natural one): each of ``n_images`` poses, and the same pose
    turned, at the camera's image size unless ``width`` and ``height`` say otherwise."""
    if width is None or height is None:
        width, height = camera_size()
    from smc_sim import PioneerWorld, WorldConfig
    world = PioneerWorld(WorldConfig(arena=arena, image_width=width, image_height=height))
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
                     progress=None, width=None, height=None, arena='natural',
                     cooccurrence_drives=0, keypoints=KeypointConfig()) -> dict:
    """Train and write a vocabulary file from ``2 * n_images`` views of ``arena``, its
    keypoints placed as ``keypoints`` says (recorded in the file); with
    ``cooccurrence_drives``, add the category co-occurrence counts of that many short drives
    (:func:`cooccurrence_from_arena`)."""
    summary = train_vocabulary(out_path, training_views(n_images, width, height, arena),
                               n_words, config, progress, keypoints)
    if cooccurrence_drives:
        summary['cooccurrence'] = cooccurrence_from_arena(
            out_path, cooccurrence_drives, width=width, height=height, arena=arena)
    return summary


COOCCURRENCE_SEED_OFFSET = 30_000_000   # drives neither the studies nor training use
COOCCURRENCE_DRIVES = 100                # what train-vocabulary and the studies count
# the default primitives a drive holds, in turn (backward sees what forward saw, reversed)
COOCCURRENCE_PRIMITIVES = ('rotate_left', 'rotate_right', 'forward')


def cooccurrence_motions() -> list:
    """(v, omega) of :data:`COOCCURRENCE_PRIMITIVES`, from the default configuration."""
    from smc_ros.models.exploration import default_primitives
    by_name = {p.name: (p.v, p.omega) for p in default_primitives()}
    return [by_name[n] for n in COOCCURRENCE_PRIMITIVES]


def cooccurrence_from_arena(vocabulary_path, n_drives=COOCCURRENCE_DRIVES, frames=20,
                            width=None, height=None, arena='natural', progress=None) -> dict:
    """Count which words the same feature falls into from one frame to the next
    (``smc_ros.perception.cooccurrence``) over ``n_drives`` drives of ``frames`` frames in
    ``arena``, each from a random pose with one of the learner's primitives held (rotating
    either way, forward), at the world's control rate; write the counts into the
    vocabulary file. Returns a summary."""
    import numpy as np

    from smc_ros.perception.appearance import AppearancePerception, write_cooccurrence
    from smc_ros.perception.cooccurrence import Cooccurrence
    from smc_sim import PioneerWorld, WorldConfig
    if n_drives < 1 or frames < 2:
        raise ValueError(f'need at least one drive of two frames, got {n_drives} of {frames}')
    motions = cooccurrence_motions()
    if width is None or height is None:
        width, height = camera_size()
    perception = AppearancePerception(vocabulary_path)
    cooc = Cooccurrence(perception.vocabulary_size)
    world = PioneerWorld(WorldConfig(arena=arena, image_width=width, image_height=height))

    def tracked_and_changed():
        changed = int(cooc.counts.sum())
        return int(cooc.totals.sum()) - changed, changed     # a changed pair counts twice
    by_primitive = {n: [0, 0] for n in COOCCURRENCE_PRIMITIVES}
    try:
        for k in range(n_drives):
            obs, _ = world.reset(seed=COOCCURRENCE_SEED_OFFSET + k)
            name = COOCCURRENCE_PRIMITIVES[k % len(motions)]
            before = tracked_and_changed()
            views = [perception.observe(obs['image'])]
            for _ in range(frames - 1):
                obs, *_ = world.step(motions[k % len(motions)])
                views.append(perception.observe(obs['image']))
            cooc.observe_sequence(views)
            after = tracked_and_changed()
            by_primitive[name][0] += after[0] - before[0]
            by_primitive[name][1] += after[1] - before[1]
            if progress:
                progress(1)
    finally:
        world.close()
    write_cooccurrence(vocabulary_path, cooc)
    pairs, sim = cooc.similarity()
    tracked, changed = tracked_and_changed()
    return {'drives': n_drives, 'frame_pairs': cooc.frames, 'tracked_features': tracked,
            'changed_word': float(changed / max(tracked, 1)),
            'changed_word_by_primitive': {n: round(c / max(t, 1), 4)
                                          for n, (t, c) in by_primitive.items()},
            'word_pairs_3_or_more': int(len(pairs)),
            'similarity_quartiles': ([float(q) for q in np.quantile(sim, [0.25, 0.5, 0.75])]
                                     if len(sim) else [])}


DIAGNOSTIC_SEED_OFFSET = 20_000_000   # views neither the studies nor training use


def word_purity(vocabulary_path, n_poses=300, width=160, height=120, min_count=5,
                progress=None, arena='natural') -> dict:
    """How distinctive each object's words are in a natural arena: render ``n_poses``
    random poses (two views each, as for training), quantise the appearance features with
    the vocabulary, and label every feature with the body under it (simulator truth, for
    this diagnosis only). Per object: its share of all features, and over the words seen on
    it at least ``min_count`` times, how many are mostly its own (purity, the share of a
    word's sightings that fall on the object, at least 0.5 and 0.8) and the median purity.
    A learner that must find the marker by its words alone (Ch.6/7) can only do so when
    some of its words are its own."""
    from collections import Counter, defaultdict

    import numpy as np

    from smc_ros.perception.appearance import AppearancePerception
    from smc_sim import PioneerWorld, WorldConfig
    perception = AppearancePerception(vocabulary_path)
    world = PioneerWorld(WorldConfig(arena=arena, image_width=width, image_height=height))
    per_word = defaultdict(Counter)
    frames = 0
    try:
        for k in range(n_poses):
            world.reset(seed=DIAGNOSTIC_SEED_OFFSET + k)
            for turn in range(2):
                if turn:
                    for _ in range(3):
                        world.step((0.0, 1.0))
                o = perception.observe(world.render())
                for word, body in zip(np.asarray(o.words).tolist(),
                                      world.labels_at(o.u, o.v)):
                    # the wall posters are the natural arena's only unnamed bodies
                    per_word[word][body or 'walls'] += 1
                frames += 1
            if progress:
                progress(1)
    finally:
        world.close()
    totals = Counter()
    for c in per_word.values():
        totals.update(c)
    n_all = sum(totals.values())
    objects = {}
    for obj in sorted(totals):
        seen = {w: c for w, c in per_word.items() if c[obj] >= min_count}
        purity = [c[obj] / sum(c.values()) for c in seen.values()]
        objects[obj] = {'features': totals[obj],
                        'share_of_features': round(totals[obj] / max(n_all, 1), 4),
                        'words_seen_on_it': len(seen),
                        'words_purity_at_least_0.5': int(sum(p >= 0.5 for p in purity)),
                        'words_purity_at_least_0.8': int(sum(p >= 0.8 for p in purity)),
                        'median_purity': round(float(np.median(purity)), 3) if purity
                        else 0.0}
    return {'arena': arena, 'frames': frames,
            'features_per_frame': round(n_all / max(frames, 1), 2),
            'image': f'{width}x{height}', 'min_count': min_count, 'objects': objects}
