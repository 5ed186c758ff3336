"""Ch.6 reading B: every appearance category a component of the Ch.5 distributed SMDP
(docs/algorithms.md section 10, "reading B"). What a component is and sees lives here; the
learner, :class:`~smc_ros.models.distributed.CategoryAgent`, is the distributed one with
these components.

The primary reading (``learner.model: appearance``, :mod:`.appearance_states`) makes a
state of a set of features. This one (``learner.model: categories``) keeps Ch.5's learner
unchanged and only says what its components are: a component is a category, the vocabulary
word ``c`` (named ``word<c>``), or, with T_I < 1, the group of words similar to it; its
observation o^c = (v^c, x^c, y^c) is whether the category is in this frame and where, and
the shared beam h. A category seen at several places in one frame gives one position only
when those places agree: the mean, if the within-frame position variance (the mean of the
two axes') is at most ``v_feature``; scattered, it is left out of that frame, as if unseen.
Which category affords the goal is what the learner finds out (A_k, P_k), as it found the
marker's hue in Ch.5; nothing names the marker.

Two choices are ours [choice, docs/algorithms.md section 10]:

* **Groups under T_I.** "Similar" (I >= T_I) is not transitive, so a word joins the group
  of the lowest-numbered word it is similar to (its representative): every word is in
  exactly one group, and with T_I = 1 each word is its own.
* **Epochs.** Words come into and go out of view from frame to frame as MSER regions appear
  and vanish, so a word entering or leaving view is *not* an epoch here (with hue classes it
  is, ``epoch_trigger: steering``): an epoch is the steering category's change of state, a
  beam change or ``d_max``. Otherwise the robot would decide at nearly every frame and
  never hold an action.
"""

import numpy as np


def representatives(similarity, vocabulary_size: int) -> np.ndarray:
    """For every word, the lowest-numbered word it is similar to (itself with T_I = 1)."""
    rep = np.arange(vocabulary_size)
    if similarity is None:
        return rep
    for c in range(vocabulary_size):
        similar = np.atleast_1d(similarity.similar(c))
        if len(similar):
            rep[c] = min(int(similar.min()), c)
    return rep


def sense_categories(observation, v_max: float, groups=None) -> dict:
    """{``word<c>``: (x, y)} for the categories of an ``AppearanceObservation`` that are at
    one place in the frame (module doc); ``groups`` maps a word to its group's word."""
    seen = {}
    if observation is None or not len(observation.words):
        return seen
    words = np.asarray(observation.words, np.int64)
    if groups is not None:
        inside = (words >= 0) & (words < len(groups))
        words = np.where(inside, groups[np.clip(words, 0, len(groups) - 1)], words)
    u = np.asarray(observation.u, np.float64)
    v = np.asarray(observation.v, np.float64)
    if not (np.isfinite(u).all() and np.isfinite(v).all()):
        raise ValueError('appearance features need finite positions')
    order = np.argsort(words, kind='stable')
    words, u, v = words[order], u[order], v[order]
    starts = np.flatnonzero(np.r_[True, words[1:] != words[:-1]])
    ends = np.r_[starts[1:], len(words)]
    for a, b in zip(starts.tolist(), ends.tolist()):
        if b - a > 1 and (u[a:b].var() + v[a:b].var()) / 2.0 > v_max:
            continue                          # scattered over the frame: no one place
        seen[f'word{int(words[a])}'] = (float(u[a:b].mean()), float(v[a:b].mean()))
    return seen
