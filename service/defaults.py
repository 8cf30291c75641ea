"""Defaults shared by the command line, the client and the server (no zenoh here: the CLI
imports this for its help texts, and a local check must not pay for zenoh)."""

DEFAULT_LISTEN = "tcp/127.0.0.1:7447"
