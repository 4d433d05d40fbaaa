"""Helpers of the CLI error tests."""

from __future__ import annotations


def one_line_error(capsys, *needles: str) -> str:
    """The stderr of a failed command: one line, no traceback, holding every needle."""
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    for n in needles:
        assert n in err, (n, err)
    return err
