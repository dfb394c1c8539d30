"""``python -m agents.optimal``: the same as ``kiwi optimal``."""

from __future__ import annotations

from agents.optimal.cli import main

if __name__ == "__main__":
    raise SystemExit(main())
