"""
Static checks of the launch file: ``launch`` is not installable here, so nothing starts it.

What its AST declares is checked: the same executables and node names as the scenario runner
(the composed ``graph`` without a name, which would rename all of its nodes, or the three loop
executables), every package, executable and installed file it names exists, and every parameter
it passes is declared by the node it passes it to.
"""

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
LAUNCH = REPO / 'src' / 'msbs_bringup' / 'launch' / 'msbs_graph.launch.py'
TREE = ast.parse(LAUNCH.read_text())


def _node_calls():
    calls = []
    for node in ast.walk(TREE):
        if isinstance(node, ast.Call) and getattr(node.func, 'id', '') == 'Node':
            calls.append({kw.arg: kw.value for kw in node.keywords})
    return calls


def _const(value):
    assert isinstance(value, ast.Constant), ast.dump(value)
    return value.value


def test_launch_file_declares_the_graph_executables_with_the_runner_node_names():
    from msbs_bringup.run_scenarios import NODE_NAMES
    started = {(_const(c['package']), _const(c['executable']),
                _const(c['name']) if 'name' in c else None) for c in _node_calls()}
    assert started == {
        ('msbs_bringup', 'graph', None),
        ('msbs_plant_node', 'plant_node', NODE_NAMES['plant']),
        ('msbs_sensor_node', 'sensor_node', NODE_NAMES['sensor']),
        ('msbs_controller_node', 'controller_node', NODE_NAMES['controller']),
        ('msbs_bringup', 'recorder_node', NODE_NAMES['recorder']),
    }


def test_launch_file_offers_composed_true_by_default():
    declared = {}
    for node in ast.walk(TREE):
        if isinstance(node, ast.Call) and getattr(node.func, 'id', '') == 'DeclareLaunchArgument':
            keywords = {kw.arg: kw.value for kw in node.keywords}
            declared[_const(node.args[0])] = _const(keywords['default_value'])
    assert declared['composed'] == 'true'


def test_every_executable_the_launch_file_names_is_installed(install_base):
    for call in _node_calls():
        pkg, exe = _const(call['package']), _const(call['executable'])
        assert (install_base / pkg / 'lib' / pkg / exe).is_file(), f'{pkg}/{exe}'


def test_every_installed_file_the_launch_file_names_exists(install_base):
    # os.path.join(get_package_share_directory('<pkg>'), 'a', 'b') and
    # os.path.join(<var bound to such a call>, 'a', 'b')
    shares = {}
    for node in ast.walk(TREE):
        if isinstance(node, ast.Assign) and isinstance(node.value, ast.Call) \
                and getattr(node.value.func, 'id', '') == 'get_package_share_directory':
            shares[node.targets[0].id] = _const(node.value.args[0])
    checked = 0
    for node in ast.walk(TREE):
        if isinstance(node, ast.Call) and getattr(node.func, 'attr', '') == 'join':
            first, *rest = node.args
            if isinstance(first, ast.Name) and first.id in shares:
                pkg = shares[first.id]
            elif isinstance(first, ast.Call) and \
                    getattr(first.func, 'id', '') == 'get_package_share_directory':
                pkg = _const(first.args[0])
            else:
                continue
            path = install_base / pkg / 'share' / pkg / Path(*[_const(a) for a in rest])
            assert path.is_file(), f'launch file names {path}, which is not installed'
            checked += 1
    assert checked >= 3


def test_launch_file_is_installed_to_share_launch(install_base):
    installed = install_base / 'msbs_bringup' / 'share' / 'msbs_bringup' / 'launch' / LAUNCH.name
    assert installed.read_text() == LAUNCH.read_text()


#: msbs_ros_common functions that declare one parameter on the node they are given.
SHARED_DECLARATIONS = {'declare_wait_for_reader': 'wait_for_reader',
                       'declare_realtime_priority': 'realtime_priority',
                       'declare_cpu_affinity': 'cpu_affinity'}


def _declared_parameters(package, executable):
    """
    Return the names the node's source declares.

    ``declare_parameter('<name>', ...)``, and every name of a table of
    ``msbs_core.node_parameters`` it declares with ``declare_parameters(self, <TABLE>)``.
    """
    from msbs_core import node_parameters
    source = REPO / 'src' / package / package / f'{executable}.py'
    names = set()
    for node in ast.walk(ast.parse(source.read_text())):
        if isinstance(node, ast.Call) and getattr(node.func, 'id', '') == 'declare_parameters':
            table = getattr(node_parameters, node.args[1].id)
            names.update(spec.name for spec in table)
        if isinstance(node, ast.Call) and getattr(node.func, 'attr', '') == 'declare_parameter':
            first = node.args[0]
            if isinstance(first, ast.Constant):
                names.add(first.value)
            elif isinstance(first, ast.JoinedStr):          # f'prefix.{name}': the prefix
                names.add(_const(first.values[0]) + '*')
        # the parameters that msbs_ros_common declares for the node
        if isinstance(node, ast.Call) and getattr(node.func, 'id', '') in SHARED_DECLARATIONS:
            names.add(SHARED_DECLARATIONS[node.func.id])
    return names


def _assigned_dicts():
    """Return variable name -> the dict literal assigned to it (``plant = {...}``)."""
    return {node.targets[0].id: node.value for node in ast.walk(TREE)
            if isinstance(node, ast.Assign) and isinstance(node.value, ast.Dict)
            and isinstance(node.targets[0], ast.Name)}


def test_every_parameter_the_launch_file_passes_is_declared_by_its_node():
    assigned = _assigned_dicts()
    checked = 0
    for call in _node_calls():
        if _const(call['executable']) == 'graph':
            continue                                         # files only, checked below
        declared = _declared_parameters(_const(call['package']), _const(call['executable']))
        declared.add('use_sim_time')                        # every rclpy node has it
        for entry in call['parameters'].elts:
            if isinstance(entry, ast.Name) and entry.id in assigned:
                entry = assigned[entry.id]
            if not isinstance(entry, ast.Dict):
                continue                                     # a parameter file
            for key in entry.keys:
                name = _const(key)
                assert name in declared or any(
                    d.endswith('*') and name.startswith(d[:-1]) for d in declared), \
                    f'{_const(call["executable"])} does not declare parameter {name!r}'
                checked += 1
    assert checked >= 8


def test_the_composed_parameter_sections_name_the_nodes_of_the_graph():
    from msbs_bringup.processes import COMPOSED_NODES
    sections = _assigned_dicts()['sections']
    names = [_const(key) for key in sections.keys]
    assert set(names) <= set(COMPOSED_NODES)
    # each section holds the dict that the separate node of that name gets
    variables = {_const(key): value.values[0].id for key, value in
                 zip(sections.keys, sections.values)}
    assert variables == {'plant_node': 'plant', 'sensor_node': 'sensor',
                         'controller_node': 'controller'}
