"""The plugin host: loads plugins from the ``cfntool`` entry-point group and fills the registry.

Built-in plugins are entry points of the ``cfntool`` distribution, loaded exactly like any
third party's. A plugin that fails to import or register becomes a warning naming it (set
``CFNTOOL_RAISE_PLUGIN_ERRORS=1`` to raise instead); ``CFNTOOL_DISABLE_PLUGINS=a,b`` skips
plugins by entry-point or distribution name; a hook implementation whose name matches no
hook specification (a misspelt hook) is a plugin error caught by ``check_pending``.
"""

from __future__ import annotations

import difflib
import os
import warnings
from dataclasses import dataclass, field
from importlib import metadata
from typing import Any

import pluggy

from . import hookspecs
from .registry import PluginError, Registry

RAISE_ENV = "CFNTOOL_RAISE_PLUGIN_ERRORS"
DISABLE_ENV = "CFNTOOL_DISABLE_PLUGINS"


class PluginWarning(UserWarning):
    """A plugin was skipped because it failed."""


@dataclass
class PluginRecord:
    name: str
    distribution: str
    version: str = ""
    status: str = "loaded"  # loaded | disabled | failed
    error: str = ""


@dataclass
class PluginHost:
    """Owns the pluggy PluginManager, the registry and the record of every plugin seen."""

    raise_errors: bool = field(default_factory=lambda: os.environ.get(RAISE_ENV, "") not in ("", "0"))
    disabled: frozenset[str] = field(
        default_factory=lambda: frozenset(p.strip() for p in os.environ.get(DISABLE_ENV, "").split(",") if p.strip())
    )

    def __post_init__(self) -> None:
        self.pm = pluggy.PluginManager(hookspecs.PROJECT)
        self.pm.add_hookspecs(hookspecs)
        self.records: dict[str, PluginRecord] = {}
        self._registry: Registry | None = None

    # -- loading ----------------------------------------------------------------------------
    def load_entry_points(self, group: str = hookspecs.PROJECT) -> None:
        """Import and register every plugin of the entry-point group, isolating failures."""
        for ep in sorted(metadata.entry_points(group=group), key=lambda e: e.name):
            dist = ep.dist.name if ep.dist is not None else "(unknown)"
            version = ep.dist.version if ep.dist is not None else ""
            if ep.name in self.disabled or dist in self.disabled:
                self.records[ep.name] = PluginRecord(ep.name, dist, version, "disabled")
                continue
            try:
                plugin = ep.load()
            except Exception as exc:  # noqa: BLE001 - isolate any failure of a third-party import
                self._fail(PluginRecord(ep.name, dist, version), f"import of {ep.value!r} failed: {exc!r}", exc)
                continue
            self.register(plugin, ep.name, dist, version)

    def register(self, plugin: Any, name: str, distribution: str = "(inline)", version: str = "") -> bool:
        """Register one plugin object (module, class instance...). Returns False if it failed."""
        record = PluginRecord(name, distribution, version)
        if name in self.disabled or distribution in self.disabled:
            record.status = "disabled"
            self.records[name] = record
            return False
        if self._registry is not None:
            raise PluginError(f"plugin {name!r} registered after the registry was built")
        try:
            self.pm.register(plugin, name=name)
        except Exception as exc:  # noqa: BLE001
            self._fail(record, f"registration failed: {exc}", exc)
            return False
        try:
            self.pm.check_pending()
        except pluggy.PluginValidationError as exc:
            self.pm.unregister(name=name)
            self._fail(record, f"{exc}{self._suggest(plugin)}", exc)
            return False
        self.records[name] = record
        return True

    @staticmethod
    def _suggest(plugin: Any) -> str:
        known = [n for n in dir(hookspecs) if n.startswith("cfntool_")]
        for attr in dir(plugin):
            if attr.startswith("cfntool_") and attr not in known:
                close = difflib.get_close_matches(attr, known, n=1)
                if close:
                    return f" (did you mean {close[0]!r} instead of {attr!r}?)"
        return ""

    def _fail(self, record: PluginRecord, message: str, exc: BaseException) -> None:
        record.status, record.error = "failed", message
        self.records[record.name] = record
        text = f"cfntool plugin {record.name!r} from {record.distribution} was skipped: {message}"
        if self.raise_errors:
            raise PluginError(text) from exc
        warnings.warn(text + f" (set {RAISE_ENV}=1 to raise)", PluginWarning, stacklevel=3)

    # -- the registry -------------------------------------------------------------------------
    @property
    def registry(self) -> Registry:
        """Readers, writers and metrics of all loaded plugins (built once, on first use).

        A plugin whose hook raises contributes nothing: its entries are staged and only
        committed when the hook returns.
        """
        if self._registry is None:
            registry = Registry()
            for hook_name in hookspecs.REGISTRY_HOOKS:
                for impl in getattr(self.pm.hook, hook_name).get_hookimpls():
                    record = self.records[impl.plugin_name]
                    scoped = registry.scoped(record.name, record.distribution)
                    if self._call(impl, hook_name, registry=scoped):
                        try:
                            scoped.commit()
                        except PluginError as exc:
                            self._fail(record, str(exc), exc)
            self._registry = registry
        return self._registry

    def add_commands(self, cli: Any) -> None:
        """Let plugins add click commands to the CLI group."""
        for impl in self.pm.hook.cfntool_register_commands.get_hookimpls():
            self._call(impl, "cfntool_register_commands", cli=cli)

    def _call(self, impl: pluggy.HookImpl, hook_name: str, **kwargs: Any) -> bool:
        record = self.records[impl.plugin_name]
        try:
            impl.function(**kwargs)
        except Exception as exc:  # noqa: BLE001
            self._fail(record, f"{hook_name} raised {exc!r}", exc)
            return False
        return True

    def info(self) -> dict[str, Any]:
        """Plugins with their status, and each reader, writer and metric with its origin."""
        reg = self.registry

        def origin(kind: str, name: str) -> dict[str, str]:
            plugin, dist = reg.origins[(kind, name)]
            return {"plugin": plugin, "distribution": dist}

        return {
            "plugins": [vars(r) for r in sorted(self.records.values(), key=lambda r: r.name)],
            "readers": [
                {"name": r.name, "patterns": list(r.patterns), "options": sorted(r.options),
                 "description": r.description, **origin("reader", r.name)}
                for r in sorted(reg.readers.values(), key=lambda r: r.name)
            ],
            "writers": [
                {"name": w.name, "patterns": list(w.patterns), "description": w.description,
                 **origin("writer", w.name)}
                for w in sorted(reg.writers.values(), key=lambda w: w.name)
            ],
            "metrics": [
                {"name": name, "description": m.description, "requires": sorted(m.requires),
                 "per_layer": m.per_layer, "options": m.option_names(), **origin("metric", name)}
                for name, m in sorted(reg.metrics.items())
            ],
        }


_HOST: PluginHost | None = None


def get_host() -> PluginHost:
    """The process-wide host with all entry-point plugins loaded."""
    global _HOST
    if _HOST is None:
        host = PluginHost()
        host.load_entry_points()
        _HOST = host
    return _HOST
