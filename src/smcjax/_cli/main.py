"""``smcjax``: the command-line entry point.

Commands are registered from their own modules and import JAX only when they run, so
``smcjax --help`` and ``smcjax tank ...`` stay fast and JAX-free. Bad input raises
:class:`smcjax.ConfigError`, printed as one line with exit status 2 and no traceback. A
command run with ``--distributed`` runs under a supervisor (``smcjax._cli._distributed``).
"""

import argparse
import sys

from .._spec.errors import ConfigError
from .._spec.user_code import untraceable
from .._version import __version__


class _Parser(argparse.ArgumentParser):
    """argparse with usage errors in the same one-line form and exit status 2."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    from . import (
        chattering,
        check,
        demo,
        identify,
        pareto,
        refine,
        reproduce,
        sensitivity,
        simulate,
        tank,
        tune,
        validate,
    )

    parser = _Parser(
        prog="smcjax",
        description="Design, simulate and tune sliding-mode controllers (JAX + diffrax).",
    )
    parser.add_argument("--version", action="version", version=f"smcjax {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for module in (
        check,
        simulate,
        chattering,
        tune,
        pareto,
        refine,
        validate,
        sensitivity,
        identify,
        demo,
        tank,
        reproduce,
    ):
        module.register(sub)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "distributed", None) is not None:  # the command takes --distributed
        from . import _distributed

        return _distributed.dispatch(args, sys.argv[1:] if argv is None else list(argv), _run)
    return _run(args)


def _run(args) -> int:
    """The command, its bad input one line and exit status 2."""
    try:
        return int(args.func(args) or 0)
    except ConfigError as err:
        print(f"smcjax: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("smcjax: interrupted", file=sys.stderr)
        return 130
    except Exception as err:  # a user's law JAX cannot trace fails inside the rollout
        problem = untraceable(err)
        if problem is None:
            raise
        print(f"smcjax: error: {problem}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
