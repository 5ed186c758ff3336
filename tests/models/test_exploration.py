"""Model-free exploration, the input watchdog and the motor-primitive configuration."""

import itertools

import pytest

from smc_ros.models.actions import primitives_from_lists
from smc_ros.models.exploration import ExplorerConfig, HoldRandomPrimitive, InputWatchdog


def test_exploration_holds_each_primitive_then_switches_reproducibly():
    prims = ExplorerConfig().primitives()
    def trace(seed):
        pol = HoldRandomPrimitive(prims, 1.0, 2.0, seed)
        return [pol.act(t * 0.1).name for t in range(300)]
    a, b = trace(4), trace(4)
    assert a == b and a != trace(5)
    runs = [len(list(g)) for _, g in itertools.groupby(a)]
    assert set(a) == {p.name for p in prims}
    # consecutive holds of the same primitive may merge; a single hold lasts 1-2 s
    assert min(runs[:-1]) >= 10


def test_watchdog_reports_stale_inputs():
    wd = InputWatchdog(('observation', 'ir_bump'), 1.0)
    assert wd.stale(0.0) == ['observation', 'ir_bump']
    wd.seen('observation', 0.0)
    wd.seen('ir_bump', 0.5)
    assert wd.stale(0.9) == []
    assert wd.stale(1.2) == ['observation']


def test_primitive_lists_are_checked():
    with pytest.raises(ValueError, match='same length'):
        primitives_from_lists(['a', 'b'], [0.1], [0.0, 0.0])
    with pytest.raises(ValueError, match='unique'):
        primitives_from_lists(['a', 'a'], [0.1, 0.1], [0.0, 0.0])
    with pytest.raises(ValueError, match='hold_min'):
        ExplorerConfig(hold_min=3.0, hold_max=1.0)
    with pytest.raises(ValueError, match='primitive_v must be in'):
        ExplorerConfig(primitive_v=(0.1, 9.0, 0.0, 0.0))


def test_going_stale_interrupts_the_epoch_once_and_fresh_inputs_do_not():
    from smc_ros.models.exploration import StaleGate

    class Agent:
        interrupts = 0

        def interrupt(self):
            self.interrupts += 1

    agent = Agent()
    dog = InputWatchdog(('observation', 'ir_bump'), timeout=1.0)
    gate = StaleGate(dog, agent)
    assert gate.check(0.0) == (['observation', 'ir_bump'], True)   # never heard: stale
    assert agent.interrupts == 1
    dog.seen('observation', 0.5)
    dog.seen('ir_bump', 0.5)
    assert gate.check(1.0) == ([], True) and agent.interrupts == 1
    assert gate.check(1.2) == ([], False)
    dog.seen('observation', 2.0)
    assert gate.check(2.0) == (['ir_bump'], True) and agent.interrupts == 2
    assert gate.check(2.1) == (['ir_bump'], False) and agent.interrupts == 2
