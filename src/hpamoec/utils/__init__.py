"""Small shared helpers (config overrides, atomic file writes, devices)."""
