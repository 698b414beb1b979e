"""Every ```python block of README.md runs as written: each on its own, in a
fresh interpreter started in an empty directory (a reader pastes one block,
not the whole page), with nothing defined beforehand."""
import os
from pathlib import Path
import re
import subprocess
import sys

import pytest

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"
FENCE = re.compile(r"^```python[ \t]*\n(.*?)^```[ \t]*$", re.MULTILINE | re.DOTALL)


def python_blocks(text: str) -> list[tuple[int, str]]:
    """(line number of the fence, code) of each ```python block."""
    return [(text.count("\n", 0, m.start()) + 1, m.group(1)) for m in FENCE.finditer(text)]


def test_blocks_are_found():
    blocks = python_blocks("a\n```python\nx = 1\n```\ntext\n```bash\nls\n```\n```python\ny = 2\n```\n")
    assert blocks == [(2, "x = 1\n"), (9, "y = 2\n")]
    assert len(python_blocks(README.read_text())) >= 3


def run_block(code: str, cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""),
               MPLBACKEND="Agg")
    return subprocess.run([sys.executable, "-c", code], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=300, stdin=subprocess.DEVNULL, check=False)


@pytest.mark.parametrize("line, code", python_blocks(README.read_text()),
                         ids=lambda x: f"line-{x}" if isinstance(x, int) else "")
def test_readme_python_block_runs(tmp_path, line, code):
    proc = run_block(code, tmp_path)
    assert proc.returncode == 0, f"README.md line {line}:\n{code}\n--- stderr:\n{proc.stderr[-3000:]}"
