"""The offline tool at any length: chunked streaming changes no
byte of the output, memory does not grow with the duration, the output size
is announced (and refused when it cannot fit), plots of a long run are drawn
from a bounded number of samples, progress is shown on stderr (quiet with
--quiet), a first-use compilation is announced."""
import io
import os
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest
import yaml

from handarm_ros import cli, export, plots, runs
from handarm_ros.cli import simulate as cli_simulate
from handarm_ros.cli import main
from handarm_ros.core import load_model
from handarm_ros.core.model import CONTROL_NAMES
from handarm_ros.core.motion import default_scenario_path
from handarm_ros.export import TableWriter, read_csv, write_table
from handarm_ros.sizing import Sizer, size_actuators

REPO = Path(__file__).resolve().parents[1]
TABLES = ("joints.csv", "points.csv", "efforts.csv", "reactions.csv")


def run(capsys, *argv):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def long_scenario(path: Path, cycles: int, period: float = 0.8) -> Path:
    """The thesis scenario there and back again, ``cycles`` times: a motion of
    cycles * period seconds that stays in every range."""
    data = yaml.safe_load(default_scenario_path().read_text())
    for law in data["parameters"].values():
        (t0, a), (t1, b) = law["waypoints"]
        law["waypoints"] = [[i * period, a if i % 2 == 0 else b] for i in range(cycles + 1)]
    data["name"] = f"thesis scenario back and forth, {cycles} x {period} s"
    path.write_text(yaml.safe_dump(data))
    return path


# --------------------------------------------------------------------------- chunks change nothing


def test_scenario_chunks_change_nothing(tmp_path, capsys, monkeypatch):
    assert run(capsys, "scenario", "--out", tmp_path / "one", "--dt", "0.01", "--no-plots")[0] == 0
    monkeypatch.setattr(runs, "SCENARIO_CHUNK", 7)  # 81 samples in 12 chunks, the last of 4
    rc, out, _ = run(capsys, "scenario", "--out", tmp_path / "many", "--dt", "0.01", "--no-plots")
    assert rc == 0
    for name in TABLES:
        # the same values; a batch of another size may round the last of 17 digits otherwise
        cols, one = read_csv(tmp_path / "one" / name)
        cols_many, many = read_csv(tmp_path / "many" / name)
        assert cols_many == cols and many.shape == one.shape
        np.testing.assert_allclose(many, one, rtol=1e-13, atol=1e-15 * np.abs(one).max(), err_msg=name)
    # and the summary (sizing over all chunks) is the same, bar the wall times
    one = [ln for ln in run(capsys, "scenario", "--out", tmp_path / "x", "--dt", "0.01", "--no-plots")[1]
           .splitlines() if "wall time" not in ln and "MB)" not in ln and " in " not in ln]
    assert [ln for ln in out.splitlines() if "wall time" not in ln and "MB)" not in ln and " in " not in ln] == one


def test_simulate_chunks_change_no_byte(tmp_path, capsys, monkeypatch):
    options = ("--no-plots", "--t-end", "0.2", "--dt", "0.01")
    assert run(capsys, "simulate", "--out", tmp_path / "one", *options)[0] == 0
    monkeypatch.setattr(runs, "SIMULATE_CHUNK", 4)
    assert run(capsys, "simulate", "--out", tmp_path / "many", *options)[0] == 0
    for name in ("joints.csv", "imposed_vs_simulated.csv", "efforts_applied.csv", "events.csv"):
        assert (tmp_path / "many" / name).read_bytes() == (tmp_path / "one" / name).read_bytes(), name


def test_table_writer_streams_what_write_table_writes(tmp_path):
    rng = np.random.default_rng(3)
    t = np.linspace(0.0, 1.0, 23)
    data = rng.normal(size=(23, 5)) * 10.0 ** rng.integers(-300, 300, size=(23, 5))
    whole = write_table(tmp_path / "whole.csv", t, list("abcde"), data)
    with TableWriter(tmp_path / "parts.csv", list("abcde")) as w:
        for k in range(0, 23, 5):
            w.append(t[k:k + 5], data[k:k + 5])
    assert (tmp_path / "parts.csv").read_bytes() == whole.read_bytes()
    assert w.rows == 23 and w.bytes == whole.stat().st_size
    cols, back = read_csv(tmp_path / "parts.csv")
    assert np.array_equal(back[:, 1:], data)


def test_table_writer_leaves_nothing_on_failure(tmp_path):
    with pytest.raises(RuntimeError), TableWriter(tmp_path / "x.csv", ["a"]) as w:
        w.append([0.0], [[1.0]])
        raise RuntimeError("interrupted")
    assert list(tmp_path.iterdir()) == []
    w = TableWriter(tmp_path / "y.csv", ["a"])
    w.append([0.0], [[1.0]])
    w.abort()
    assert list(tmp_path.iterdir()) == []


