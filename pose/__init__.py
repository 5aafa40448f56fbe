"""pose: placeholder docstring (rewritten below)."""
