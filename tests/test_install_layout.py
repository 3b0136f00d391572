"""Each package installs where ``ros2 run`` and ament look, and its metadata agrees with itself."""

import ast
import os
from pathlib import Path
import xml.etree.ElementTree as ET

import pytest

REPO = Path(__file__).resolve().parents[1]
SRC = REPO / 'src'
PYTHON_PACKAGES = sorted(p.parent.name for p in SRC.glob('*/setup.py'))
ALL_PACKAGES = sorted(p.parent.name for p in SRC.glob('*/package.xml'))


def _setup_call(pkg):
    """Return the keyword arguments of the setup() call of ``src/<pkg>/setup.py`` (literals)."""
    tree = ast.parse((SRC / pkg / 'setup.py').read_text())
    constants = {}
    for node in tree.body:
        if isinstance(node, ast.Assign) and isinstance(node.value, ast.Constant):
            constants[node.targets[0].id] = node.value.value
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and getattr(node.func, 'id', '') == 'setup':
            kwargs = {}
            for kw in node.keywords:
                if isinstance(kw.value, ast.Name):
                    kwargs[kw.arg] = constants[kw.value.id]
                else:
                    try:
                        kwargs[kw.arg] = ast.literal_eval(kw.value)
                    except ValueError:
                        kwargs[kw.arg] = None
            return kwargs
    raise AssertionError(f'no setup() call in {pkg}/setup.py')


def _package_xml(pkg):
    root = ET.parse(SRC / pkg / 'package.xml').getroot()
    return root


def _console_scripts(pkg):
    entry_points = _setup_call(pkg).get('entry_points') or {}
    return [spec.split('=')[0].strip() for spec in entry_points.get('console_scripts', [])]


def test_workspace_has_the_packages_the_design_names():
    for pkg in ['msbs_interfaces', 'msbs_core', 'msbs_plant_node', 'msbs_sensor_node',
                'msbs_controller_node', 'msbs_bringup', 'msbs_analysis']:
        assert pkg in ALL_PACKAGES


@pytest.mark.parametrize('pkg', ALL_PACKAGES)
def test_package_xml_is_format_3_with_a_real_maintainer_email(pkg):
    root = _package_xml(pkg)
    assert root.get('format') == '3'
    assert root.findtext('name') == pkg
    email = root.find('maintainer').get('email')
    assert '@' in email and not email.endswith(('example.com', 'todo.todo', 'TODO'))


@pytest.mark.parametrize('pkg', PYTHON_PACKAGES)
def test_package_xml_and_setup_py_agree_on_name_and_version(pkg):
    root = _package_xml(pkg)
    setup = _setup_call(pkg)
    assert setup['name'] == root.findtext('name') == pkg
    assert setup['version'] == root.findtext('version')
    assert root.find('export/build_type').text == 'ament_python'
    assert (SRC / pkg / 'resource' / pkg).is_file()
    setup_cfg = (SRC / pkg / 'setup.cfg').read_text()
    assert f'install_scripts=$base/lib/{pkg}' in setup_cfg


@pytest.mark.parametrize('pkg', PYTHON_PACKAGES)
def test_executables_are_installed_under_lib_of_their_package(pkg, install_base):
    for exe in _console_scripts(pkg):
        path = install_base / pkg / 'lib' / pkg / exe
        assert path.is_file(), f'{path} missing (ros2 run {pkg} {exe} would fail)'
        assert os.access(path, os.X_OK), f'{path} not executable'


def test_each_node_package_has_one_console_script_per_node():
    assert _console_scripts('msbs_plant_node') == ['plant_node']
    assert _console_scripts('msbs_sensor_node') == ['sensor_node']
    assert _console_scripts('msbs_controller_node') == ['controller_node']
    assert 'recorder_node' in _console_scripts('msbs_bringup')


@pytest.mark.parametrize('pkg', ALL_PACKAGES)
def test_package_is_registered_in_the_ament_index(pkg, install_base):
    marker = install_base / pkg / 'share' / 'ament_index' / 'resource_index' / 'packages' / pkg
    assert marker.is_file()
    assert (install_base / pkg / 'share' / pkg / 'package.xml').is_file()


@pytest.mark.parametrize('pkg', PYTHON_PACKAGES)
def test_config_files_are_installed_to_share_config(pkg, install_base):
    configs = sorted(p.name for p in (SRC / pkg).glob('**/config/*.yaml'))
    share_config = install_base / pkg / 'share' / pkg / 'config'
    installed = sorted(p.name for p in share_config.glob('*.yaml'))
    assert installed == configs


def test_interface_definitions_are_installed(install_base):
    share = install_base / 'msbs_interfaces' / 'share' / 'msbs_interfaces' / 'msg'
    for msg in (SRC / 'msbs_interfaces' / 'msg').glob('*.msg'):
        assert (share / msg.name).read_text() == msg.read_text()
