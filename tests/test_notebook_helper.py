"""lift_nb.notebook: the repository root wherever the kernel starts, one backend decision, outputs
under reports/."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

import lift_nb.notebook as nb

REPO = Path(__file__).resolve().parents[1]


def test_repo_root_from_anywhere(tmp_path):
    assert nb.repo_root(REPO / "notebooks") == REPO
    assert nb.repo_root(REPO / "notebooks" / "src") == REPO
    assert nb.repo_root(REPO) == REPO
    assert nb.repo_root(tmp_path) == REPO  # outside the checkout: the editable package's checkout


def test_setup_moves_to_the_root_and_resolves_out_dir(monkeypatch, tmp_path):
    monkeypatch.chdir(REPO / "notebooks")  # where JupyterLab starts a notebook's kernel
    out = nb.setup(tmp_path / "out", interactive=False)
    assert Path.cwd() == REPO and out == (tmp_path / "out").resolve() and out.is_dir()
    rel = nb.setup("reports/_smoke/_nb_helper_test", interactive=False)
    try:
        assert rel == REPO / "reports" / "_smoke" / "_nb_helper_test"
        assert not (REPO / "notebooks" / "reports").exists()
    finally:
        rel.rmdir()
    import matplotlib

    assert matplotlib.get_backend().lower() == "agg"
    assert not nb.is_interactive()


def test_decide_interactive(monkeypatch):
    monkeypatch.delenv("LIFT_INTERACTIVE", raising=False)
    assert nb.decide_interactive(True) is True and nb.decide_interactive(False) is False
    assert nb.decide_interactive() is False  # not in a kernel: headless
    monkeypatch.setenv("LIFT_INTERACTIVE", "1")
    assert nb.decide_interactive() is True
    monkeypatch.setenv("LIFT_INTERACTIVE", "0")
    assert nb.decide_interactive() is False


@pytest.mark.parametrize("allow_stdin,expected", [(True, True), (False, False)])
def test_a_frontend_that_takes_input_is_a_person(monkeypatch, allow_stdin, expected):
    """JupyterLab executes with stdin allowed; nbclient / papermill (lift reports, the tests) without."""
    monkeypatch.delenv("LIFT_INTERACTIVE", raising=False)

    class Kernel:
        _allow_stdin = allow_stdin

    monkeypatch.setattr(nb, "_kernel", lambda: Kernel())
    assert nb.decide_interactive() is expected


def test_makefile_does_not_force_a_backend():
    text = (REPO / "Makefile").read_text()
    assert "MPLBACKEND" not in text.replace("no MPLBACKEND", "")
    assert "lift_nb.lab" in text


def test_lab_command_as_root_and_not(monkeypatch):
    from lift_nb import lab

    monkeypatch.setattr(os, "geteuid", lambda: 0)
    assert "--allow-root" in lab.lab_command(8888, "t")
    monkeypatch.setattr(os, "geteuid", lambda: 1000)
    cmd = lab.lab_command(8890, "t")
    assert "--allow-root" not in cmd and "--port=8890" in cmd and "--ip=127.0.0.1" in cmd
    port = lab.free_port(18999)
    assert lab.port_is_free(port)
    assert lab.lab_url(port, "tok").startswith(f"http://127.0.0.1:{port}/lab/tree/notebooks/00_")


def test_save_table_takes_every_rows_keys(monkeypatch, tmp_path):
    import csv

    monkeypatch.chdir(REPO)
    nb.setup(tmp_path / "tables", interactive=False)
    md = nb.save_table([{"a": 1, "b": 0.5}, {"a": 2, "c": "x"}], "t", caption="c")
    lines = md.read_text().splitlines()
    assert lines[2] == "| a | b | c |" and lines[4] == "| 1 | 0.5 |  |" and lines[5] == "| 2 |  | x |"
    with open(tmp_path / "tables" / "t.csv") as fh:
        got = list(csv.DictReader(fh))
    assert got == [{"a": "1", "b": "0.5", "c": ""}, {"a": "2", "b": "", "c": "x"}]
