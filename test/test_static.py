"""Static checks run with the suite: ruff over the whole tree (rules in ruff.toml) and mypy over the
whole package with every definition typed (mypy.ini), both clean. A finding fails the test with the
tool's own report."""
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent


def _tool(name):
    exe = BIN / name
    path = str(exe) if exe.exists() else shutil.which(name)
    assert path, f"{name} is missing: it is pinned in requirements-dev.txt (run tools/setup)"
    return path


def test_ruff_is_clean():
    proc = subprocess.run([_tool("ruff"), "check", "--no-cache", "."], cwd=ROOT, capture_output=True, text=True,
                          timeout=300, check=False)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_mypy_is_clean_over_the_package():
    proc = subprocess.run([_tool("mypy"), "--no-incremental", "--cache-dir", "/dev/null"], cwd=ROOT,
                          capture_output=True, text=True, timeout=600, check=False)
    assert proc.returncode == 0 and "Success: no issues found" in proc.stdout, proc.stdout + proc.stderr


def test_the_package_is_typed():
    assert (ROOT / "handarm_ros" / "py.typed").is_file()
    assert "py.typed" in (ROOT / "setup.py").read_text()