def test_sizer_in_chunks_equals_one_call():
    """Peaks, their times and exceedance runs carried across chunk boundaries
    (runs that straddle a boundary, start or end on one)."""
    model = load_model()
    rng = np.random.default_rng(11)
    n = 157
    t = np.linspace(0.0, 1.56, n)
    eff = rng.normal(size=(n, 13)) * np.r_[np.full(8, 0.5), np.full(5, 60.0)]
    rates = rng.normal(size=(n, 13)) * np.r_[np.full(8, 4.0), np.full(5, 0.012)]
    eff[40:60, 1] = 2.0  # a long run over the boundaries at 50
    rates[:, 9] = 0.015  # at the nominal speed throughout: beyond the force-speed line
    whole = size_actuators(model, t, eff, rates)
    for size in (1, 10, 50, 156):
        sizer = Sizer(model)
        for k in range(0, n, size):
            sizer.add(t[k:k + size], eff[k:k + size], rates[k:k + size])
        assert sizer.reports() == whole, size
    assert whole[1].intervals and any(a <= t[45] and b >= t[55] for a, b in whole[1].intervals)
    assert whole[9].force_speed_intervals == ((0.0, 1.56),)


# --------------------------------------------------------------------------- plots of a long run


def test_plot_indices():
    assert np.array_equal(plots.plot_indices(5, 10), np.arange(5))
    k = plots.plot_indices(100_001, 4000)
    assert k.size == 4000 and k[0] == 0 and k[-1] == 100_000 and np.all(np.diff(k) > 0)
    assert np.diff(k).max() - np.diff(k).min() <= 1  # evenly spaced


