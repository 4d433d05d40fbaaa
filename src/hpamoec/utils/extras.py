"""How a missing optional extra is named in errors: hpamoec is installed from its repository
(README, "Quick start"), not from a package index, so the hint is the checkout's editable install."""

from __future__ import annotations


def install_hint(extra: str) -> str:
    """``pip install -e ".[EXTRA]"`` from the hpamoec checkout (the README's install, with ``extra``)."""
    return f'pip install -e ".[{extra}]" from the hpamoec checkout'
