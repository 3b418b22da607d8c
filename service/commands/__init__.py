"""One module per ``tacguide`` subcommand; each exposes ``register(subparsers)``."""
