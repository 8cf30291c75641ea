"""`beatguard schema`: the JSON Schema (draft 2020-12) of every operation's request and reply."""

from __future__ import annotations

import json

from ..contract import schemas
from .common import EXIT_VALID, Backend


def cmd_schema(args, backend: Backend) -> int:
    """Print `{"check": {"request", "reply", "error"}, "plan": ..., "approve": ..., "info": ...}`,
    generated from `beatguard.service.contract` (docs/PROTOCOL.md links it)."""
    print(json.dumps(schemas(), indent=None if args.compact else 2))
    return EXIT_VALID
