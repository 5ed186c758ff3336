"""Semi-Markov value iteration on the experience graph, and goal condition functions.

With discount gamma per second and the link's mean transition time y as the duration
(docs/algorithms.md section 4: E[gamma^tau] ~ gamma^y), for every state s and action a

    Q(s, a) = sum_s' T(s'|s, a) * gamma^y(s,a,s') * [ R(s') + (1 - terminal(s')) * V(s') ]
    V(s)    = max_a Q(s, a)       (V(s) = 0 for a terminal state: the episode ended there)

with T = n / N. ``epoch_cost`` (seconds, default 0) is charged on every link on top of its
duration, so the discount is gamma^(y + epoch_cost): a decision costs time in itself. With
it, a chain of many short transitions (the robot dithering left and right across the
boundary of two image-position states, each hop 0.1 s) no longer looks nearly free against
one long purposeful one (driving forward for seconds); the same idea as the deliberation
cost of options (Harb et al., AAAI 2018). It is a choice of ours, not the thesis's: see
``LearnerConfig.epoch_cost``. An (s, a) never tried has no links; it gets the optimistic value
``q_untried`` *inside* the iteration, so optimism propagates to the states that lead to
untried actions (the kinematic prototype found this clearly better than optimism in the
current state only, docs/algorithms.md section 4).

Stopping rule: sweep (synchronous Bellman backups) until max |V_new - V| < ``tol`` or
``max_sweeps``; the result says which. Warm start: pass the previous V (new states start
at 0).

Goals (:class:`Goal`) are predicates on state prototypes from configuration:
``beam`` (G(s) = [h = 1], Ch.4 study 1, terminal, reward ``reward``), ``marker_at``
(visible and within ``radius`` of image position (x, y), study 2, terminal), and ``avoid``
(non-terminal penalties: ``reward`` for entering a state with the marker in view and again
for one with the beam broken, study 3).
"""

from dataclasses import dataclass
import math

import numpy as np

from ..config import spec, validate_fields

GOAL_KINDS = ('beam', 'marker_at', 'avoid')


@dataclass(frozen=True)
class Goal:
    kind: str = spec('beam', 'goal condition', choices=GOAL_KINDS)
    x: float = spec(0.5, 'marker_at: target image x (0 left .. 1 right)', 0.0, 1.0)
    y: float = spec(0.85, 'marker_at: target image y (0 top .. 1 bottom)', 0.0, 1.0)
    radius: float = spec(0.12, 'marker_at: accepted distance from (x, y)', 0.0, 2.0)
    reward: float = spec(1.0, 'reward on entering a goal state (avoid: the penalty, < 0)',
                         -100.0, 100.0)

    def __post_init__(self):
        validate_fields(self)
        if self.kind == 'avoid' and self.reward >= 0:
            raise ValueError(f'an avoid goal needs a negative reward, got {self.reward}')
        if self.kind != 'avoid' and self.reward <= 0:
            raise ValueError(f'a {self.kind} goal needs a positive reward, got {self.reward}')

    @property
    def terminal(self) -> bool:
        return self.kind != 'avoid'

    def rewards(self, v, x, y, h):
        """(R, terminal) arrays over states from their prototype arrays."""
        v, h = np.asarray(v, bool), np.asarray(h, bool)
        if self.kind == 'beam':
            g = h
        elif self.kind == 'marker_at':
            with np.errstate(invalid='ignore'):
                g = v & ((np.asarray(x) - self.x) ** 2 + (np.asarray(y) - self.y) ** 2
                         <= self.radius ** 2)
        else:
            r = self.reward * v.astype(float) + self.reward * h.astype(float)
            return r, np.zeros(len(v), bool)
        return self.reward * g.astype(float), g.copy()

    def reached(self, v, x, y, h) -> bool:
        """G for one observation or prototype (always False for an avoid objective)."""
        if not self.terminal:
            return False
        r, g = self.rewards([v], [x if v else math.nan], [y if v else math.nan], [h])
        return bool(g[0])


@dataclass
class Plan:
    V: np.ndarray
    Q: np.ndarray
    sweeps: int
    residual: float
    converged: bool


