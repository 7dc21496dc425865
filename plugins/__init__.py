"""cfntool's built-in plugins (import name ``cfntool_plugins``; source folder ``plugins/``).

Each module is an entry point of the ``cfntool`` group in pyproject.toml and loads exactly
like a third-party plugin. Modules stay light at import time: heavy libraries are imported
inside the functions that use them.
"""
