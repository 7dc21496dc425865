"""Built-in plugin geodesic (in progress)."""
