"""Install tests: the package must build and run both ways it is shipped.

a. `colcon build` (ROS 2 workspace, ament_python): scripts in
   lib/handarm_ros so `ros2 run handarm_ros handarm` finds them.
b. `pip install` into a venv: `handarm` on the venv's bin/.

Both install from a clean copy of the source, never from the work tree
itself: setuptools writes build/ and *.egg-info next to setup.py, and a stale
build/lib would ship modules that no longer exist in the source.
"""
import glob
import importlib.util
import os
from pathlib import Path
import shutil
import site
import subprocess
import sys

import pytest

REPO = Path(__file__).resolve().parents[1]
PKG = 'handarm_ros'

# What a ROS workspace (or an sdist) needs; the rest of the repo is not shipped.
SOURCE_ITEMS = ['package.xml', 'setup.py', 'setup.cfg', 'resource', PKG,
                'config', 'launch', 'README.md']
IGNORE = shutil.ignore_patterns('.venv', 'venv', 'build', 'install', 'log',
                                '.git', '__pycache__', '*.pyc', '*.egg-info',
                                '.pytest_cache')

BUILD_TIMEOUT = 300
RUN_TIMEOUT = 60
# The install tree has no numba cache: its first bringup compiles every kernel the nodes use, two or three minutes on a
# quiet machine and several on a loaded 2-core one (the bringup says so on stderr).
COLD_START_TIMEOUT = 360


def _copy_source(dest):
    dest.mkdir(parents=True)
    for name in SOURCE_ITEMS:
        src = REPO / name
        if src.is_dir():
            shutil.copytree(src, dest / name, ignore=IGNORE)
        elif src.is_file():
            shutil.copy2(src, dest / name)
    return dest


def _source_yamls(src_root):
    names = sorted(p.name for p in (src_root / 'config').glob('*.yaml'))
    assert names, 'config/ has no *.yaml: nothing to install as default config'
    return names


def _clean_env(**extra):
    env = dict(os.environ)
    # A sourced ROS workspace or a stray PYTHONPATH would mask what is tested.
    for var in ('PYTHONPATH', 'PYTHONHOME', 'AMENT_PREFIX_PATH',
                'COLCON_PREFIX_PATH', 'CMAKE_PREFIX_PATH', 'PIP_REQUIRE_VIRTUALENV'):
        env.pop(var, None)
    env.update(PIP_NO_INPUT='1', PIP_DISABLE_PIP_VERSION_CHECK='1',
               PYTHONNOUSERSITE='1')
    env.update(extra)
    return env


def _run(cmd, timeout, **kw):
    proc = subprocess.run([str(c) for c in cmd], capture_output=True, text=True,
                          timeout=timeout, stdin=subprocess.DEVNULL, check=False, **kw)
    return proc


def _explain(proc):
    return (f'command: {proc.args}\nrc={proc.returncode}\n'
            f'--- stdout ---\n{proc.stdout}\n--- stderr ---\n{proc.stderr}')


def _assert_share(prefix, src_root):
    share = prefix / 'share' / PKG
    assert (share / 'package.xml').is_file()
    assert (prefix / 'share/ament_index/resource_index/packages' / PKG).is_file()
    installed = sorted(p.name for p in (share / 'config').glob('*.yaml'))
    assert installed == _source_yamls(src_root)


def _assert_all_modules_installed(src_root, site_dir):
    # Catches a subpackage left without __init__.py: find_packages() skips it,
    # so an editable install works while every real install lacks it.
    def modules(root):
        return {p.relative_to(root).as_posix() for p in (root / PKG).rglob('*.py')
                if '__pycache__' not in p.parts}
    missing = sorted(modules(src_root) - modules(Path(site_dir)))
    assert not missing, (f'not installed: {missing} '
                         '(a package directory without __init__.py?)')


