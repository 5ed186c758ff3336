"""Goal evidence: what the robot's own goal sensor teaches it about the near floor's words.

docs/studies.md ("Ch.7: the state check made by the study; what the robot's own beam
teaches", and "Ch.7: goal evidence") measured that the POSMDP's view states say nothing,
from one run to the next, of whether the marker is in front (the study's
``marker_state_auc`` 0.51 on seeds no study had used), while a logistic reader of the words
below the image's middle row, taught only by the beam, told it at 0.68-0.71 from one robot's
own runs. This module is that reader, learned online, and the one state it adds to the
POSMDP learner's planner (``learner.goal_evidence: override``; our addition, not the
thesis's).

**Teacher.** A clear-beam frame at time t is a positive if the beam breaks within
``horizon`` seconds after it (in the same run), a negative if it does not. So a frame is
labelled ``horizon`` seconds after it was seen, or at the break; the frames still pending
when a run ends without a break are dropped (their future is unknown: the robot was moved).
No object, label or simulator fact is used: only the IR beam the learner already has.

With ``teacher: approach`` (docs/studies.md, "Ch.7: goal evidence": the horizon teacher
rates the start of an approach low, since a start more than ``horizon`` of driving away is
a negative, and so is every start the robot turned away from) the teacher learns from
whole approaches: every frame of a forward sojourn (frames seen under a ``forward``
primitive) that ended in the beam is a positive, as is every other frame within the
horizon before a break; a forward sojourn that ended without the beam (the robot turned,
or was moved) gives negatives of its frames more than ``horizon`` before its end and drops
the rest; frames seen turning are never negatives.

**Reader.** The features are the frame's binary bag of words restricted to the words
whose image row ``v`` is below ``lower`` (0 top, 1 bottom; 0.5 meets the floor about 1.4 m
ahead of the Pioneer's camera). A logistic regression with L2 penalty, class-balanced
(each class weighs half, whatever the goal's base rate), fitted by full-batch gradient
descent on every example kept, warm-started from the last fit; refitted when the beam
breaks (new positives) and at the end of a run. Until it has at least one example of each
class the reader says nothing (``p`` 0). At most ``keep`` examples of each class are kept,
the oldest dropped.

**State.** With ``override`` the planner's state of a clear-beam frame whose evidence p is
at least ``threshold`` is one shared state, "the goal is near", instead of the POSMDP's
MAP view state; every other frame keeps its view state, and the POSMDP estimator runs and
learns on every frame as before. The balanced reader's 0.5 is its decision boundary.
With ``evidence_levels`` K > 1 there are K shared states, one per level of [threshold, 1)
split evenly, so the planner can tell strong evidence from weak.

**Where the evidence lies** (``evidence_bearing`` B > 0, our addition). A shared state
says the goal is near, not where: "turn left" and "go" look alike to it (docs/studies.md,
"Ch.7: what a perfect view partition is worth": the view label with the marker's bearing
added reached the goal in 25 of 25 late runs, the label alone in 8 of 25). With B
columns each shared state is split by :meth:`GoalEvidence.column`, the image column (of B
equal ones) of the near floor that holds most of the frame's positive reader weight: the
words the reader has learned to take for the goal, summed where they sit. It is the Ch.4
colour state's image position, read from learned appearance instead of a colour.

**Where the goal's colours lie** (``evidence_localiser: colour``, our addition). The
reader's weight does not place the goal: its positive words are the scenery's as much as
the marker's, and the column it gives is right in about a third of the late marker frames
(chance a fifth), where the marker's true column made the same learner reach the goal in
35 of 50 late runs against 10 (docs/studies.md, "Ch.7: where the goal evidence lies").
:class:`ColourLocaliser` places it by colour instead, learned from the same beam: at each
break the near-floor colours (:mod:`smc_ros.perception.floor_colour`) of the image's
middle third over the last ``horizon`` seconds (the goal between the paddles, ahead),
averaged, are added to the goal's colour counts, one break one unit; every clear-beam
frame's whole near floor is added to the counts of what is seen. A break teaches only if
it ends an approach: the run's first, or one after the beam was clear for ``horizon``
seconds: a robot that goes on pushing the goal (on the robot, where acting resumes after
a goal) breaks the beam again and again with whatever lies behind the goal in view, and
those breaks would teach the wall behind as the goal's. A class's weight is its lift,
log P(class | goal) / P(class | seen), clipped at 0, with P(class | goal) shrunk toward
P(class | seen) by ``prior`` breaks' worth, so that a class seen at no break weighs
nothing; a frame's column is the one (of B) holding most weighted pixels. It is
histogram back-projection (Swain and Ballard's colour indexing) with the beam as the
teacher; which colours are the goal's is learned, none is given.

The counts are of one set of colour classes (``classes``, e.g. ``rgb/none`` or
``chroma/median``: the perception node's ``appearance.floor_colour_classes`` and
``floor_colour_balance``), taken from the first frame whose colours it admits
(:meth:`ColourLocaliser.admit`) and kept in the model file beside them. A frame whose
colours are in other classes is refused and counted (``refused``): its class numbers
name other colours, so reading them would place the goal wherever the old goal's class
numbers happen to fall; such a frame takes the reader's column, as one with no colours
does.
"""

