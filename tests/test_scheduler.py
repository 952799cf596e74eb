"""RateDivider and Scheduler run on simulation time only."""

from mavpilot.scheduler import RateDivider, Scheduler


def _count_due(div, base_hz, seconds):
    n = 0
    for k in range(int(base_hz * seconds)):
        t_us = int(round(k * 1e6 / base_hz))
        n += div.due(t_us)
    return n


def test_5hz_in_30hz_base_runs_exactly_every_sixth_tick():
    div = RateDivider(5)
    runs = [k for k in range(60) if div.due(int(round(k * 1e6 / 30)))]
    assert runs == list(range(0, 60, 6))


def test_30hz_loop_on_non_integer_us_period_does_not_drift():
    assert _count_due(RateDivider(30), 30, 100) == 3000


def test_time_jump_resynchronises_instead_of_bursting():
    div = RateDivider(10)
    assert div.due(0)
    assert div.due(10_000_000)  # 10 s gap
    assert not div.due(10_050_000)
    assert div.due(10_100_000)


def test_scheduler_runs_tasks_at_their_rates_in_order():
    calls = []
    s = Scheduler()
    s.add("inner", 30, lambda t: calls.append("inner"))
    s.add("outer", 5, lambda t: calls.append("outer"))
    for k in range(30):
        s.tick(int(round(k * 1e6 / 30)))
    assert calls.count("inner") == 30 and calls.count("outer") == 5
    assert calls[:2] == ["inner", "outer"]
    assert s.rates() == {"inner": 30.0, "outer": 5.0}
