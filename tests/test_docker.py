"""
Static checks of docker/Dockerfile (there is no Docker engine on the CI machines).

The image must build the same workspace with the same dependencies as `make setup`.
"""

from pathlib import Path
import re
import xml.etree.ElementTree as ET

REPO = Path(__file__).resolve().parents[1]
DOCKERFILE = REPO / 'docker' / 'Dockerfile'
TEXT = DOCKERFILE.read_text()

# requirements.in names that are not Python runtime dependencies of the packages (the ROS wheels
# are what the base image provides natively; colcon/linters come from apt).
_PIP_TO_APT = {
    'numpy': 'python3-numpy', 'scipy': 'python3-scipy', 'pyyaml': 'python3-yaml',
    'matplotlib': 'python3-matplotlib', 'pytest': 'python3-pytest',
    'colcon-common-extensions': 'python3-colcon-common-extensions',
}
_PROVIDED_BY_ROS_BASE = {'flake8', 'pydocstyle', 'ruff'}


def _instructions(keyword):
    joined = re.sub(r'\\\n', ' ', TEXT)
    return [line.split(None, 1)[1] for line in joined.splitlines()
            if line.strip().startswith(keyword + ' ')]


def test_image_is_based_on_the_official_ros2_jazzy_image():
    assert _instructions('FROM')[0].startswith('ros:jazzy')


def test_every_path_the_dockerfile_copies_exists():
    for args in _instructions('COPY'):
        sources = args.split()[:-1]
        for source in sources:
            assert (REPO / source).exists(), f'COPY {source}: no such path in the repository'


def test_python_dependencies_match_the_setup_requirements():
    wanted = set()
    for line in (REPO / 'requirements' / 'requirements.in').read_text().splitlines():
        name = re.split(r'[\[<>=]', line.strip())[0].lower()
        if name and not name.startswith('ros-jazzy-') and name not in _PROVIDED_BY_ROS_BASE:
            wanted.add(name)
    for name in sorted(wanted):
        apt = _PIP_TO_APT.get(name)
        assert (apt and apt in TEXT) or re.search(rf'\b{re.escape(name)}\b', TEXT), \
            f'{name} (requirements/requirements.in) is not installed by the Dockerfile'


def test_every_ros_dependency_of_every_package_is_installed_or_built():
    own = {p.parent.name for p in (REPO / 'src').glob('*/package.xml')}
    for package_xml in (REPO / 'src').glob('*/package.xml'):
        root = ET.parse(package_xml).getroot()
        for tag in ('depend', 'exec_depend', 'build_depend', 'buildtool_depend'):
            for dep in root.iter(tag):
                name = dep.text.strip()
                if name in own or name.startswith('python3-'):
                    if name.startswith('python3-'):
                        assert name in TEXT, f'{package_xml.parent.name}: {name} not in Dockerfile'
                    continue
                apt = 'ros-jazzy-' + name.replace('_', '-')
                assert apt in TEXT, f'{package_xml.parent.name} needs {name}: add {apt}'


def test_entrypoint_sources_ros_and_the_workspace():
    entry = (REPO / 'docker' / 'entrypoint.sh').read_text()
    assert 'source /opt/ros/jazzy/setup.bash' in entry
    assert 'source /ws/install/setup.bash' in entry
    assert 'ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST' in TEXT
