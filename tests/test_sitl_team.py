"""Team specs: line teams, team files, their errors, and the host split."""

import math

import pytest

from mavpilot.navigation.geodesy import DEFAULT_HOME, lla_to_ned
from mavpilot.sitl_team import (TeamError, TeamMember, line_team, load_team, parse_team,
                                split_hosts)


def _ne(member):
    n, e, _ = lla_to_ned(member.home.lat_deg, member.home.lon_deg, member.home.alt_m, DEFAULT_HOME)
    return n, e


def test_line_team_is_spaced_east_with_sysids_1_to_n():
    team = line_team(4, "heli", None, DEFAULT_HOME, 5.0)
    assert [m.sysid for m in team] == [1, 2, 3, 4]
    for i, m in enumerate(team):
        n, e = _ne(m)
        assert n == pytest.approx(0.0, abs=1e-6) and e == pytest.approx(5.0 * i, abs=1e-3)
        assert m.home.alt_m == DEFAULT_HOME.alt_m


def test_member_roundtrips_through_json_dict():
    m = line_team(2)[1]
    assert TeamMember.from_dict(m.to_dict()) == m


def test_team_file_mixes_offsets_latlon_defaults_and_counts(tmp_path):
    f = tmp_path / "team.toml"
    f.write_text('spacing_m = 4.0\n'
                 '[[vehicle]]\ntype = "heli"\nlaw = "lqg"\nnorth_m = 10.0\neast_m = -3.0\n'
                 '[[vehicle]]\ntype = "elevon"\nlat = -35.3620\nlon = 149.1660\nalt_m = 600.0\n'
                 '[[vehicle]]\ntype = "heli"\ncount = 2\n')
    team = load_team(f)
    assert [(m.vehicle, m.law) for m in team] == [("heli", "lqg"), ("elevon", None), ("heli", None), ("heli", None)]
    assert _ne(team[0]) == pytest.approx((10.0, -3.0), abs=1e-3)
    assert (team[1].home.lat_deg, team[1].home.lon_deg, team[1].home.alt_m) == (-35.3620, 149.1660, 600.0)
    # no position: the next slot of the line east of home, then `count` repeats spaced east of it
    assert _ne(team[2]) == pytest.approx((0.0, 8.0), abs=1e-3)
    assert _ne(team[3]) == pytest.approx((0.0, 12.0), abs=1e-3)


def test_shipped_mixed_team_has_a_heli_and_a_wing():
    from mavpilot.sitl_team import __file__ as mod
    from pathlib import Path

    team = load_team(Path(mod).parent / "models" / "teams" / "mixed.toml")
    assert [m.vehicle for m in team] == ["heli", "elevon"]
    assert math.hypot(*_ne(team[1])) > 20.0


@pytest.mark.parametrize("text, match", [
    ('[[vehicle]]\nlaw = "lqg"\n', "needs type"),
    ('[[vehicle]]\ntype = "heli"\nspeed = 3\n', "unknown keys"),
    ('[[vehicle]]\ntype = "heli"\nlat = 1.0\n', "lat and lon go together"),
    ('[[vehicle]]\ntype = "heli"\nlat = 1.0\nlon = 2.0\nnorth_m = 3.0\n', "not both"),
    ('[[vehicle]]\ntype = "heli"\nlat = 95.0\nlon = 2.0\n', "not a position"),
    ('[[vehicle]]\ntype = "heli"\ncount = 0\n', "count must be"),
    ('[[vehicle]]\ntype = "heli"\neast_m = nan\n', "finite"),
    ('colour = "red"\n[[vehicle]]\ntype = "heli"\n', "unknown top-level"),
    ('spacing_m = 5.0\n', "at least one"),
])
def test_bad_team_files_name_the_problem(tmp_path, text, match):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(TeamError, match=match):
        load_team(f)


def test_missing_and_invalid_files_and_counts():
    with pytest.raises(TeamError, match="does not exist"):
        load_team("/nonexistent/team.toml")
    with pytest.raises(TeamError, match="--count"):
        line_team(0)
    with pytest.raises(TeamError, match="at most"):
        parse_team({"vehicle": [{"type": "heli", "count": 300}]})


def test_split_hosts_is_contiguous_and_balanced():
    assert split_hosts(5, 2) == [[0, 1, 2], [3, 4]]
    assert split_hosts(2, 4) == [[0], [1]]
    assert split_hosts(50, 2) == [list(range(25)), list(range(25, 50))]
