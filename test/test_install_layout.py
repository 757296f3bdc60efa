"""The environment is laid out as ament expects: both packages in the index, the package's
share directory and metadata current with setup.py."""

import ast
import os
from pathlib import Path

from ament_index_python.packages import get_package_prefix, get_package_share_directory

from planar_batting_ros import launching

ROOT = Path(__file__).resolve().parents[1]


def declared_in_setup_py():
    tree = ast.parse((ROOT / 'setup.py').read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and getattr(node.targets[0], 'id', '') == 'CONSOLE_SCRIPTS':
            return ast.literal_eval(node.value)
    raise AssertionError('setup.py has no CONSOLE_SCRIPTS list')


def test_both_packages_are_in_the_ament_index():
    prefix = os.environ['AMENT_PREFIX_PATH'].split(os.pathsep)[0]
    assert get_package_prefix('planar_batting_ros') == prefix
    assert get_package_prefix('planar_batting_msgs') == prefix


def test_share_directory_has_package_xml():
    share = Path(get_package_share_directory('planar_batting_ros'))
    assert (share / 'package.xml').read_text() == (ROOT / 'package.xml').read_text()
    msgs_share = Path(get_package_share_directory('planar_batting_msgs'))
    assert (msgs_share / 'msg' / 'Belief.msg').is_file()


def test_installed_metadata_matches_setup_py():
    declared = dict(e.replace(' ', '').split('=') for e in declared_in_setup_py())
    assert launching.declared_executables() == declared, 'stale install: run make install'


def test_package_is_imported_from_this_tree():
    import planar_batting_ros

    assert Path(planar_batting_ros.__file__).resolve().parent == ROOT / 'planar_batting_ros'
