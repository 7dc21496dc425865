"""The host's own commands beyond the core ones in cli.py, attached at start-up.

Each module named here must import quickly (heavy imports inside the command functions).
"""

from __future__ import annotations

import click


def register_host_commands(cli: click.Group) -> None:
    from .demo import demo
    from .output.commands import register as register_output
    from .sweep_commands import figures, sweep

    cli.add_command(demo)
    cli.add_command(sweep)
    cli.add_command(figures)
    register_output(cli)
