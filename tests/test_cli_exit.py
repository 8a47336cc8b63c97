"""Run as the program, the CLI freezes what is left out of the garbage collector (a
quicker interpreter teardown); called in-process with an argument list it does not."""

from __future__ import annotations

import gc
import subprocess
import sys

from flatfloor.cli import main


def test_only_the_program_entry_freezes_the_heap(monkeypatch, capsys):
    gc.unfreeze()
    try:
        assert main([]) == 2  # no command: help, exit code 2
        assert gc.get_freeze_count() == 0
        monkeypatch.setattr(sys, "argv", ["flatfloor"])
        assert main() == 2
        assert gc.get_freeze_count() > 0
    finally:
        gc.unfreeze()
    capsys.readouterr()


def test_python_m_flatfloor_exits_with_the_command_code_and_its_output():
    done = subprocess.run([sys.executable, "-m", "flatfloor", "--version"], capture_output=True, text=True)
    assert done.returncode == 0 and done.stdout.strip().startswith("flatfloor")
    done = subprocess.run([sys.executable, "-m", "flatfloor"], capture_output=True, text=True)
    assert done.returncode == 2 and "usage" in done.stdout
