"""The linter and docstring checker over the whole tree: ``ruff check`` with the rules of pyproject.toml.

pycodestyle errors and warnings (lines of at most 120 characters), pyflakes (unused imports, undefined
names), and the docstrings of every public module, class and function of the packages. A failure lists
each finding as ``path:line:col: CODE message``; ``ruff check --fix`` repairs the mechanical ones.
"""
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_the_tree_passes_the_linter_and_the_docstring_checker():
    out = subprocess.run([sys.executable, "-m", "ruff", "check", "--no-cache", "--output-format", "concise", "."],
                         cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stdout[-6000:] + out.stderr[-2000:]


def test_the_linter_is_configured_for_the_rules_that_matter():
    """The configuration checks what the project promises (not an empty rule set that always passes)."""
    out = subprocess.run([sys.executable, "-m", "ruff", "check", "--no-cache", "--show-settings", "README.md"],
                         cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert out.returncode in (0, 1), out.stderr
    for rule in ("E501", "F401", "F821", "W291", "D100", "D101", "D103"):
        assert rule in out.stdout, f"ruff does not check {rule}"
