"""Rewrite the build-machine paths baked into the ROS 2 wheels' CMake export files.

The ROS 2 Kilted wheels on PyPI were built in a manylinux container, and some of their CMake
export files (``share/*/cmake/export_*__rosidl_generator_pyExport.cmake``) name that machine's
Python include directory and numpy include directory, e.g.
``/opt/python/cp311-cp311/include/python3.11``. CMake refuses to generate a project that imports
a target whose include directory does not exist, so ``rosidl_generate_interfaces`` fails.

This script rewrites those paths, inside the given prefix only, to this interpreter's include
directory (``sysconfig``) and ``numpy.get_include()``. It is idempotent: a second run finds
nothing to change. Run it with the environment's own Python::

    .venv/bin/python tools/fix_ros_wheel_paths.py .venv

Exit status 0 on success (also when nothing needed changing), 1 with a one-line error when a
baked-in path is of a kind this script does not know.
"""

import argparse
import re
import sys
import sysconfig
from pathlib import Path

BAKED = re.compile(r'/opt/python/cp\d+-cp\d+[^;"\s)]*')
NUMPY_INCLUDE = re.compile(r'/site-packages/numpy/(_core/|core/)?include$')
PYTHON_INCLUDE = re.compile(r'/include/python\d+\.\d+[a-z]*$')


class UnknownPathError(Exception):
    """A baked-in path that is neither the Python nor the numpy include directory."""


def replacement_for(path, python_include, numpy_include):
    """Return this machine's equivalent of one baked-in build-machine path."""
    if NUMPY_INCLUDE.search(path):
        return numpy_include
    if PYTHON_INCLUDE.search(path):
        return python_include
    raise UnknownPathError(f'unknown baked-in path {path!r}')


def fix_text(text, python_include, numpy_include):
    """Return ``text`` with every baked-in path replaced, and the number of replacements."""
    count = 0

    def substitute(match):
        nonlocal count
        count += 1
        return replacement_for(match.group(0), python_include, numpy_include)

    return BAKED.sub(substitute, text), count


def fix_prefix(prefix, python_include, numpy_include):
    """Fix every CMake file under ``prefix/share/*/cmake``; return the list of changed files."""
    changed = []
    for path in sorted(prefix.glob('share/*/cmake/*.cmake')):
        text = path.read_text()
        if '/opt/python/' not in text:
            continue
        new_text, count = fix_text(text, python_include, numpy_include)
        if count and new_text != text:
            path.write_text(new_text)
            changed.append(path)
    return changed


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('prefix', type=Path, help='the environment prefix (the venv directory)')
    args = parser.parse_args(argv)
    if not (args.prefix / 'share').is_dir():
        print(f'fix_ros_wheel_paths: {args.prefix}/share does not exist', file=sys.stderr)
        return 1
    import numpy

    python_include = sysconfig.get_paths()['include']
    numpy_include = numpy.get_include()
    for needed in (python_include, numpy_include):
        if not Path(needed).is_dir():
            print(f'fix_ros_wheel_paths: include directory {needed} does not exist',
                  file=sys.stderr)
            return 1
    try:
        changed = fix_prefix(args.prefix, python_include, numpy_include)
    except UnknownPathError as error:
        print(f'fix_ros_wheel_paths: {error}', file=sys.stderr)
        return 1
    print(f'fix_ros_wheel_paths: rewrote {len(changed)} CMake file(s) in {args.prefix}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
