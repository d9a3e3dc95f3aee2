"""Built-in passes, one module each; the registry imports them lazily by name."""
