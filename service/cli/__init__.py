"""The `beatguard` command line: `main` (argv in, exit status out) and `run` (the console
entry point). One module per command (`check`, `plan` for plan and approve, `view`, ...), the
parser in `parser`, what several commands share in `common`.

Exit status (the same list is in `beatguard --help` and README.md):

- 0: valid: every state checked is valid, the plan or trajectory is approved;
- 1: invalid: a collision or joint-limit violation, a rejection, or no path found;
- 2: bad input (arguments, files, cell ids): the message names the file and the field;
- 3: internal error, or a beatguard service that answered with an error (`busy`, `timeout`,
  `unavailable`, `internal`): never a verdict;
- 4: no beatguard service answered at the `--remote` endpoint (nothing accepts connections
  there, or nothing there serves the cell): never a verdict;
- 5: the service serves another cell under that id (`cell_mismatch`: a cell file's digest is
  not the service's; `--send-cell` has the file's own cell checked): never a verdict;
- 130: interrupted;
- 141: the output was cut off (a pipe its reader closed early, as `| head` does) and every
  state computed so far was valid; with an invalid one the status is 1. Never 0: the run stops at once.
"""

from __future__ import annotations

import contextlib
import os
import sys

from beatguard import BadInput

from .. import outcome
from .common import (
    EXIT_BAD_INPUT,
    EXIT_CELL_MISMATCH,
    EXIT_INTERNAL,
    EXIT_INTERRUPTED,
    EXIT_INVALID,
    EXIT_NO_SERVICE,
    EXIT_STATUS_HELP,
    EXIT_VALID,
    Backend,
    CellMismatch,
    NoService,
    ServiceFailure,
)
from .parser import build_parser, join_negative_values

# what a failure prints after "beatguard: ", and its exit status
_FAILURES = (
    (BadInput, "error: ", EXIT_BAD_INPUT),
    (ServiceFailure, "service error: ", EXIT_INTERNAL),
    (NoService, "", EXIT_NO_SERVICE),
    (CellMismatch, "cell mismatch: ", EXIT_CELL_MISMATCH),
)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parser.parse_args(join_negative_values(argv, parser.value_options))
    backend = None
    outcome.reset()
    try:
        backend = Backend(args)
        if backend.client is None and getattr(args, "kernels", False):
            from beatguard._core.kernel_cache import announce_compile

            announce_compile()  # once, on stderr, when the kernels are not cached yet
        code = args.func(args, backend)
        sys.stdout.flush()  # a closed pipe shows here at the latest, not at interpreter exit
        return code
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED
    except (BadInput, ServiceFailure, NoService, CellMismatch) as exc:
        label, status = next((label, status) for kind, label, status in _FAILURES if isinstance(exc, kind))
        print(f"beatguard: {label}{exc}", file=sys.stderr)
        return status
    except BrokenPipeError:  # output cut off: never 0 (see the module docstring)
        # Python's advice: point stdout at devnull so that the exit's flush cannot fail again.
        with contextlib.suppress(OSError, ValueError):
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_INVALID if outcome.any_invalid() else outcome.EXIT_CUT_OFF
    except Exception as exc:  # fail closed: never exit 0 or 1 on an unexpected failure
        print(f"beatguard: internal error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return EXIT_INTERNAL
    finally:
        if backend is not None:
            backend.close()


def run() -> None:
    """Console entry point. Once main() has returned (its sessions closed, its files written),
    exit without interpreter finalization: that would only cost time (tearing down numba's
    compiled code: docs/BENCHMARKS.md) and, after OMPL was used, print its bindings'
    reference-leak warnings."""
    code = main()
    with contextlib.suppress(OSError, ValueError):
        sys.stdout.flush()
    with contextlib.suppress(OSError, ValueError):
        sys.stderr.flush()
    os._exit(code)


__all__ = [
    "EXIT_BAD_INPUT",
    "EXIT_CELL_MISMATCH",
    "EXIT_INTERNAL",
    "EXIT_INTERRUPTED",
    "EXIT_INVALID",
    "EXIT_NO_SERVICE",
    "EXIT_STATUS_HELP",
    "EXIT_VALID",
    "Backend",
    "build_parser",
    "main",
    "run",
]
