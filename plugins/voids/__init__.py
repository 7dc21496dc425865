"""Built-in plugin voids (in progress)."""
