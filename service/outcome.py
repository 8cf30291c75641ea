"""The worst verdict so far of one command-line run: the exit status when the output is cut off.

Every verdict is noted when it is computed, before it is printed. When standard output is a
pipe that the reader closes early (`beatguard check ... | head`), the run stops at once and
exits 1 if any state computed so far was invalid (a collision, a joint-limit violation, a
rejected plan or approval), else 141 (128 + SIGPIPE: output cut off): never 0.
"""

from __future__ import annotations

EXIT_CUT_OFF = 141

_state = {"invalid": False}


def reset() -> None:
    """Start a run: nothing computed yet."""
    _state["invalid"] = False


def note(valid: bool) -> None:
    """One verdict (or several, `valid` being whether all of them were) was computed."""
    if not valid:
        _state["invalid"] = True


def note_reply(op: str, reply: dict) -> None:
    """The verdicts of a reply of `op` (check: one result or `results`; plan and approve: the status)."""
    if op == "check":
        results = reply.get("results", [reply])
        note(all(r.get("valid") is True for r in results))
    elif op in ("plan", "approve"):
        note(reply.get("status") == "approved")


def any_invalid() -> bool:
    return _state["invalid"]


__all__ = ["EXIT_CUT_OFF", "any_invalid", "note", "note_reply", "reset"]
