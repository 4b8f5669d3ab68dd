"""The `evolve` command line: a thin layer over the Python API (`evolve.api`).

```
evolve run [PRESET | CONFIG.toml] [--env ID] [--algo NAME] [--seed N] ...
evolve resume NAME [--generations TOTAL] [--workers N] [--backend ...] [--dir DIR]
evolve evaluate NAME | --policy basic|FILE.npz  [--env ID] [--episodes N] [--seed N] [--json]
evolve export NAME [--out FILE.npz|FILE.onnx] [--env-module MODULE] [--dir DIR]
evolve plot NAME [NAME ...] [--x generation|env_steps|seconds] [--aggregate] [--out FILE]
evolve replay NAME [--out FILE.gif] [--seed N] [--fps N] [--dir DIR]
evolve compare [--env ID] [--algos a,b,c] [--seeds N] [--max-env-steps N] [--out FILE]
evolve list [--dir DIR] [--json]
```

Exit codes: 0 success; 2 bad usage, config or run (one line on stderr); 1 unexpected failure or an
env that raised (one line; the traceback goes to the run's log); 130 after Ctrl-C; 143 after SIGTERM.
"""

import os
import re
import signal
import sys
from collections.abc import Sequence
from types import FrameType


def _interrupted(signum: int, frame: FrameType | None) -> None:
    """Until a command installs its own handling (`GracefulStop`): exit at once, no traceback."""
    os.write(2, f"evolve: {signal.Signals(signum).name}: interrupted\n".encode())
    os._exit(128 + signum)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the `evolve` console script; returns the exit code."""
    previous = {s: signal.signal(s, _interrupted) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        return _main(argv)
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


#: Parameters of the Python API that the CLI's flags set under another name.
FLAGS = {"directory": "--dir", "logdir": "--tensorboard"}


def _usage_line(exc: Exception) -> str:
    """The error's line; a bad argument of an API call is named by the flag that set it.

    >>> from evolve.errors import ArgumentError
    >>> _usage_line(ArgumentError("episodes", 0, "must be >= 1"))
    '--episodes 0: must be >= 1'
    >>> _usage_line(ArgumentError("name", "a b", "a run name is ..."))
    "--name 'a b': a run name is ..."
    """
    from evolve.errors import ArgumentError

    if not isinstance(exc, ArgumentError):
        return str(exc)
    flag = FLAGS.get(exc.parameter, "--" + exc.parameter.replace("_", "-"))
    return f"{flag} {_as_typed(exc.value)}: {exc.problem}"


def _as_typed(value: object) -> str:
    """A flag's value as it was typed; quoted where a shell would need it (spaces, '*', '')."""
    if isinstance(value, float):
        return format(value, "g")
    text = str(os.fspath(value) if isinstance(value, os.PathLike) else value)
    return text if re.fullmatch(r"[\w@%+=:,./~-]+", text, re.ASCII) else repr(text)


def _main(argv: Sequence[str] | None) -> int:
    from evolve.cli.parser import HANDLERS, parser  # after the handlers: Ctrl-C is clean at once
    from evolve.errors import RunFailure, UsageError

    args = parser().parse_args(argv)
    try:
        import numpy as np

        from evolve.core.registry import load_target

        np.seterr(all="ignore")  # NaN/inf are detected and reported, not warned about
        return int(load_target(HANDLERS[args.command])(args))
    except UsageError as exc:
        print(f"evolve: error: {_usage_line(exc)}", file=sys.stderr)
        return 2
    except RunFailure as failure:
        print(f"evolve: error: {failure}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("evolve: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # a bug: one line here, the traceback in the run's log if there is one
        if os.environ.get("EVOLVE_DEBUG"):
            raise
        print(f"evolve: unexpected error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