from collections import deque

import numpy as np

from ..perception.floor_colour import CLASSES, parse_classes
from ..perception.observation import RAW_COLOUR_CLASSES

TEACHERS = ('horizon', 'approach')


class GoalEvidence:
    """The online beam-taught reader. :meth:`observe` each frame, :meth:`end_run` at a
    reset; ``p`` is the last frame's evidence."""

    def __init__(self, n_words: int, lower: float = 0.5, horizon: float = 3.0,
                 l2: float = 1e-2, lr: float = 0.5, iters: int = 100, keep: int = 20000,
                 teacher: str = 'horizon', forward=(0,)):
        if teacher not in TEACHERS:
            raise ValueError(f'goal evidence teacher must be one of {TEACHERS}, got '
                             f'{teacher!r}')
        if n_words < 1:
            raise ValueError(f'goal evidence needs a vocabulary, got {n_words} words')
        if not 0.0 <= lower < 1.0:
            raise ValueError(f'goal evidence lower row must be in [0, 1), got {lower}')
        if not horizon > 0:
            raise ValueError(f'goal evidence horizon must be positive, got {horizon}')
        self.n_words, self.lower, self.horizon = int(n_words), float(lower), float(horizon)
        self.l2, self.lr, self.iters, self.keep = float(l2), float(lr), int(iters), int(keep)
        self.w = np.zeros(self.n_words)
        self.b = 0.0
        self.examples = (deque(maxlen=self.keep), deque(maxlen=self.keep))   # neg, pos
        self.teacher, self.forward = teacher, frozenset(int(a) for a in forward)
        self._pending = deque()
        self._sojourn = []                 # approach: the frames driven forward into
        self._beam = False
        self._new = []                     # examples labelled since the last store
        self._k = 0
        self.fits = 0
        self.p = 0.0

    @property
    def ready(self) -> bool:
        """True once the reader has been fitted on both classes."""
        return self.fits > 0

    def features(self, words, v) -> np.ndarray:
        """The distinct word ids seen below the ``lower`` row (ids outside the vocabulary
        are dropped)."""
        words = np.asarray(words, np.int64)
        v = np.asarray(v, float)
        if words.shape != v.shape:
            raise ValueError(f'words {words.shape} and rows v {v.shape} differ in shape')
        q = words[(v > self.lower) & (words >= 0) & (words < self.n_words)]
        return np.unique(q)

    def score(self, idx) -> float:
        """p(the beam breaks within the horizon | these near-floor words)."""
        if not self.ready:
            return 0.0
        z = self.b + float(self.w[idx].sum())
        return float(1.0 / (1.0 + np.exp(-np.clip(z, -50.0, 50.0))))

    def column(self, words, u, v, bins: int) -> int:
        """Which of ``bins`` equal image columns (0 the left) holds most of the positive
        reader weight of the frame's near-floor word instances (below ``lower``); the
        middle one when none has any."""
        words = np.asarray(words, np.int64)
        u, v = np.asarray(u, float), np.asarray(v, float)
        if not words.shape == u.shape == v.shape:
            raise ValueError(f'words {words.shape}, columns u {u.shape} and rows v '
                             f'{v.shape} differ in shape')
        keep = (v > self.lower) & (words >= 0) & (words < self.n_words) & np.isfinite(u)
        col = np.clip((u[keep] * bins).astype(np.int64), 0, bins - 1)
        mass = np.bincount(col, np.maximum(self.w[words[keep]], 0.0), bins)
        return int(np.argmax(mass)) if mass.max(initial=0.0) > 0 else bins // 2

    def observe(self, t: float, words, v, beam: bool, action=None) -> float:
        """Teach with the frame at ``t`` (s), seen under the primitive index ``action``
        (the approach teacher's), and return its evidence ``p``."""
        beam = bool(beam)
        approach = self.teacher == 'approach'
        while self._pending and self._pending[0][0] < t - self.horizon:
            idx = self._pending.popleft()[1]
            if not approach:
                self._label(idx, 0)                                   # no break followed
        if beam:
            if not self._beam:
                broke = self._sojourn + list(self._pending)
                for _, idx in broke:
                    self._label(idx, 1)
                self._sojourn = []
                self._pending.clear()
                if broke:
                    self.fit()
            self._beam = True
            self.p = 0.0
            return self.p
        self._beam = False
        idx = self.features(words, v)
        if approach and action is not None and int(action) in self.forward:
            self._sojourn.append((float(t), idx))
        else:
            self._sojourn_ended(float(t))
            self._pending.append((float(t), idx))
        self.p = self.score(idx)
        return self.p

    def _sojourn_ended(self, t_end):
        """A forward sojourn ended without the beam: its frames more than the horizon
        before its end are negatives (driven on from, the goal not met), the rest
        dropped (their future is unknown)."""
        for tf, idx in self._sojourn:
            if tf < t_end - self.horizon:
                self._label(idx, 0)
        self._sojourn = []

    def _label(self, idx, y):
        self.examples[y].append(idx)
        self._new.append((self._k, y, idx))
        self._k += 1

    def store_rows(self) -> list:
        """The examples labelled since :meth:`stored`, as rows of the model file's
        ``posmdp_evidence`` table: (k, y, the words as int32 bytes)."""
        return [(k, y, np.asarray(idx, '<i4').tobytes()) for k, y, idx in self._new]

    def stored(self):
        self._new.clear()

    def restore(self, rows):
        """The examples of a model file (rows of ``posmdp_evidence`` in order of k), the
        reader refitted on them (from zero: the weights are not kept, they follow from the
        examples)."""
        for k, y, words in rows:
            if y not in (0, 1):
                raise ValueError(f'goal evidence example {k} has label {y}')
            idx = np.frombuffer(words, '<i4').astype(np.int64)
            if len(idx) and (idx.min() < 0 or idx.max() >= self.n_words):
                raise ValueError(f'goal evidence example {k} holds words outside the '
                                 f'{self.n_words}-word vocabulary')
            self.examples[y].append(idx)
            self._k = k + 1
        self.fit()

    def end_run(self):
        """The robot was moved: pending frames are dropped (a forward sojourn ends), the
        reader refitted."""
        if self._sojourn:
            self._sojourn_ended(self._sojourn[-1][0])
        self._pending.clear()
        self._beam = False
        self.fit()

    def fit(self) -> bool:
        """Refit on the examples kept (needs both classes); True when it did. The examples
        are sparse (a frame shows a few dozen of the vocabulary's words below the row), so
        each gradient step costs their total number of words, not examples x vocabulary:
        the same steps as the dense form (:func:`fit_dense`, which the tests hold it to)."""
        neg, pos = self.examples
        if not neg or not pos:
            return False
        rows = list(neg) + list(pos)
        lengths = np.fromiter((len(r) for r in rows), np.int64, len(rows))
        words = np.concatenate(rows) if lengths.sum() else np.zeros(0, np.int64)
        owner = np.repeat(np.arange(len(rows)), lengths)
        y = np.zeros(len(rows))
        y[len(neg):] = 1.0
        weight = np.where(y > 0, 0.5 / len(pos), 0.5 / len(neg))    # balanced, sums to 1
        w, b = self.w.copy(), self.b
        for _ in range(self.iters if self.fits else 3 * self.iters):
            z = np.clip(b + np.bincount(owner, w[words], len(rows)), -50.0, 50.0)
            grad = (1.0 / (1.0 + np.exp(-z)) - y) * weight
            w -= self.lr * (np.bincount(words, grad[owner], self.n_words) + self.l2 * w)
            b -= self.lr * float(grad.sum())
        self.w, self.b = w, b
        self.fits += 1
        return True


