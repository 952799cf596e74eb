"""Arguments of ``mavpilot formation`` (placeholder until the formation controller lands)."""


def add_arguments(parser) -> None:
    parser.add_argument("--connect", default="udpin:0.0.0.0:14550")


def main(args) -> int:
    raise SystemExit("mavpilot formation: not built yet")
