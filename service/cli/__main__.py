"""`python -m beatguard.service.cli`: the `beatguard` command."""

from . import run

run()
