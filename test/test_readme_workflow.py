"""The README's recording workflow (steps 0 and 1 of "Recording and replay") runs verbatim on a fresh
clone: a git clone of this repository into an empty folder, with the venv's packages but the clone's
own sources (so numba's cache, kept beside the sources, starts empty, as on a fresh checkout)."""
import os
import re
import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def workflow_commands(text: str) -> str:
    """Steps 0 and 1 of the recording workflow's bash block, as written (comments dropped)."""
    block = text[text.index("# 0. compile the kernels once"):]
    block = block[:block.index("\n# 2. ")]
    return "\n".join(line for line in block.splitlines() if line.strip() and not line.lstrip().startswith("#"))


def test_the_recording_workflow_runs_verbatim_on_a_fresh_clone(tmp_path):
    commands = workflow_commands((REPO / "README.md").read_text())
    assert "bringup" in commands and "recorder" in commands and "sleep" not in commands
    clone = tmp_path / "clone"
    subprocess.run(["git", "clone", "--quiet", "--no-hardlinks", str(REPO), str(clone)], check=True, timeout=120)
    (clone / ".venv").symlink_to(REPO / ".venv")
    env = dict(os.environ, PYTHONPATH=str(clone))
    where = subprocess.run([str(clone / ".venv" / "bin" / "python"), "-c",
                            "import handarm_ros; print(handarm_ros.__file__)"],
                           cwd=clone, env=env, capture_output=True, text=True, timeout=60, check=True)
    assert where.stdout.strip().startswith(str(clone))  # the clone's sources, not this worktree's
    p = subprocess.run(["bash", "-c", commands], cwd=clone, env=env, capture_output=True, text=True, timeout=900,
                       stdin=subprocess.DEVNULL, check=False)
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-3000:]
    m = re.search(r"recorder: closed (\S+): (\d+) messages", p.stdout)
    assert m, p.stdout[-2000:]
    assert Path(m.group(1)) == clone / "runs" / "run"
    assert int(m.group(2)) > 1000  # 14 s of the suite's streams
    info = subprocess.run([str(clone / ".venv" / "bin" / "handarm"), "info", "runs/run"], cwd=clone, env=env,
                          capture_output=True, text=True, timeout=300, check=False)
    assert info.returncode == 0 and "state:        complete" in info.stdout, info.stdout + info.stderr
    assert "/handarm/setpoint" in info.stdout and "/handarm/actuator_states" in info.stdout
    print(p.stdout[-400:], info.stdout, sep="\n")
