"""tools/fix_ros_wheel_paths.py rewrites the wheels' baked-in paths, idempotently."""

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SPEC = importlib.util.spec_from_file_location('fix_ros_wheel_paths',
                                              ROOT / 'tools' / 'fix_ros_wheel_paths.py')
fix = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(fix)

BAKED = ('  INTERFACE_INCLUDE_DIRECTORIES "/opt/python/cp311-cp311/include/python3.11;'
         '/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include"\n')


def test_rewrites_python_and_numpy_include():
    text, count = fix.fix_text(BAKED, '/py/include', '/np/include')
    assert count == 2
    assert text == '  INTERFACE_INCLUDE_DIRECTORIES "/py/include;/np/include"\n'
    assert fix.fix_text(text, '/py/include', '/np/include') == (text, 0)


def test_unknown_baked_path_is_an_error():
    with pytest.raises(fix.UnknownPathError):
        fix.fix_text('"/opt/python/cp311-cp311/lib/libfoo.so"', '/py', '/np')


def test_prefix_fix_is_idempotent(tmp_path):
    cmake = tmp_path / 'share' / 'pkg' / 'cmake' / 'export_pkg__rosidl_generator_pyExport.cmake'
    cmake.parent.mkdir(parents=True)
    cmake.write_text(BAKED)
    assert fix.fix_prefix(tmp_path, '/py', '/np') == [cmake]
    assert fix.fix_prefix(tmp_path, '/py', '/np') == []
    assert '/opt/python' not in cmake.read_text()


def test_the_environment_was_fixed():
    leftovers = [p for p in Path(sys.prefix).glob('share/*/cmake/*.cmake')
                 if '/opt/python/' in p.read_text()]
    assert leftovers == []


def test_cli_rejects_a_prefix_without_share(tmp_path):
    result = subprocess.run([sys.executable, ROOT / 'tools' / 'fix_ros_wheel_paths.py',
                             tmp_path], capture_output=True, text=True, timeout=60)
    assert result.returncode == 1
    assert result.stderr.strip().count('\n') == 0 and 'share does not exist' in result.stderr
