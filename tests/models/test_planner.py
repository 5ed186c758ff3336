"""Semi-Markov value iteration pinned on small SMDPs solved by hand."""

import numpy as np
import pytest

from smc_ros.models.planner import Goal, value_iteration

G = 0.9


def vi(links, S, A, goal_states=(), R=None, terminal=None, **kw):
    src, act, dst, n, y = (np.array(c) for c in zip(*links)) if links else ([],) * 5
    if R is None:
        R = np.zeros(S)
        R[list(goal_states)] = 1.0
    if terminal is None:
        terminal = np.zeros(S, bool)
        terminal[list(goal_states)] = True
    kw.setdefault('q_untried', 0.0)
    return value_iteration(src, act, dst, n, y, S, A, R, terminal, G, **kw)


def test_one_link_to_the_goal_is_discounted_by_its_duration():
    p = vi([(0, 0, 1, 1, 2.0)], S=2, A=2, goal_states=[1])
    assert p.V[0] == pytest.approx(G ** 2)       # 0.81
    assert p.V[1] == 0.0 and p.converged


def test_branching_link_counts_weight_the_outcomes():
    # s0 -a0-> s1 (goal) 3 times in 1 s, -> s2 once in 4 s; s2 -a0-> s1 in 1 s
    p = vi([(0, 0, 1, 3, 1.0), (0, 0, 2, 1, 4.0), (2, 0, 1, 1, 1.0)], S=3, A=1,
           goal_states=[1])
    assert p.V[2] == pytest.approx(0.9)
    assert p.V[0] == pytest.approx(0.75 * 0.9 + 0.25 * 0.9 ** 4 * 0.9)


def test_a_fast_gamble_beats_a_slow_sure_thing_when_it_should():
    # a0: goal surely, 5 s. a1: goal in 1 s half the time, else back to s0 in 1 s.
    # V = max(0.9^5, 0.45 + 0.45 V) = 0.45 / 0.55
    p = vi([(0, 0, 1, 1, 5.0), (0, 1, 1, 1, 1.0), (0, 1, 0, 1, 1.0)], S=2, A=2,
           goal_states=[1], tol=1e-10, max_sweeps=10000)
    assert p.V[0] == pytest.approx(0.45 / 0.55, abs=1e-8)
    assert int(np.argmax(p.Q[0])) == 1
    assert p.Q[0, 0] == pytest.approx(0.9 ** 5)


def test_an_epoch_cost_charges_each_decision_so_one_long_link_can_beat_two_short_ones():
    # a0: straight to the goal in 3 s. a1: to s1 in 1 s, then s1 -a0-> goal in 1.5 s.
    links = [(0, 0, 2, 1, 3.0), (0, 1, 1, 1, 1.0), (1, 0, 2, 1, 1.5)]
    free = vi(links, S=3, A=2, goal_states=[2], tol=1e-12)
    assert int(np.argmax(free.Q[0])) == 1 and free.V[0] == pytest.approx(G ** 2.5)
    costly = vi(links, S=3, A=2, goal_states=[2], tol=1e-12, epoch_cost=1.0)
    assert int(np.argmax(costly.Q[0])) == 0
    assert costly.Q[0, 0] == pytest.approx(G ** 4.0)          # one epoch: 3 s + 1 s
    assert costly.Q[0, 1] == pytest.approx(G ** 4.5)          # two epochs: 2.5 s + 2 s


def test_untried_actions_are_optimistic_and_the_optimism_propagates():
    p = vi([(0, 0, 1, 1, 1.0)], S=2, A=2, q_untried=0.5)
    assert p.Q[1].tolist() == [0.5, 0.5]         # s1: nothing tried
    assert p.Q[0, 0] == pytest.approx(0.9 * 0.5)  # through the iteration
    assert p.Q[0, 1] == 0.5


