"""``mavpilot formation`` argument handling (no sockets)."""

import pytest

from mavpilot.cli import CliError, build_parser
from mavpilot.formation.cli import _parse_changes, _parse_ids, _parse_offsets


def test_parser_accepts_the_documented_command_line():
    args = build_parser().parse_args(["formation", "--connect", "udpin:0.0.0.0:14550", "--leader", "1",
                                      "--followers", "2,3,4,5", "--shape", "wedge", "--spacing", "8",
                                      "--frame", "ned", "--min-sep", "4", "--duration", "60", "--json"])
    assert (args.leader, args.shape, args.spacing, args.frame, args.min_sep, args.duration, args.json) == \
        (1, "wedge", 8.0, "ned", 4.0, 60.0, True)
    assert _parse_ids(args.followers) == [2, 3, 4, 5]


def test_offsets_and_changes_parse():
    assert _parse_offsets("-5,3;-5,-3,1") == [[-5.0, 3.0], [-5.0, -3.0, 1.0]]
    assert _parse_changes(["60:column:5", "30:line"]) == [(30.0, {"shape": "line"}),
                                                          (60.0, {"shape": "column", "spacing_m": 5.0})]


@pytest.mark.parametrize("fn, text", [(_parse_ids, "2,x"), (_parse_offsets, "1,a"),
                                      (lambda t: _parse_changes([t]), "soon:wedge")])
def test_bad_values_are_cli_errors(fn, text):
    with pytest.raises(CliError):
        fn(text)
