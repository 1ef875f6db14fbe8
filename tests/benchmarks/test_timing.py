"""Timed repetitions and interleaved rounds, on a fake clock."""
import pytest

from projects.bevscope.benchmarks import timing


@pytest.fixture
def fake_clock(monkeypatch):
    """The wall clock replaced by one that reads the next of ``ticks``."""
    ticks = []
    monkeypatch.setitem(timing.CLOCKS, 'wall', lambda: ticks.pop(0))
    return ticks


def test_rounds_alternate_their_order():
    assert list(timing.round_orders(4)) == [(0, 1), (1, 0), (0, 1), (1, 0)]
    assert list(timing.round_orders(0)) == []


def test_timed_skips_the_warm_up_and_takes_the_median(fake_clock):
    calls = []
    # three timed runs of 1, 5 and 2 s; the warm-up reads no clock
    fake_clock += [0.0, 1.0, 10.0, 15.0, 20.0, 22.0]
    assert timing.timed(lambda: calls.append(1), 3, 'cpu') == 2.0
    assert len(calls) == 4 and not fake_clock


def test_pair_is_timed_interleaved():
    calls = []
    a, b = timing.timed_pair(lambda: calls.append('a'),
                             lambda: calls.append('b'), 3, 'cpu')
    # one warm-up each, then rounds a b / b a / a b
    assert calls == ['a', 'b', 'a', 'b', 'b', 'a', 'a', 'b']
    assert a >= 0 and b >= 0


def test_pair_gives_each_step_its_own_times(fake_clock):
    """Rounds a b / b a: a takes 1 s and 3 s, b 2 s and 6 s."""
    fake_clock += [0.0, 1.0, 1.0, 3.0, 3.0, 9.0, 9.0, 12.0]
    assert timing.timed_pair(lambda: None, lambda: None, 2,
                             'cpu') == (2.0, 4.0)


def test_the_cpu_clock_is_the_process_time():
    import time
    assert timing.CLOCKS['cpu'] is time.process_time
    assert timing.CLOCKS['wall'] is time.perf_counter