def test_long_run_is_plotted_from_a_bounded_number_of_samples(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(plots, "PLOT_SAMPLES", 20)
    rc, out, err = run(capsys, "scenario", "--out", tmp_path / "o", "--dt", "0.01", "--tables", "efforts")
    assert rc == 0, err
    assert "plots:    drawn from 20 of the 81 samples, evenly spaced" in out
    assert len(list((tmp_path / "o").glob("*.png"))) == 15
    assert sorted(p.name for p in (tmp_path / "o").glob("*.csv")) == ["efforts.csv"]
    rc, out, err = run(capsys, "simulate", "--out", tmp_path / "s", "--t-end", "0.2", "--dt", "0.01")
    assert rc == 0, err
    assert len(list((tmp_path / "s").glob("*.png"))) == 14


def test_tables_option(tmp_path, capsys):
    rc, _, err = run(capsys, "scenario", "--out", tmp_path / "o", "--dt", "0.1", "--no-plots",
                     "--tables", "joints,efforts.csv")
    assert rc == 0, err
    assert sorted(p.name for p in (tmp_path / "o").iterdir()) == ["efforts.csv", "joints.csv"]
    with pytest.raises(SystemExit) as exc:
        main(["scenario", "--out", str(tmp_path / "x"), "--tables", "joints,bogus"])
    assert exc.value.code == 2 and "expected a comma-separated list of joints, points" in capsys.readouterr().err
    rc, _, err = run(capsys, "scenario", "--out", tmp_path / "y", "--no-dynamics", "--tables", "reactions")
    assert rc == 2 and "--tables efforts and reactions need the dynamics" in err


# --------------------------------------------------------------------------- the output size


def test_large_output_is_announced(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(export.Tables, "ANNOUNCE_BYTES", 0.0)  # 801 samples, the first chunk of 200 written
    rc, _, err = run(capsys, "scenario", "--out", tmp_path / "o", "--no-plots")
    assert rc == 0
    assert err.startswith("handarm: writing about ") and "(joints.csv, points.csv, efforts.csv, reactions.csv)" in err
    size = float(err.split("about ")[1].split(" MB")[0]) * 1e6
    actual = sum((tmp_path / "o" / n).stat().st_size for n in TABLES)
    assert abs(size - actual) < 0.05 * actual  # estimated from the first chunk to within 5 %
    rc, _, err = run(capsys, "scenario", "--out", tmp_path / "q", "--no-plots", "--quiet")
    assert rc == 0 and err == ""


def test_output_that_cannot_fit_is_refused_and_leaves_nothing(tmp_path, capsys, monkeypatch):
    import shutil
    from collections import namedtuple

    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr(shutil, "disk_usage", lambda path: usage(10**6, 10**6 - 1000, 1000))
    out = tmp_path / "o"
    rc, _, err = run(capsys, "scenario", "--out", out, "--dt", "0.001", "--no-plots")
    assert rc == 2
    line = err.strip().splitlines()[-1]
    assert line.startswith("handarm: error: the tables (joints.csv, points.csv, efforts.csv, reactions.csv) need "
                           "about ") and "only 0.00 MB are free" in line and "choose a larger --dt" in line
    assert list(out.iterdir()) == []  # no table, no temporary file


# --------------------------------------------------------------------------- bounded memory


def _peak_rss_mb(tmp_path, argv):
    """Peak resident memory (MB) of one `handarm` run in a fresh process."""
    # VmHWM: the peak of this process's own memory (ru_maxrss would carry over
    # the peak of the forking pytest process, which exec does not reset)
    code = ("import sys\n"
            "from handarm_ros.cli import main\n"
            f"rc = main({[str(a) for a in argv]!r})\n"
            "hwm = next(ln for ln in open('/proc/self/status') if ln.startswith('VmHWM:')).split()[1]\n"
            "print('PEAK', hwm, file=sys.stderr)\n"
            "sys.exit(rc)\n")
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, env=env,
                          timeout=300, stdin=subprocess.DEVNULL, check=False)
    assert proc.returncode == 0, proc.stderr
    return int(proc.stderr.split("PEAK")[-1].split()[0]) / 1024.0


def test_memory_does_not_grow_with_the_duration(tmp_path):
    """The peak memory is that of one chunk, whatever the duration: between
    0.8 s and 4 s (5 x the samples) it grows by less than 40 MB, where a
    scenario held whole (~0.47 MB a sample) would take ~750 MB more."""
    short = long_scenario(tmp_path / "short.yaml", 1)
    long = long_scenario(tmp_path / "long.yaml", 5)
    peaks = {}
    for name, path in (("short", short), ("long", long)):
        peaks[name] = _peak_rss_mb(tmp_path, ["scenario", "--out", f"s_{name}", "--scenario", path, "--dt",
                                              "0.002", "--no-plots", "--tables", "efforts,joints", "--quiet"])
        # coupled: the closed loop follows any length (an open-loop replay drifts off: docs/dynamics.md)
        peaks["sim_" + name] = _peak_rss_mb(tmp_path, ["simulate", "--out", f"r_{name}", "--scenario", path,
                                                       "--coupled", "--control-rate", "250", "--no-plots",
                                                       "--quiet"])
    assert peaks["long"] - peaks["short"] < 40.0, peaks
    assert peaks["sim_long"] - peaks["sim_short"] < 40.0, peaks
    _, data = read_csv(tmp_path / "s_long" / "efforts.csv")
    assert data.shape == (2001, 27) and data[-1, 0] == pytest.approx(4.0, abs=1e-12)
    _, data = read_csv(tmp_path / "r_long" / "imposed_vs_simulated.csv")
    assert data.shape[0] == 4001


# --------------------------------------------------------------------------- progress


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def test_progress_on_a_terminal_rewrites_one_line():
    stream = _Terminal()
    p = cli.Progress("simulate", 0.0, 10.0, stream=stream)
    p.next = 0.0  # due now
    p.wall0 -= 2.0  # two seconds in
    p.update(4.0)
    text = stream.getvalue()
    assert text.startswith("\rsimulate [##########") and text.endswith("\033[K")
    assert "t = 4 of 10 s (40 %), 2 simulated s per wall s, 0:02 elapsed, 0:03 left" in text
    p.close()
    assert stream.getvalue().endswith("\r\033[K")  # the line is cleared at the end


def test_progress_in_a_log_is_a_plain_line_every_interval(monkeypatch):
    stream = io.StringIO()
    p = cli.Progress("scenario", 0.0, 8.0, stream=stream)
    p.update(1.0)
    assert stream.getvalue() == ""  # a short run says nothing
    p.next = 0.0
    p.update(2.0)
    line = stream.getvalue()
    assert line.startswith("handarm: scenario: t = 2 of 8 s (25 %)") and line.endswith(" left\n") and "\r" not in line
    quiet = io.StringIO()
    q = cli.Progress("scenario", 0.0, 8.0, stream=quiet, quiet=True)
    q.next = 0.0
    q.update(2.0)
    assert quiet.getvalue() == ""


def test_progress_lines_from_the_commands(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(cli.Progress, "PLAIN_INTERVAL", 0.0)
    rc, _, err = run(capsys, "scenario", "--out", tmp_path / "a", "--dt", "0.01", "--no-plots")
    assert rc == 0 and "handarm: scenario: t = 0.8 of 0.8 s (100 %)" in err
    rc, _, err = run(capsys, "simulate", "--out", tmp_path / "b", "--t-end", "0.1", "--dt", "0.01", "--no-plots")
    assert rc == 0 and "handarm: simulate: t = " in err and "simulated s per wall s" in err
    for command in (["scenario", "--dt", "0.01"], ["simulate", "--t-end", "0.1", "--dt", "0.01"]):
        rc, _, err = run(capsys, *command[:1], "--out", tmp_path / "q", *command[1:], "--no-plots", "--quiet")
        assert rc == 0 and err == "", err


def test_first_use_compilation_is_announced(capsys, monkeypatch):
    model = load_model()
    from handarm_ros.core import warmup

    monkeypatch.setattr(warmup, "cache_is_cold", lambda: True)  # as if no cache were on disk
    cli_simulate._prepare_kernels(model, None, quiet=False)
    err = capsys.readouterr().err
    assert err.startswith(f"handarm: compiling the kernels (numba, first use: {warmup.COLD_START}; cached for later "
                          "runs)")
    cli_simulate._prepare_kernels(model, None, quiet=True)
    assert capsys.readouterr().err == ""
    assert list(CONTROL_NAMES)  # the model's names are the table's