def test_colcon_build_installs_ros_layout(tmp_path):
    if importlib.util.find_spec('colcon_core') is None:
        pytest.skip('colcon is not importable from this interpreter '
                    '(pip install -r requirements-dev.txt)')
    ws = tmp_path / 'ws'
    _copy_source(ws / 'src' / PKG)
    # Same interpreter as the tests, so colcon builds with this venv's setuptools.
    colcon = [sys.executable, '-c',
              'import sys; from colcon_core.command import main; '
              'sys.exit(main(argv=sys.argv[1:]))']
    env = _clean_env(COLCON_HOME=str(tmp_path / 'colcon_home'))
    proc = _run(colcon + ['build', '--base-paths', 'src',
                          '--event-handlers', 'console_direct+'],
                BUILD_TIMEOUT, cwd=ws, env=env)
    assert proc.returncode == 0, _explain(proc)

    prefix = ws / 'install' / PKG
    exe = prefix / 'lib' / PKG / 'handarm'
    assert exe.is_file(), _explain(proc)
    assert os.access(exe, os.X_OK)
    _assert_share(prefix, ws / 'src' / PKG)

    site_dirs = glob.glob(str(prefix / 'lib' / 'python3*' / 'site-packages'))
    assert len(site_dirs) == 1, site_dirs
    _assert_all_modules_installed(ws / 'src' / PKG, site_dirs[0])
    # What `source install/setup.bash` would put on PYTHONPATH. cwd is outside
    # the source tree so only the installed copy can be imported.
    run_env = _clean_env(PYTHONPATH=site_dirs[0])
    elsewhere = tmp_path / 'elsewhere'
    elsewhere.mkdir()
    where = _run([sys.executable, '-c', f'import {PKG}; print({PKG}.__file__)'],
                 RUN_TIMEOUT, cwd=elsewhere, env=run_env)
    assert where.returncode == 0, _explain(where)
    assert Path(where.stdout.strip()).resolve().is_relative_to(prefix.resolve()), where.stdout

    proc = _run([exe, '--help'], RUN_TIMEOUT, cwd=elsewhere, env=run_env)
    assert proc.returncode == 0, _explain(proc)
    assert 'scenario' in proc.stdout, _explain(proc)

    # Every node is where `ros2 run handarm_ros <node>` looks, and so are the
    # launch file and the nodes' parameters.
    for node in NODE_EXECUTABLES:
        assert os.access(prefix / 'lib' / PKG / node, os.X_OK), node
    assert (prefix / 'share' / PKG / 'launch' / 'handarm.launch.py').is_file()
    assert (prefix / 'share' / PKG / 'config' / 'nodes.yaml').is_file()
    # The main job from the install tree: the suite in one process, reading the
    # installed config/nodes.yaml, every stream flowing (needs rclpy: isolated).
    if os.environ.get('HANDARM_NET_ISOLATED') == '1':
        # AMENT_PREFIX_PATH as `source install/setup.bash` sets it; the share
        # directory is found under the prefix the package is installed in.
        proc = _run([prefix / 'lib' / PKG / 'bringup', '--duration', '3'], COLD_START_TIMEOUT,
                    cwd=elsewhere, env=dict(run_env, AMENT_PREFIX_PATH=str(prefix)))
        assert proc.returncode == 0, _explain(proc)
        last = [ln for ln in proc.stdout.splitlines() if ln.startswith('t=')][-1]
        assert 'efforts    0 Hz' not in last and 'joint_states    0 Hz' not in last, last


NODE_EXECUTABLES = ('trajectory_generator', 'hardware_sim', 'kinematics', 'inverse_dynamics', 'bringup',
                    'vibration_monitor')


def _can_build_wheels():
    # --no-build-isolation builds with this interpreter's setuptools, which
    # needs bdist_wheel: built in since setuptools 70.1, else the wheel package.
    try:
        from setuptools.command import bdist_wheel  # noqa: F401
        return True
    except ImportError:
        return importlib.util.find_spec('wheel') is not None


def test_pip_install_into_venv(tmp_path):
    if not _can_build_wheels():
        pytest.fail('this interpreter cannot build wheels (setuptools<70.1 and no '
                    'wheel package): run tools/setup / pip install -r requirements-dev.txt')
    base_python = getattr(sys, '_base_executable', None) or sys.executable
    venv = tmp_path / 'venv'
    # --without-pip: pip (and setuptools for --no-build-isolation) come from
    # this interpreter's site-packages via the .pth below; faster, and works
    # where ensurepip is missing.
    proc = _run([base_python, '-m', 'venv', '--without-pip', venv], RUN_TIMEOUT)
    vpy = venv / 'bin' / 'python'
    if proc.returncode != 0 or not vpy.exists():
        pytest.skip(f'cannot create a venv with {base_python}: {proc.stderr.strip()}')
    vsite = _run([vpy, '-c', 'import sysconfig; print(sysconfig.get_paths()["purelib"])'],
                 RUN_TIMEOUT)
    assert vsite.returncode == 0, _explain(vsite)
    # Appended after the venv's own site-packages, so the freshly installed
    # handarm_ros wins over this venv's (editable) one. Lines of a .pth are
    # plain sys.path entries: the other venv's own .pth hooks do not run.
    parent_sites = [p for p in site.getsitepackages() if os.path.isdir(p)]
    (Path(vsite.stdout.strip()) / '_parent_site.pth').write_text(
        ''.join(p + '\n' for p in parent_sites))

    src = _copy_source(tmp_path / 'src')
    env = _clean_env()
    # --no-index/--no-deps/--no-build-isolation: no network, nothing but this
    # package gets installed; --ignore-installed: never touch the parent venv's
    # copy that is visible through the .pth.
    proc = _run([vpy, '-m', 'pip', 'install', '--no-index', '--no-deps',
                 '--no-build-isolation', '--ignore-installed', src],
                BUILD_TIMEOUT, env=env)
    assert proc.returncode == 0, _explain(proc)

    exe = venv / 'bin' / 'handarm'
    assert exe.is_file(), ('pip did not put the console script on the venv bin/\n'
                           + _explain(proc))
    assert os.access(exe, os.X_OK)

    elsewhere = tmp_path / 'elsewhere'
    elsewhere.mkdir()
    run = _run([exe, '--help'], RUN_TIMEOUT, cwd=elsewhere, env=env)
    assert run.returncode == 0, _explain(run)
    assert 'scenario' in run.stdout, _explain(run)

    where = _run([vpy, '-c', f'import {PKG}; print({PKG}.__file__)'],
                 RUN_TIMEOUT, cwd=elsewhere, env=env)
    assert where.returncode == 0, _explain(where)
    assert Path(where.stdout.strip()).resolve().is_relative_to(venv.resolve()), where.stdout
    _assert_all_modules_installed(src, vsite.stdout.strip())
    _assert_share(venv, src)
