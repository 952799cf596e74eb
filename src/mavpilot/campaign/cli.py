"""Arguments of ``mavpilot campaign`` (placeholder until the campaign runner lands)."""


def add_arguments(parser) -> None:
    parser.add_argument("spec", help="campaign spec file")


def main(args) -> int:
    raise SystemExit("mavpilot campaign: not built yet")
