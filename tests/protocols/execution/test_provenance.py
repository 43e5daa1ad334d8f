"""Provenance: the git state recorded with every run."""

import shutil
import subprocess

import pytest

from es_bench.protocols.execution.provenance import git_info

pytestmark = pytest.mark.skipif(shutil.which("git") is None, reason="needs git")


def _git(root, *args):
    subprocess.run(["git", *args], cwd=root, check=True, capture_output=True)


def test_only_source_changes_make_a_run_dirty(tmp_path):
    (tmp_path / "es_bench").mkdir()
    (tmp_path / "es_bench" / "core.py").write_text("x = 1\n")
    (tmp_path / "runs").mkdir()
    (tmp_path / "runs" / "store.sqlite").write_text("old results\n")
    _git(tmp_path, "init", "-q")
    _git(tmp_path, "add", ".")
    _git(tmp_path, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-q", "-m", "init")

    clean = git_info(tmp_path)
    assert len(clean["commit"]) == 40 and clean["dirty"] is False
    # a run writing into a tracked output directory does not make the code dirty
    (tmp_path / "runs" / "store.sqlite").write_text("new results\n")
    assert git_info(tmp_path)["dirty"] is False
    (tmp_path / "es_bench" / "core.py").write_text("x = 2\n")
    assert git_info(tmp_path)["dirty"] is True


def test_outside_a_checkout_the_state_is_unknown(tmp_path):
    assert git_info(tmp_path) == {"commit": None, "dirty": None}
