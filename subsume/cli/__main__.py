"""``python -m subsume.cli``: the ``subsume`` command."""

from subsume.cli import main

raise SystemExit(main())