def test_avoidance_is_non_terminal_and_prefers_the_safe_loop():
    goal = Goal('avoid', reward=-1.0)
    R, terminal = goal.rewards([0, 1], [np.nan, 0.5], [np.nan, 0.5], [0, 0])
    assert R.tolist() == [0.0, -1.0] and not terminal.any()
    p = vi([(0, 0, 1, 1, 1.0), (1, 0, 0, 1, 1.0), (0, 1, 0, 1, 1.0)], S=2, A=2, R=R,
           terminal=terminal, tol=1e-10, max_sweeps=10000)
    assert int(np.argmax(p.Q[0])) == 1 and p.V[0] == pytest.approx(0.0, abs=1e-8)
    assert p.V[1] == pytest.approx(0.9 * 0.0, abs=1e-8)
    assert p.Q[0, 0] == pytest.approx(0.9 * (-1.0 + p.V[1]))


def test_stopping_rule_and_warm_start():
    links = [(0, 0, 1, 1, 1.0), (1, 0, 0, 1, 1.0), (1, 1, 2, 1, 1.0)]
    cold = vi(links, S=3, A=2, goal_states=[2], tol=1e-9, max_sweeps=1000)
    warm = vi(links, S=3, A=2, goal_states=[2], tol=1e-9, V0=cold.V)
    assert warm.sweeps == 1 and np.allclose(warm.V, cold.V)
    capped = vi(links, S=3, A=2, goal_states=[2], tol=1e-12, max_sweeps=1)
    assert capped.sweeps == 1 and not capped.converged


@pytest.mark.parametrize('kwargs, message', [
    ({'gamma': 1.0}, 'gamma must be in'),
    ({'y': [-1.0]}, 'finite y >= 0'),
    ({'dst': [5]}, 'outside 0..num_states-1'),
    ({'n': [0]}, 'n > 0'),
    ({'epoch_cost': -0.5}, 'epoch_cost must be finite and >= 0'),
    ({'epoch_cost': float('nan')}, 'epoch_cost must be finite and >= 0'),
])
def test_bad_inputs_are_refused(kwargs, message):
    args = dict(src=[0], act=[0], dst=[1], n=[1], y=[1.0], num_states=2, num_actions=1,
                R=np.zeros(2), terminal=np.zeros(2, bool), gamma=0.9)
    args.update(kwargs)
    with pytest.raises(ValueError, match=message):
        value_iteration(**args)


def test_goal_conditions():
    beam = Goal('beam')
    assert beam.reached(0, np.nan, np.nan, 1) and not beam.reached(1, 0.5, 0.5, 0)
    pre = Goal('marker_at', x=0.5, y=0.85, radius=0.1)
    assert pre.reached(1, 0.52, 0.9, 0) and not pre.reached(1, 0.2, 0.9, 0)
    assert not pre.reached(0, np.nan, np.nan, 0)
    assert not Goal('avoid', reward=-1).reached(1, 0.5, 0.5, 1)
    with pytest.raises(ValueError, match='negative reward'):
        Goal('avoid', reward=1.0)
    with pytest.raises(ValueError, match='kind must be one of'):
        Goal('fly')


