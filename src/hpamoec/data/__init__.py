"""HighD-format recordings: reader, road-frame conversion, synthetic writer, replay."""
