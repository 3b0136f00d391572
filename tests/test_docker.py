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
    'matplotlib': 'python3-matplotlib', 'pytest': 'python3-pytest', 'numba': 'python3-numba',
    'colcon-common-extensions': 'python3-colcon-common-extensions',
}
_PROVIDED_BY_ROS_BASE = {'flake8', 'pydocstyle', 'ruff'}


def _parse(text):
    """
    Return the Dockerfile's instructions as (KEYWORD, arguments) pairs.

    As Docker reads it: comment lines (first non-blank character ``#``) are dropped, also
    inside a continued instruction, then backslash continuations are joined.
    """
    lines = [line for line in text.splitlines() if not line.lstrip().startswith('#')]
    joined = re.sub(r'\\\n', ' ', '\n'.join(lines))
    return [(line.split(None, 1)[0].upper(), line.split(None, 1)[1] if ' ' in line.strip()
             else '') for line in joined.splitlines() if line.strip()]


INSTRUCTIONS = _parse(TEXT)


def _instructions(keyword):
    return [args for key, args in INSTRUCTIONS if key == keyword]


def _installed(installer):
    """Return the package names the RUN instructions install with ``installer`` (apt or pip)."""
    pattern = r'apt-get install' if installer == 'apt' else r'pip install'
    names = set()
    for command in _instructions('RUN'):
        for part in re.split(r'&&|;', command):
            if re.search(pattern, part):
                words = part.split(pattern.split()[-1], 1)[1].split()
                names |= {re.split(r'[\[<>=]', w.strip('"\''))[0].lower()
                          for w in words if not w.startswith('-')}
    return names


APT = _installed('apt')
PIP = _installed('pip')


def test_dockerfile_parser_ignores_comments_and_joins_continuations():
    parsed = _parse('# RUN pip install fake\nRUN pip install a \\\n# b\n    c\nENV X=1\n')
    assert parsed == [('RUN', 'pip install a      c'), ('ENV', 'X=1')]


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
        assert (apt and apt in APT) or name in PIP, \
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
                        assert name in APT, f'{package_xml.parent.name}: {name} not in Dockerfile'
                    continue
                apt = 'ros-jazzy-' + name.replace('_', '-')
                assert apt in APT, f'{package_xml.parent.name} needs {name}: add {apt}'


def test_entrypoint_sources_ros_and_the_workspace():
    entry = (REPO / 'docker' / 'entrypoint.sh').read_text()
    assert 'source /opt/ros/jazzy/setup.bash' in entry
    assert 'source /ws/install/setup.bash' in entry
    assert any('ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST' in env.split()
               for env in _instructions('ENV'))
