"""HighD-format recordings: reader, road-frame conversion, synthetic writer, replay.

- :mod:`hpamoec.data.highd_read`: the HighD format (columns, plausible ranges) and validated
  reading of ``XX_recordingMeta.csv``, ``XX_tracksMeta.csv``, ``XX_tracks.csv`` (``read_raw``,
  ``list_recordings``, ``HighDFormatError``).
- :mod:`hpamoec.data.highd`: conversion to the road frame at the simulation frequency
  (``load_recording`` -> ``Recording`` with one ``Scene`` per driving direction).
- :mod:`hpamoec.data.egos`: which recorded vehicle the agent takes over (``choose_egos``).
- :mod:`hpamoec.data.writer`: writing HighD-format files from road-frame trajectories.
- :mod:`hpamoec.data.synth`: synthetic recordings from ``hpamoec.sim`` (not HighD data).
- :mod:`hpamoec.data.cli`: ``hpamoec highd synth`` / ``hpamoec highd info``.

See docs/highd.md.
"""
