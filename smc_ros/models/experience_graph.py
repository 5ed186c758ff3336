"""The experience graph of the generative SMDP (thesis Ch.4; docs/algorithms.md sections 1, 3).

States are generated online from the observation o = (v, x, y, h): v whether a coloured
component is in view, (x, y) the largest component's normalised image centroid, h the IR
beam. Each state keeps the prototype it was created with (fixed, as RatSLAM experiences
are). A new observation is matched only against states with the same (v, h): with v = 0
there is one state per h; otherwise the nearest prototype within its radius is the
current state, and a farther observation creates a new one. A prototype's radius is
``r_state`` unless it was made with its own (:meth:`ExperienceGraph.state_for`'s ``r``:
the Ch.5 components' radius grows with the region's size, docs/algorithms.md section 9).

Links l(s, a, s') carry the traversal count n and the mean transition time y (running mean
of the sojourn durations tau). N(s, a) = sum over s' of n(s, a, s'), and the transition
estimate is the maximum-likelihood T(s'|s, a) = n(s, a, s') / N(s, a), with no prior.

Link statistics live in growable numpy arrays (src, act, dst, n, y) so that value iteration
reads them without a Python loop.
"""

from dataclasses import dataclass, field
import math

import numpy as np


@dataclass(frozen=True)
class Prototype:
    """A state's prototype observation: (v, x, y, h); x, y are NaN when v = 0. ``r`` is
    its matching radius, NaN for the graph's ``r_state`` (not part of equality: two
    prototypes of one observation are equal whatever their radii)."""

    v: int
    x: float
    y: float
    h: int
    r: float = field(default=math.nan, compare=False)


