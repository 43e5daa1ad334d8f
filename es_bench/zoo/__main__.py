"""``python -m es_bench.zoo``: see :mod:`es_bench.zoo.launcher`."""

from __future__ import annotations

import sys

from es_bench.zoo.launcher import main

if __name__ == "__main__":
    sys.exit(main())
