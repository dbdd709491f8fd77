"""The code reads the way STYLE.md asks: ruff (pyflakes, pycodestyle at 99 columns, bugbear,
import order) finds nothing in src/ and test/."""
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_ruff_finds_nothing():
    ruff = Path(sys.executable).parent / 'ruff'
    result = subprocess.run([str(ruff), 'check', 'src', 'test'], cwd=ROOT,
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