class ExperienceGraph:
    def __init__(self, actions, r_state: float = 0.05):
        if not actions:
            raise ValueError('the graph needs at least one action')
        if not (0.0 < r_state < 2.0):
            raise ValueError(f'r_state must be in (0, 2) (normalised image units), got {r_state}')
        self.actions = tuple(actions)
        self.r_state = float(r_state)
        self.prototypes = []
        self._xy = np.zeros((16, 2))
        self._vh = np.zeros((16, 2), dtype=np.int8)
        self._r2 = np.zeros(16)       # squared matching radius of each prototype
        self._link_index = {}
        self._cap = 64
        self.src = np.zeros(self._cap, np.int64)
        self.act = np.zeros(self._cap, np.int64)
        self.dst = np.zeros(self._cap, np.int64)
        self.n = np.zeros(self._cap, np.int64)
        self.y = np.zeros(self._cap, np.float64)
        self.num_links = 0
        self.version = 0          # bumped on every change (planners warm-start on it)

    # --- states ----------------------------------------------------------------------------

    @property
    def num_states(self) -> int:
        return len(self.prototypes)

    def add_state(self, proto: Prototype) -> int:
        s = len(self.prototypes)
        if s == len(self._xy):
            self._xy = np.concatenate([self._xy, np.zeros_like(self._xy)])
            self._vh = np.concatenate([self._vh, np.zeros_like(self._vh)])
            self._r2 = np.concatenate([self._r2, np.zeros_like(self._r2)])
        self.prototypes.append(proto)
        self._xy[s] = (proto.x, proto.y)
        self._vh[s] = (proto.v, proto.h)
        self._r2[s] = (self.r_state if math.isnan(proto.r) else proto.r) ** 2
        self.version += 1
        return s

    def match(self, v: int, x: float, y: float, h: int):
        """The state for observation (v, x, y, h), or None if a new one must be made."""
        m = self.num_states
        if m == 0:
            return None
        same = (self._vh[:m, 0] == v) & (self._vh[:m, 1] == h)
        idx = np.flatnonzero(same)
        if idx.size == 0:
            return None
        if not v:
            return int(idx[0])
        d2 = (self._xy[idx, 0] - x) ** 2 + (self._xy[idx, 1] - y) ** 2
        d2[d2 > self._r2[idx]] = np.inf       # outside that prototype's own radius
        k = int(np.argmin(d2))
        return int(idx[k]) if d2[k] < np.inf else None

    def state_for(self, v: int, x: float, y: float, h: int, r=None) -> tuple:
        """(state, created): the matching state, or a new one with this prototype (whose
        radius is ``r``, or the graph's ``r_state`` when None)."""
        v, h = int(bool(v)), int(bool(h))
        if v and not (math.isfinite(x) and math.isfinite(y)):
            raise ValueError(f'a visible component needs a finite position, got ({x}, {y})')
        s = self.match(v, x, y, h)
        if s is not None:
            return s, False
        if not v:
            r = None                              # only a visible state has a position
        elif r is not None and not (math.isfinite(r) and r > 0.0):
            raise ValueError(f'a state radius must be finite and positive, got {r}')
        return self.add_state(Prototype(v, float(x) if v else math.nan,
                                        float(y) if v else math.nan, h,
                                        math.nan if r is None else float(r))), True

    # --- links -----------------------------------------------------------------------------

    def record(self, s: int, a: int, s2: int, tau: float) -> int:
        """One traversal s --a--> s2 lasting tau seconds: n += 1, y += (tau - y) / n."""
        if not (0 <= s < self.num_states and 0 <= s2 < self.num_states):
            raise ValueError(f'unknown state in link ({s}, {a}, {s2})')
        if not (0 <= a < len(self.actions)):
            raise ValueError(f'unknown action index {a}')
        if not (math.isfinite(tau) and tau >= 0.0):
            raise ValueError(f'transition time must be finite and >= 0, got {tau}')
        i = self._link_index.get((s, a, s2))
        if i is None:
            i = self._new_link(s, a, s2)
        self.n[i] += 1
        self.y[i] += (tau - self.y[i]) / self.n[i]
        self.version += 1
        return i

    def set_link(self, s: int, a: int, s2: int, n: int, y: float) -> int:
        """Load a link's statistics as they are (used when opening a stored model)."""
        i = self._link_index.get((s, a, s2))
        if i is None:
            i = self._new_link(s, a, s2)
        self.n[i], self.y[i] = n, y
        self.version += 1
        return i

    def _new_link(self, s, a, s2) -> int:
        i = self.num_links
        if i == self._cap:
            self._cap *= 2
            for name in ('src', 'act', 'dst', 'n', 'y'):
                old = getattr(self, name)
                new = np.zeros(self._cap, old.dtype)
                new[:i] = old[:i]
                setattr(self, name, new)
        self.src[i], self.act[i], self.dst[i] = s, a, s2
        self._link_index[(s, a, s2)] = i
        self.num_links += 1
        return i

    def link(self, s: int, a: int, s2: int):
        """(n, y) of a link, or None."""
        i = self._link_index.get((s, a, s2))
        return None if i is None else (int(self.n[i]), float(self.y[i]))

    def links(self):
        """Views of the link arrays (src, act, dst, n, y) up to the number of links."""
        k = self.num_links
        return self.src[:k], self.act[:k], self.dst[:k], self.n[:k], self.y[:k]

    def counts(self) -> np.ndarray:
        """N(s, a) as an S x A array."""
        src, act, _, n, _ = self.links()
        a = len(self.actions)
        return np.bincount(src * a + act, weights=n, minlength=self.num_states * a) \
            .reshape(self.num_states, a)

    def transition(self, s: int, a: int) -> dict:
        """T(. | s, a) = n / N as {s': probability}; empty when (s, a) was never tried."""
        src, act, dst, n, _ = self.links()
        sel = (src == s) & (act == a)
        total = n[sel].sum()
        return {int(d): float(c) / total for d, c in zip(dst[sel], n[sel])} if total else {}

    def prototype_arrays(self):
        """(v, x, y, h) arrays over all states."""
        m = self.num_states
        return (self._vh[:m, 0].astype(int), self._xy[:m, 0].copy(), self._xy[:m, 1].copy(),
                self._vh[:m, 1].astype(int))


def layout(graph: ExperienceGraph) -> np.ndarray:
    """Positions (S x 3, metres) to draw the graph: each state where its marker appears.

    A state with the marker in view sits at its prototype's image position on a 2 m x 1.5 m
    plane seen from above (image top = far, image left = left: x = 1.5 (1 - y_img),
    y = 1 - 2 x_img); states with the beam broken are lifted 0.3 m; states without the
    marker in view stand in a row behind the plane (x = -0.5).
    """
    v, x, y, h = graph.prototype_arrays()
    pos = np.zeros((graph.num_states, 3))
    seen = v == 1
    placed = seen & np.isfinite(x) & np.isfinite(y)
    pos[placed, 0] = 1.5 * (1.0 - y[placed])
    pos[placed, 1] = 1.0 - 2.0 * x[placed]
    # states with no single image position (appearance or joint states): a grid of rows of
    # 20 in the plane, in the order they were made
    k = np.arange(int((seen & ~placed).sum()))
    pos[seen & ~placed, 0] = 1.5 - 0.1 * (k // 20)
    pos[seen & ~placed, 1] = 1.0 - 0.1 * (k % 20)
    pos[~seen, 0] = -0.5
    pos[~seen, 1] = np.where(h[~seen] == 1, -0.3, 0.3)
    pos[:, 2] = 0.3 * h
    return pos
