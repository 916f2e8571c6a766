"""Subcommands of the ``jaxmocap`` command line tool other than ``demo``.

Each subcommand lives with its package and registers itself here: ``render``
(:mod:`jaxmocap.scene`).
"""

from __future__ import annotations


def add_commands(sub) -> None:
    """Register the subcommands on the ``argparse`` subparsers object of ``jaxmocap``."""
    from ._dmp_command import add_dmp_parser
    from ._live import add_live_parser
    from ._reach_command import add_reach_parser
    from ._retarget_command import add_retarget_parser
    from ._track_command import add_track_parser
    from .scene._command import add_render_parser

    add_render_parser(sub)
    add_track_parser(sub)
    add_retarget_parser(sub)
    add_dmp_parser(sub)
    add_reach_parser(sub)
    add_live_parser(sub)
