"""``python -m es_bench``: the ``es-bench`` command (as ``python -m es_bench.cli``)."""

import sys

from es_bench.cli.main import main

sys.exit(main())