@pytest.mark.parametrize('seed', range(4))
def test_c_value_iteration_equals_the_numpy_reference(seed):
    from smc_ros.models.planner import value_iteration_numpy
    rng = np.random.default_rng(seed)
    S, A, L = int(rng.integers(2, 300)), int(rng.integers(1, 6)), int(rng.integers(0, 2000))
    src, dst = rng.integers(0, S, L), rng.integers(0, S, L)
    act = rng.integers(0, A, L)
    n, y = rng.integers(1, 9, L), rng.uniform(0, 8, L)
    R = np.where(rng.random(S) < 0.05, 1.0, 0.0) - np.where(rng.random(S) < 0.05, 0.5, 0.0)
    terminal = rng.random(S) < 0.05
    V0 = rng.uniform(-1, 1, S) if seed % 2 else None
    for max_sweeps in (1, 7, 1000):
        args = (src, act, dst, n, y, S, A, R, terminal, 0.95)
        kw = dict(q_untried=0.3, V0=V0, tol=1e-7, max_sweeps=max_sweeps)
        c, ref = value_iteration(*args, **kw), value_iteration_numpy(*args, **kw)
        assert c.sweeps == ref.sweeps and c.converged == ref.converged
        np.testing.assert_allclose(c.V, ref.V, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(c.Q, ref.Q, rtol=1e-12, atol=1e-15)


def _textbook_value_iteration(links, S, A, R, terminal, gamma, q_untried, epoch_cost, tol):
    """The module docstring's equation, written out with dicts (shares nothing with the
    planner): Q(s,a) = sum_s' n/N gamma^(y+c) [R(s') + (1 - terminal(s')) V(s')]."""
    out = {}
    for s, a, s2, n, y in links:
        out.setdefault((s, a), []).append((s2, n, y))
    V = [0.0] * S
    while True:
        Q = [[0.0] * A for _ in range(S)]
        for s in range(S):
            for a in range(A):
                if (s, a) not in out:
                    Q[s][a] = q_untried
                    continue
                N = sum(n for _, n, _ in out[(s, a)])
                Q[s][a] = sum(n / N * gamma ** (y + epoch_cost) *
                              (R[s2] + (0.0 if terminal[s2] else V[s2]))
                              for s2, n, y in out[(s, a)])
        V2 = [0.0 if terminal[s] else max(Q[s]) for s in range(S)]
        if max(abs(a - b) for a, b in zip(V, V2)) < tol:
            return np.array(V2), np.array(Q)
        V = V2


@pytest.mark.parametrize('seed', range(3))
def test_value_iteration_equals_a_textbook_implementation_with_an_epoch_cost(seed):
    rng = np.random.default_rng(100 + seed)
    S, A, L = 12, 3, 40
    src, dst, act = rng.integers(0, S, L), rng.integers(0, S, L), rng.integers(0, A, L)
    n, y = rng.integers(1, 5, L), rng.uniform(0.1, 5, L)
    R = np.where(rng.random(S) < 0.2, 1.0, 0.0)
    terminal = R > 0
    links = list(zip(src.tolist(), act.tolist(), dst.tolist(), n.tolist(), y.tolist()))
    V_ref, Q_ref = _textbook_value_iteration(links, S, A, R, terminal, 0.9, 0.4, 0.7, 1e-12)
    plan = value_iteration(src, act, dst, n, y, S, A, R, terminal, 0.9, q_untried=0.4,
                           tol=1e-12, max_sweeps=10000, epoch_cost=0.7)
    assert plan.converged
    np.testing.assert_allclose(plan.V, V_ref, atol=1e-10)
    live = ~terminal
    np.testing.assert_allclose(plan.Q[live], Q_ref[live], atol=1e-10)


def test_c_sweeps_refuse_buffers_of_the_wrong_element_type():
    from smc_ros.models import _planner
    ns, na = 2, 1
    key, dst = np.zeros(1, np.int64), np.zeros(1, np.int64)
    w, R, cont = np.zeros(1), np.zeros(ns), np.ones(ns)
    untried = np.zeros(ns * na, np.uint8)
    V, Q = np.zeros(ns), np.zeros(ns * na)
    # float64 keys have the same size as int64 ones: the format tells them apart
    with pytest.raises(TypeError, match="key has element format 'd'"):
        _planner.sweeps(key.astype(float), dst, w, R, cont, untried, 0.5, V, Q, na, 1e-4, 10)
    with pytest.raises(TypeError, match='format'):
        _planner.sweeps(key, dst, w.astype('>f8'), R, cont, untried, 0.5, V, Q, na, 1e-4, 10)
    sweeps, _ = _planner.sweeps(key, dst, w, R, cont, untried, 0.5, V, Q, na, 1e-4, 10)
    assert sweeps >= 1
