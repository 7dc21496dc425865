"""pluggy hook specifications of the ``cfntool`` project (entry-point group ``cfntool``).

A plugin is a module (or object) with functions marked ``@cfntool.hookimpl`` named as below.
Each registration hook receives a registry scoped to the plugin; see docs/plugins.md.
"""

from __future__ import annotations

import pluggy

PROJECT = "cfntool"
hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)


@hookspec
def cfntool_register_readers(registry) -> None:
    """Register trajectory readers: ``registry.add_reader(ReaderSpec(...))``."""


@hookspec
def cfntool_register_writers(registry) -> None:
    """Register trajectory writers (``cfntool convert`` outputs): ``registry.add_writer(WriterSpec(...))``."""


@hookspec
def cfntool_register_metrics(registry) -> None:
    """Register metrics: ``registry.add_metric(MyMetric)`` with a :class:`cfntool.Metric` subclass."""


@hookspec
def cfntool_register_commands(cli) -> None:
    """Add click commands to the ``cfntool`` command group: ``cli.add_command(my_command)``.

    Keep the module light: import heavy libraries inside the command, so ``cfntool --help``
    stays fast.
    """


#: the hooks that fill the registry, in call order
REGISTRY_HOOKS = ("cfntool_register_readers", "cfntool_register_writers", "cfntool_register_metrics")
