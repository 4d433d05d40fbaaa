"""utils/io.py: files appear whole or not at all."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pytest  # noqa: E402

from hpamoec.utils.io import atomic_savefig  # noqa: E402


def test_atomic_savefig_writes_the_format_of_the_suffix_and_closes_the_figure(tmp_path):
    fig, ax = plt.subplots()
    ax.plot([0, 1], [1, 0])
    path = atomic_savefig(fig, tmp_path / "f.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [p.name for p in tmp_path.iterdir()] == ["f.png"]  # no temporary file left
    assert not plt.fignum_exists(fig.number)


def test_a_failing_savefig_leaves_neither_file_nor_temporary_and_closes_the_figure(tmp_path):
    (tmp_path / "f.png").write_bytes(b"the old figure")
    fig, _ = plt.subplots()

    def broken(*args, **kwargs):
        with open(args[0], "wb") as fh:
            fh.write(b"\x89PNG half")  # a crash part-way through writing
        raise RuntimeError("disk full")

    fig.savefig = broken
    with pytest.raises(RuntimeError, match="disk full"):
        atomic_savefig(fig, tmp_path / "f.png")
    assert (tmp_path / "f.png").read_bytes() == b"the old figure"
    assert [p.name for p in tmp_path.iterdir()] == ["f.png"]
    assert not plt.fignum_exists(fig.number)
