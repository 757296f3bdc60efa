"""ruff (configuration in ruff.toml) finds nothing in the package, the tests or the tools."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_ruff_check():
    result = subprocess.run(
        [sys.executable, '-m', 'ruff', 'check', '--no-cache', 'planar_batting_ros', 'test',
         'tools', 'setup.py', 'launch'],
        cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, f'ruff check found problems:\n{result.stdout}{result.stderr}'
