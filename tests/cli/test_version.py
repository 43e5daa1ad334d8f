"""``es-bench --version`` and ``python -m es_bench``."""

from __future__ import annotations

import importlib.metadata
import subprocess
import sys

import es_bench
from es_bench.cli import main


def test_version_flag(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out == f"es-bench {es_bench.__version__}\n"


def test_package_version_matches_the_installed_metadata():
    assert es_bench.__version__ == importlib.metadata.version("es-bench")


def test_python_dash_m_es_bench_is_the_cli():
    res = subprocess.run(
        [sys.executable, "-m", "es_bench", "--version"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert (res.returncode, res.stdout, res.stderr) == (0, f"es-bench {es_bench.__version__}\n", "")
    res = subprocess.run(
        [sys.executable, "-m", "es_bench", "frobnicate"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert res.returncode == 2 and "invalid choice: 'frobnicate'" in res.stderr
