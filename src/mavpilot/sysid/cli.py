"""Subcommands of ``mavpilot sysid`` (placeholder until the sysid tools land)."""


def add_subcommands(parser, handler) -> None:
    parser.set_defaults(func=lambda args: parser.print_help() or 2)