class ColourLocaliser:
    """Where in the image the goal is, from the colours the beam teaches (module doc).
    :meth:`observe` each frame, :meth:`end_run` at a reset; :meth:`column` reads one."""

    def __init__(self, horizon: float = 1.5, prior: float = 1.0):
        if not horizon > 0:
            raise ValueError(f'colour localiser horizon must be positive, got {horizon}')
        if not prior > 0:
            raise ValueError(f'colour localiser prior must be positive, got {prior}')
        self.horizon, self.prior = float(horizon), float(prior)
        self.goal = np.zeros(CLASSES)      # pixel shares seen ahead before breaks
        self.seen = np.zeros(CLASSES)      # pixel shares of every clear-beam frame
        self._recent = deque()             # (t, the middle third's shares)
        self._beam = False
        self._clear_since = None           # when the beam last cleared (None: a new run)
        self._changed = False
        self.breaks = 0
        self.classes = None                # the classes the counts are in (None: not yet)
        self._classes_stored = False
        self.refused = 0                   # frames whose colours were in other classes

    def admit(self, classes: str) -> bool:
        """Whether a frame's colours in ``classes`` may be read (module doc): the first
        frame's classes are taken as the counts'; a frame in others is counted in
        ``refused``."""
        if self.classes is None:
            parse_classes(classes)
            self.classes = classes
        if not self.refuses(classes):
            return True
        self.refused += 1
        return False

    def refuses(self, classes: str) -> bool:
        """Whether a frame's colours in ``classes`` would be refused (no count kept)."""
        return self.classes is not None and classes != self.classes

    @property
    def ready(self) -> bool:
        """True once a break has taught some goal colours."""
        return self.goal.sum() > 0

    @staticmethod
    def _checked(colours) -> np.ndarray:
        c = np.asarray(colours, np.float64)
        if c.ndim != 2 or c.shape[1] != CLASSES or c.shape[0] < 1:
            raise ValueError(f'floor colours must be columns x {CLASSES}, got {c.shape}')
        if not np.isfinite(c).all() or (c < 0).any():
            raise ValueError('floor colours must be finite shares, not negative')
        return c

    def observe(self, t: float, colours, beam: bool):
        """Teach with the frame at ``t`` (s): its floor colours (None: the frame had none,
        nothing is learned from it) and the beam."""
        if beam:
            approach = self._clear_since is None or t - self._clear_since >= self.horizon
            if not self._beam and self._recent and approach:
                self.goal += sum(shares for _, shares in self._recent) / len(self._recent)
                self.breaks += 1
                self._changed = True
            self._recent.clear()
            self._beam = True
            return
        if self._beam:
            self._clear_since = float(t)
        self._beam = False
        if colours is None:
            return
        c = self._checked(colours)
        g = c.shape[0]
        self.seen += c.sum(0)
        self._changed = True
        self._recent.append((float(t), c[g // 3: g - g // 3].sum(0)))
        while self._recent and self._recent[0][0] < t - self.horizon:
            self._recent.popleft()

    def weights(self) -> np.ndarray:
        """Each colour class's weight: its lift for the goal, clipped at 0 (module doc)."""
        seen = (self.seen + 1e-9) / (self.seen.sum() + 1e-9 * CLASSES)
        goal = (self.goal + self.prior * seen) / (self.goal.sum() + self.prior)
        return np.maximum(np.log(goal / seen), 0.0)

    def column(self, colours, bins: int) -> int:
        """Which of ``bins`` equal image columns (0 the left) holds most weighted pixels;
        the middle one when none has any."""
        c = self._checked(colours)
        if bins < 1:
            raise ValueError(f'columns must be at least 1, got {bins}')
        g = c.shape[0]
        centre_bin = ((2 * np.arange(g) + 1) * bins) // (2 * g)     # where each centre lies
        mass = np.bincount(centre_bin, c @ self.weights(), bins)
        return int(np.argmax(mass)) if mass.max(initial=0.0) > 0 else bins // 2

    def end_run(self):
        """The robot was moved: the frames ahead of a break not yet seen are dropped, and
        the next break is the new run's first."""
        self._recent.clear()
        self._beam = False
        self._clear_since = None

    def store_rows(self) -> dict:
        """What changed since :meth:`stored`, as {table: rows} of the model file: the
        counts in ``posmdp_colours`` (colour class, goal, seen), the classes they are in
        in ``posmdp_colour_classes`` (one row, 0 and the name)."""
        rows = {}
        if self._changed:
            rows['posmdp_colours'] = [(k, float(self.goal[k]), float(self.seen[k]))
                                      for k in range(CLASSES)]
        if self.classes is not None and not self._classes_stored:
            rows['posmdp_colour_classes'] = [(0, self.classes)]
        return rows

    def stored(self):
        self._changed = False
        self._classes_stored = self.classes is not None

    def restore(self, rows, classes=()):
        """The counts of a model file (rows of ``posmdp_colours``) and the classes they
        are in (rows of ``posmdp_colour_classes``). A file written before the classes were
        kept holds counts and no classes: they were learned in RAW_COLOUR_CLASSES, the
        perception node's only classes until 2026-12-25, and are taken to be in them."""
        if rows and not classes:
            self.classes, self._classes_stored = RAW_COLOUR_CLASSES, False
        for _, name in classes:
            try:
                parse_classes(name)
            except ValueError as exc:
                raise ValueError(f'colour localiser classes: {exc}') from None
            self.classes, self._classes_stored = name, True
        for k, goal, seen in rows:
            if not 0 <= k < CLASSES:
                raise ValueError(f'colour localiser row {k} is not a colour class (0 to '
                                 f'{CLASSES - 1})')
            if not (np.isfinite(goal) and np.isfinite(seen) and goal >= 0 and seen >= 0):
                raise ValueError(f'colour localiser row {k} holds counts {goal}, {seen}')
            self.goal[k], self.seen[k] = goal, seen


def fit_dense(examples, n_words, w, b, steps, lr=0.5, l2=1e-2):
    """The reference of :meth:`GoalEvidence.fit`: the same gradient steps on the dense
    examples x vocabulary matrix. Returns (w, b)."""
    neg, pos = examples
    rows = list(neg) + list(pos)
    x = np.zeros((len(rows), n_words))
    for i, idx in enumerate(rows):
        x[i, idx] = 1.0
    y = np.zeros(len(rows))
    y[len(neg):] = 1.0
    weight = np.where(y > 0, 0.5 / len(pos), 0.5 / len(neg))
    w, b = np.array(w, float), float(b)
    for _ in range(steps):
        grad = (1.0 / (1.0 + np.exp(-np.clip(x @ w + b, -50.0, 50.0))) - y) * weight
        w -= lr * (x.T @ grad + l2 * w)
        b -= lr * float(grad.sum())
    return w, b
