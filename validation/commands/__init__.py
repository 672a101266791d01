"""`softarm` subcommands: one module each, with `register(subparsers)` adding its parser and `run(args) -> int`."""
