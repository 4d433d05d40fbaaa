"""Guiding path (quintic) and the controllers that track it (Stanley, PID lane/speed)."""
