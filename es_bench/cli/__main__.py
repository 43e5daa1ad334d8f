"""``python -m es_bench.cli``: the ``es-bench`` command."""

import sys

from es_bench.cli.main import main

sys.exit(main())
