"""The SITL test harness's port bookkeeping."""

from mavpilot import sitl_harness as H


def test_instances_handed_out_are_not_given_twice_until_released():
    a = H.free_instance()
    b = H.free_instance()  # nothing is bound on a's ports yet: they still look free
    team = H.free_instance(count=3)
    try:
        assert len({a, b}) == 2
        assert not {a, b} & set(range(team, team + 3))
    finally:
        H.release_instance(a)
        H.release_instance(b)
        H.release_instance(team, 3)
    assert H.free_instance() == min(a, b, team)  # released: the first free one again
    H.release_instance(min(a, b, team))
