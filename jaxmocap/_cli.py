"""The ``jaxmocap`` command: ``jaxmocap demo``, ``jaxmocap render``, ... (see ``--help``).

Every subcommand validates its input up front; a bad input ends in one clear line on stderr and
exit status 2, never a traceback from deep inside JAX. Outputs never overwrite inputs, and an
existing output folder is refused unless ``--force`` is given.
"""

from __future__ import annotations

import argparse
import os
import sys

from ._xla_flags import set_default_xla_flags


# XLA:CPU options measured for these programs (jaxmocap/_xla_flags.py), set before JAX's backend
# starts; a user's own XLA_FLAGS win
set_default_xla_flags()


COMPILE_CACHE_ENV = "JAXMOCAP_COMPILE_CACHE"
"""Environment variable: folder of the persistent compilation cache, or ``off``."""


def enable_compile_cache() -> str | None:
    """Keep compiled XLA programs on disk between runs (JAX's persistent compilation cache).

    Compilation is most of a first run here (``demo --quick``: about 90 of 110 s on one core), and
    the programs do not change between runs on the same data shapes. The cache goes to
    ``$JAXMOCAP_COMPILE_CACHE`` or ``$XDG_CACHE_HOME/jaxmocap/xla`` (``~/.cache/...``);
    ``JAXMOCAP_COMPILE_CACHE=off`` turns it off, and a cache folder the caller already configured
    in JAX is left as it is. Returns the folder used (None: off).
    """
    import jax

    where = os.environ.get(COMPILE_CACHE_ENV, "")
    if where.lower() in ("off", "0", "no", "false"):
        return None
    if jax.config.jax_compilation_cache_dir:
        return jax.config.jax_compilation_cache_dir
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    path = where or os.path.join(base, "jaxmocap", "xla")
    jax.config.update("jax_compilation_cache_dir", path)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
    return path


class UserError(Exception):
    """A problem with what the user gave us; printed as one line, exit status 2."""


def _add_demo(sub):
    p = sub.add_parser(
        "demo",
        help="run the whole pipeline on built-in data and write a results folder",
        description="Run every stage that jaxmocap has on built-in data (no input files needed) "
        "and write the results, figures and a summary.json to --out.",
    )
    p.add_argument("--out", default="jaxmocap_demo", help="output folder (default: %(default)s)")
    p.add_argument("--quick", action="store_true", help="a shorter run (under a minute)")
    p.add_argument("--force", action="store_true", help="write into an existing output folder")
    p.add_argument("--seed", type=int, default=0, help="random seed (default: %(default)s)")
    p.set_defaults(func=_run_demo)


def _run_demo(args) -> int:
    from ._demo import run_demo

    return run_demo(out=args.out, quick=args.quick, force=args.force, seed=args.seed)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="jaxmocap",
        description="Stereo markerless upper-body motion capture, Master Motor Map retargeting "
        "onto ARMAR-IIIb and DMP reaching, in JAX.",
        epilog=f"Compiled programs are cached on disk, so a second run starts much faster: in "
        f"${COMPILE_CACHE_ENV} if set (off: no cache), else ~/.cache/jaxmocap/xla.",
    )
    from . import __version__

    parser.add_argument("--version", action="version", version=f"jaxmocap {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    _add_demo(sub)
    from . import _commands

    _commands.add_commands(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    enable_compile_cache()
    try:
        return int(args.func(args) or 0)
    except (UserError, FileNotFoundError, FileExistsError, ValueError) as e:
        print(f"jaxmocap {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"jaxmocap {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