def _prepare(src, act, dst, n, y, num_states, num_actions, R, terminal, gamma, tol,
             max_sweeps, epoch_cost):
    if not (0.0 < gamma < 1.0):
        raise ValueError(f'gamma must be in (0, 1), got {gamma}')
    if not (math.isfinite(epoch_cost) and epoch_cost >= 0.0):
        raise ValueError(f'epoch_cost must be finite and >= 0, got {epoch_cost}')
    if tol <= 0 or max_sweeps < 1:
        raise ValueError(f'need tol > 0 and max_sweeps >= 1, got {tol}, {max_sweeps}')
    src, act, dst = (np.asarray(a, np.int64) for a in (src, act, dst))
    n, y = np.asarray(n, np.float64), np.asarray(y, np.float64)
    if not (len(src) == len(act) == len(dst) == len(n) == len(y)):
        raise ValueError('link arrays must have the same length')
    R, terminal = np.asarray(R, np.float64), np.asarray(terminal, bool)
    if R.shape != (num_states,) or terminal.shape != (num_states,):
        raise ValueError(f'R and terminal need shape ({num_states},), got {R.shape}, '
                         f'{terminal.shape}')
    if not np.isfinite(R).all():
        raise ValueError('rewards must be finite')
    if len(src):
        if src.min() < 0 or src.max() >= num_states or dst.min() < 0 or \
                dst.max() >= num_states:
            raise ValueError('a link names a state outside 0..num_states-1')
        if act.min() < 0 or act.max() >= num_actions:
            raise ValueError('a link names an action outside 0..num_actions-1')
        if (n <= 0).any() or not np.isfinite(y).all() or (y < 0).any():
            raise ValueError('links need n > 0 and finite y >= 0')
    key = src * num_actions + act
    N = np.bincount(key, weights=n, minlength=num_states * num_actions)
    untried = (N == 0).reshape(num_states, num_actions)
    w = n / np.where(N[key] > 0, N[key], 1.0) * np.power(gamma, y + epoch_cost)
    cont = (~terminal).astype(np.float64)
    return key, dst, w, R, terminal, cont, untried


def _start(V0, num_states, terminal):
    V = np.zeros(num_states)
    if V0 is not None:
        k = min(len(V0), num_states)
        V[:k] = V0[:k]
    V[terminal] = 0.0
    return V


def value_iteration(src, act, dst, n, y, num_states, num_actions, R, terminal, gamma,
                    q_untried=0.5, V0=None, tol=1e-4, max_sweeps=500, epoch_cost=0.0) -> Plan:
    """Solve the SMDP given as link arrays (module doc); the sweeps run in C
    (``smc_ros._planner``), equal to :func:`value_iteration_numpy`."""
    from . import _planner
    key, dst, w, R, terminal, cont, untried = _prepare(
        src, act, dst, n, y, num_states, num_actions, R, terminal, gamma, tol, max_sweeps,
        epoch_cost)
    V = _start(V0, num_states, terminal)
    Q = np.empty((num_states, num_actions))
    sweeps, residual = _planner.sweeps(key, dst, w, R, cont,
                                       np.ascontiguousarray(untried, np.uint8),
                                       float(q_untried), V, Q, num_actions, float(tol),
                                       int(max_sweeps))
    return Plan(V=V, Q=Q, sweeps=sweeps, residual=residual, converged=residual < tol)


def value_iteration_numpy(src, act, dst, n, y, num_states, num_actions, R, terminal, gamma,
                          q_untried=0.5, V0=None, tol=1e-4, max_sweeps=500,
                          epoch_cost=0.0) -> Plan:
    """The numpy reference of :func:`value_iteration`."""
    key, dst, w, R, terminal, cont, untried = _prepare(
        src, act, dst, n, y, num_states, num_actions, R, terminal, gamma, tol, max_sweeps,
        epoch_cost)
    V = _start(V0, num_states, terminal)
    residual, sweeps = math.inf, 0
    Q = np.full((num_states, num_actions), float(q_untried))
    while sweeps < max_sweeps:
        backup = R[dst] + cont[dst] * V[dst]
        Q = np.bincount(key, weights=w * backup, minlength=num_states * num_actions) \
            .reshape(num_states, num_actions)
        Q[untried] = q_untried
        V_new = Q.max(axis=1)
        V_new[terminal] = 0.0
        residual = float(np.abs(V_new - V).max()) if num_states else 0.0
        V = V_new
        sweeps += 1
        if residual < tol:
            break
    return Plan(V=V, Q=Q, sweeps=sweeps, residual=residual, converged=residual < tol)
