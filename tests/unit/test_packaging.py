"""Packaging checks that need no Docker engine and no build: every package, executable, console
script and launch file named in setup.py, the launch files, docker/ and scripts/ exists in the
source tree. Import-free (ast and text only), so it runs without rclpy or a colcon build."""
import ast
import json
import os
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
# The packages and what each may import of the others (docs/architecture.md §2). The physics is
# a library of its own; the plant (ehafdi_sim) and the onboard monitor (ehafdi_monitor) both use
# it, and the monitor never uses the plant. Bring-up and the offline tools sit on top.
OUR_DEPENDENCIES = {
    'ehafdi_msgs': set(),
    'ehafdi_common': set(),
    'ehafdi_physics': set(),
    'ehafdi_sim': {'ehafdi_physics', 'ehafdi_common', 'ehafdi_msgs'},
    'ehafdi_monitor': {'ehafdi_physics', 'ehafdi_common', 'ehafdi_msgs'},
    'ehafdi_bringup': {'ehafdi_physics', 'ehafdi_sim', 'ehafdi_monitor', 'ehafdi_common', 'ehafdi_msgs'},
    'ehafdi_tools': {'ehafdi_physics', 'ehafdi_sim', 'ehafdi_monitor', 'ehafdi_bringup', 'ehafdi_common',
                     'ehafdi_msgs'},
}
ALL_PACKAGES = tuple(OUR_DEPENDENCIES)
PYTHON_PACKAGES = ALL_PACKAGES[1:]
NODE_PACKAGES = ('ehafdi_sim', 'ehafdi_monitor')         # core/ (pure), nodes/ (ROS), tools/
PURE_PACKAGES = ('ehafdi_physics',)
HOOKED_PACKAGES = NODE_PACKAGES + ('ehafdi_bringup', 'ehafdi_tools')   # lib/<pkg> on PATH for ehafdi-*
# imports the pure cores must never make: they run without any ROS process or message type
ROS_MODULES = ('rclpy', 'ehafdi_msgs', 'ehafdi_common', 'rcl_interfaces', 'diagnostic_msgs', 'std_msgs',
               'builtin_interfaces', 'rosgraph_msgs', 'launch', 'launch_ros')
# the modules of ehafdi_common that import no ROS, which cores and tools may use
NOT_ROS = {'ehafdi_common.cli', 'ehafdi_common.parameter_table', 'ehafdi_common.ros_domains'}
# the monitor's core, stage by stage along a window's path; a stage uses only itself and earlier ones
MONITOR_STAGES = ('windows', 'cascade', 'diagnosis', 'prognosis', 'health')
# and within the diagnosis, step by step
DIAGNOSIS_STEPS = ('noise', 'unit', 'replay', 'fit', 'novelty', 'flow_gain', 'levels', 'information', 'operational_fit', 'commissioning',
                   'diagnoser')

# console scripts of the contract (docs/architecture.md §4.5)
CONTRACT_SCRIPTS = {
    'ehafdi_common': {},
    'ehafdi_physics': {},
    'ehafdi_sim': {
        'simulator_node': 'ehafdi_sim.nodes.simulator_node:main',
        'ehafdi-simulate': 'ehafdi_sim.tools.simulate:main',
    },
    'ehafdi_monitor': {
        'feature_node': 'ehafdi_monitor.nodes.feature_node:main',
        'monitor_node': 'ehafdi_monitor.nodes.monitor_node:main',
        'ehafdi-history': 'ehafdi_monitor.tools.history:main',
    },
    'ehafdi_bringup': {
        'ehafdi-stack': 'ehafdi_bringup.stack:main',
    },
    'ehafdi_tools': {
        'ehafdi-train': 'ehafdi_tools.training.train:main',
        'ehafdi-eval': 'ehafdi_tools.evaluation.evaluate:main',
        'ehafdi-bench': 'ehafdi_tools.bench:main',
        'ehafdi-report': 'ehafdi_tools.report:main',
        'ehafdi-population': 'ehafdi_tools.evaluation.population:main',
    },
}


def package_xml_name(pkg_dir):
    return ET.parse(pkg_dir / 'package.xml').getroot().findtext('name')


def ros_packages():
    """package.xml name -> folder, for every package folder at the repository root."""
    return {package_xml_name(p.parent): p.parent for p in sorted(REPO.glob('*/package.xml'))}


def _setup_call(pkg):
    tree = ast.parse((REPO / pkg / 'setup.py').read_text())
    constants = {t.id: node.value.value for node in tree.body if isinstance(node, ast.Assign)
                 for t in node.targets
                 if isinstance(t, ast.Name) and isinstance(node.value, ast.Constant)}
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and getattr(node.func, 'id', None) == 'setup':
            return {kw.arg: kw.value for kw in node.keywords}, constants
    raise AssertionError(f'{pkg}/setup.py has no setup(...) call')


def console_scripts(pkg):
    """name -> 'module:function' from the console_scripts of the package's setup.py."""
    keywords, _ = _setup_call(pkg)
    if 'entry_points' not in keywords:
        return {}
    entry_points = ast.literal_eval(keywords['entry_points'])
    scripts = {}
    for line in entry_points.get('console_scripts', []):
        name, target = (part.strip() for part in line.split('=', 1))
        scripts[name] = target
    return scripts


def all_console_scripts():
    return {name: (pkg, target) for pkg in PYTHON_PACKAGES
            for name, target in console_scripts(pkg).items()}


def module_file(pkg, module):
    base = REPO / pkg / Path(*module.split('.'))
    for candidate in (base.with_suffix('.py'), base / '__init__.py'):
        if candidate.is_file():
            return candidate
    return None


def text_files(*patterns):
    for pattern in patterns:
        for path in sorted(REPO.glob(pattern)):
            if path.is_file():
                yield path, path.read_text()


def docker_and_script_texts():
    return list(text_files('docker/*', 'scripts/*.sh', 'Makefile', '.ci/run'))


def launch_files():
    return sorted(REPO.glob('*/launch/*.launch.py'))


# --- package metadata -----------------------------------------------------------------------

def test_package_folders_and_names_agree():
    assert set(ros_packages()) == set(ALL_PACKAGES)
    for name, folder in ros_packages().items():
        assert folder.name == name


@pytest.mark.parametrize('pkg', ALL_PACKAGES)
def test_maintainer_email_is_valid(pkg):
    # catkin_pkg rejects a package whose maintainer e-mail is not an address
    root = ET.parse(REPO / pkg / 'package.xml').getroot()
    for maintainer in root.findall('maintainer'):
        assert re.fullmatch(r'[^@\s]+@[^@\s]+\.[a-z]{2,}', maintainer.get('email', ''))


@pytest.mark.parametrize('pkg', PYTHON_PACKAGES)
def test_python_package_layout(pkg):
    keywords, constants = _setup_call(pkg)
    name = keywords['name']
    assert (constants[name.id] if isinstance(name, ast.Name) else name.value) == pkg
    assert (REPO / pkg / 'resource' / pkg).is_file(), 'ament index marker missing'
    assert (REPO / pkg / pkg / '__init__.py').is_file()
    setup_cfg = (REPO / pkg / 'setup.cfg').read_text()
    # ros2 run looks for executables in lib/<package>
    assert f'script_dir=$base/lib/{pkg}' in setup_cfg
    assert f'install_scripts=$base/lib/{pkg}' in setup_cfg
    if pkg in NODE_PACKAGES:
        assert {'rclpy', 'diagnostic_msgs', 'std_msgs', 'rosgraph_msgs'} <= package_depends(pkg)
    assert ET.parse(REPO / pkg / 'package.xml').getroot().findtext('export/build_type') \
        == 'ament_python'


@pytest.mark.parametrize('pkg', HOOKED_PACKAGES)
def test_colcon_hooks_exist(pkg):
    hooks = json.loads((REPO / pkg / 'colcon.pkg').read_text())['hooks']
    for hook in hooks:
        assert hook.startswith(f'share/{pkg}/hook/')
        assert (REPO / pkg / 'hook' / Path(hook).name).is_file(), hook


def package_depends(pkg) -> set:
    return {e.text for e in ET.parse(REPO / pkg / 'package.xml').getroot().iter() if e.tag.endswith('depend')}


def _imports(path):
    """Top-level module names imported by a Python file, and its relative imports as dotted names."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            names.add('.' * node.level + (node.module or ''))
    return names


def _our_imports(pkg) -> dict:
    """{path: the ehafdi packages it imports, anywhere in the file} for every module of pkg."""
    out = {}
    for path in sorted((REPO / pkg / pkg).rglob('*.py')):
        names = _imports(path)
        assert not any(name.startswith('.') for name in names), \
            f'{path.relative_to(REPO)}: relative import; the packages import absolutely'
        out[path] = {name.split('.')[0] for name in names if name.startswith('ehafdi_')}
    return out


@pytest.mark.parametrize('pkg', PYTHON_PACKAGES)
def test_packages_import_only_what_they_may(pkg):
    allowed = OUR_DEPENDENCIES[pkg] | {pkg}
    for path, ours in _our_imports(pkg).items():
        assert ours <= allowed, (f'{path.relative_to(REPO)} imports {", ".join(sorted(ours - allowed))}; '
                                 f'{pkg} may import only {", ".join(sorted(allowed))}')


@pytest.mark.parametrize('pkg', PYTHON_PACKAGES)
def test_package_xml_names_what_the_package_imports(pkg):
    imported = set().union(*_our_imports(pkg).values()) - {pkg}
    declared = package_depends(pkg) & set(ALL_PACKAGES)
    assert imported <= declared, f'{pkg}/package.xml lacks {", ".join(sorted(imported - declared))}'
    assert declared <= OUR_DEPENDENCIES[pkg], f'{pkg}/package.xml depends on {declared - OUR_DEPENDENCIES[pkg]}'


def test_the_monitor_needs_no_plant():
    """What runs on board: the monitor depends on the physics library, never on the simulator."""
    assert 'ehafdi_sim' not in package_depends('ehafdi_monitor')
    assert 'ehafdi_physics' in package_depends('ehafdi_monitor')
    for path, ours in _our_imports('ehafdi_monitor').items():
        assert not ours & {'ehafdi_sim', 'ehafdi_tools', 'ehafdi_bringup'}, path.relative_to(REPO)


@pytest.mark.parametrize('pkg', PURE_PACKAGES)
def test_the_physics_imports_no_ros(pkg):
    for path in sorted((REPO / pkg / pkg).rglob('*.py')):
        for name in _imports(path):
            assert name.split('.')[0] not in ROS_MODULES, f'{path.relative_to(REPO)} imports {name}'


@pytest.mark.parametrize('pkg', NODE_PACKAGES)
def test_cores_import_no_ros_and_no_tools_or_nodes(pkg):
    core = sorted((REPO / pkg / pkg / 'core').rglob('*.py'))
    assert core, f'{pkg} has no core/ subpackage'
    for path in core:
        for name in _imports(path):
            top = name.lstrip('.').split('.')[0]
            assert top not in ROS_MODULES or name in NOT_ROS, f'{path.relative_to(REPO)} imports {name}'
            assert not name.startswith((f'{pkg}.nodes', f'{pkg}.tools')), \
                f'{path.relative_to(REPO)} imports {name}: the core must not depend on nodes or tools'


def _stage_of(name: str, prefix: str, stages) -> int | None:
    if not name.startswith(prefix):
        return None
    first = name[len(prefix):].split('.')[0]
    return stages.index(first) if first in stages else None


def test_the_monitor_core_goes_forward_stage_by_stage():
    core = REPO / 'ehafdi_monitor' / 'ehafdi_monitor' / 'core'
    assert sorted(p.name for p in core.iterdir() if (p / '__init__.py').is_file()) == sorted(MONITOR_STAGES)
    for stage, name in enumerate(MONITOR_STAGES):
        for path in sorted((core / name).glob('*.py')):
            for imported in _imports(path):
                used = _stage_of(imported, 'ehafdi_monitor.core.', MONITOR_STAGES)
                assert used is None or used <= stage, \
                    f'{path.relative_to(REPO)} ({name}) imports {imported}, a later stage'


def test_the_diagnosis_goes_forward_step_by_step():
    folder = REPO / 'ehafdi_monitor' / 'ehafdi_monitor' / 'core' / 'diagnosis'
    assert {p.stem for p in folder.glob('*.py')} == set(DIAGNOSIS_STEPS) | {'__init__'}
    for step, name in enumerate(DIAGNOSIS_STEPS):
        for imported in _imports(folder / f'{name}.py'):
            used = _stage_of(imported, 'ehafdi_monitor.core.diagnosis.', DIAGNOSIS_STEPS)
            assert used is None or used < step, f'diagnosis/{name}.py imports {imported}, a later step'


def test_the_tools_have_no_import_circle():
    modules = {}
    root = REPO / 'ehafdi_tools'
    for path in sorted((root / 'ehafdi_tools').rglob('*.py')):
        name = '.'.join(path.relative_to(root).with_suffix('').parts).removesuffix('.__init__')
        imported = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and (node.module or '').startswith('ehafdi_tools'):
                # 'from ehafdi_tools.evaluation import robustness' imports a module by name
                imported |= {node.module} | {f'{node.module}.{alias.name}' for alias in node.names}
            elif isinstance(node, ast.Import):
                imported |= {alias.name for alias in node.names if alias.name.startswith('ehafdi_tools')}
        modules[name] = imported
    graph = {m: (deps & set(modules)) - {m} for m, deps in modules.items()}
    state = {}

    def visit(m, trail):
        if state.get(m) == 'done':
            return
        assert state.get(m) != 'open', 'import circle: ' + ' -> '.join(trail + [m])
        state[m] = 'open'
        for n in graph[m]:
            visit(n, trail + [m])
        state[m] = 'done'

    for m in graph:
        visit(m, [])




@pytest.mark.parametrize('pkg', NODE_PACKAGES)
def test_only_nodes_import_rclpy_at_module_level(pkg):
    for path in sorted((REPO / pkg / pkg).rglob('*.py')):
        if path.parent.name == 'nodes':
            continue
        tree = ast.parse(path.read_text())
        modules = {alias.name for node in tree.body if isinstance(node, ast.Import) for alias in node.names}
        modules |= {node.module or '' for node in tree.body if isinstance(node, ast.ImportFrom) and node.level == 0}
        ros = {m for m in modules if m.split('.')[0] in {'rclpy', 'ehafdi_msgs', 'ehafdi_common'}} - NOT_ROS
        assert not ros, f'{path.relative_to(REPO)} imports ROS ({", ".join(sorted(ros))}) at module level; ' \
                        f'only {pkg}/nodes/ may'


@pytest.mark.parametrize('module', sorted(NOT_ROS))
def test_the_pure_modules_of_common_import_no_ros(module):
    names = {name.split('.')[0] for name in _imports(REPO / 'ehafdi_common' / Path(*module.split('.')).with_suffix('.py'))}
    assert not names & (set(ROS_MODULES) - {'ehafdi_common'})


def test_every_message_file_is_generated():
    cmake = (REPO / 'ehafdi_msgs' / 'CMakeLists.txt').read_text()
    listed = set(re.findall(r'"(msg/\w+\.msg)"', cmake))
    present = {f'msg/{p.name}' for p in (REPO / 'ehafdi_msgs' / 'msg').glob('*.msg')}
    assert listed == present


def test_workspace_links_point_at_the_packages():
    for pkg in ALL_PACKAGES:
        link = REPO / 'ros2_ws' / 'src' / pkg
        assert link.is_symlink(), f'ros2_ws/src/{pkg} is not a symlink'
        assert os.readlink(link) == f'../../{pkg}', 'links must be relative to survive a clone'
        assert link.resolve() == (REPO / pkg).resolve()


# --- console scripts ------------------------------------------------------------------------

@pytest.mark.parametrize('pkg', PYTHON_PACKAGES)
def test_console_scripts_are_the_contract(pkg):
    assert console_scripts(pkg) == CONTRACT_SCRIPTS[pkg]


@pytest.mark.parametrize('pkg,name', [(pkg, name) for pkg in PYTHON_PACKAGES
                                      for name in sorted(CONTRACT_SCRIPTS[pkg])])
def test_entry_point_module_exists(pkg, name):
    target = console_scripts(pkg).get(name)
    assert target, f'{name} is not a console script of {pkg}'
    module, _, function = target.partition(':')
    assert module.split('.')[0] == pkg and function
    path = module_file(pkg, module)
    assert path is not None, f'{name} = {target}: no file {pkg}/{module.replace(".", "/")}.py'


# --- names used by docker/, scripts/, the Makefile and the launch files -----------------------

def referenced_ros_commands():
    """(file, verb, package, argument) for every `ros2 run|launch PKG ARG` in docker/ and scripts/."""
    found = []
    for path, text in docker_and_script_texts():
        for verb, pkg, arg in re.findall(r'ros2\s+(run|launch)\s+([\w-]+)\s+([\w.-]+)', text):
            found.append((path.relative_to(REPO).as_posix(), verb, pkg, arg))
        # the exec form of CMD/ENTRYPOINT: ["ros2", "launch", "pkg", "file"]
        for verb, pkg, arg in re.findall(
                r'"ros2"\s*,\s*"(run|launch)"\s*,\s*"([\w-]+)"\s*,\s*"([\w.-]+)"', text):
            found.append((path.relative_to(REPO).as_posix(), verb, pkg, arg))
    return found


def _str(node):
    return node.value if isinstance(node, ast.Constant) and isinstance(node.value, str) else None


def launch_nodes():
    """(launch file, package, executable) started by each launch file.

    Node(package='p', executable='e') with literal arguments, or, for a Node built in a loop,
    the literal ('package', 'executable') pairs the file iterates over.
    """
    packages = set(ros_packages())
    found = []
    for path in launch_files():
        where = path.relative_to(REPO).as_posix()
        tree = ast.parse(path.read_text())
        pairs = [(_str(n.elts[0]), _str(n.elts[1])) for n in ast.walk(tree)
                 if isinstance(n, ast.Tuple) and len(n.elts) == 2 and _str(n.elts[0]) in packages
                 and _str(n.elts[1])]
        for node in ast.walk(tree):
            if isinstance(node, ast.Call) and getattr(node.func, 'id', None) == 'Node':
                kw = {k.arg: k.value for k in node.keywords}
                pkg, executable = _str(kw.get('package')), _str(kw.get('executable'))
                if pkg and executable:
                    found.append((where, pkg, executable))
                else:
                    assert pairs, f'{where}: cannot tell statically which executable a Node starts'
                    found.extend((where, p, e) for p, e in pairs)
    return sorted(set(found))


def launch_file_references():
    """(launch file, name) for every literal '*.launch.py' or '*.yaml' a launch file refers to."""
    found = []
    for path in launch_files():
        for node in ast.walk(ast.parse(path.read_text())):
            name = _str(node)
            if name and re.fullmatch(r'[\w.-]+\.(launch\.py|yaml)', name):
                found.append((path.relative_to(REPO).as_posix(), name))
    return found


def test_docker_names_the_launch_file():
    # the image's default command names it once, in docker/start.sh (tests/cli/test_container.py)
    names = re.findall(r'^LAUNCH_PACKAGE=(\w+) LAUNCH_FILE=([\w.]+)$', (REPO / 'docker' / 'start.sh').read_text(),
                       flags=re.M)
    assert len(names) == 1
    package, launch_file = names[0]
    assert package in ros_packages()
    assert (ros_packages()[package] / 'launch' / launch_file).is_file()


def test_ros_commands_in_docker_and_scripts_resolve():
    packages = ros_packages()
    for where, verb, pkg, arg in referenced_ros_commands():
        assert pkg in packages, f'{where}: ros2 {verb} {pkg}: no package.xml named {pkg}'
        if verb == 'run':
            assert arg in console_scripts(pkg), f'{where}: {pkg} has no executable {arg}'
        else:
            assert (packages[pkg] / 'launch' / arg).is_file(), \
                f'{where}: no launch file {pkg}/launch/{arg}'


def test_launch_files_start_existing_executables():
    assert launch_files(), 'no launch file: ehafdi_bringup/launch/eha_fdi.launch.py is expected'
    for where, pkg, executable in launch_nodes():
        assert pkg in PYTHON_PACKAGES, f'{where}: Node(package={pkg!r}) is not one of ours'
        target = console_scripts(pkg).get(executable)
        assert target, f'{where}: {pkg} has no executable {executable!r}'
        assert module_file(pkg, target.split(':')[0]), f'{where}: {target} has no module file'


def test_files_named_by_launch_files_exist():
    # launch files find these in share/<pkg>/launch and share/<pkg>/config, installed from here
    for where, name in launch_file_references():
        folder = 'launch' if name.endswith('.launch.py') else 'config'
        assert list(REPO.glob(f'*/{folder}/{name}')), f'{where} refers to {name}: no */{folder}/{name}'


def test_tools_named_in_docker_and_scripts_are_console_scripts():
    # and the image's own tools (docker/bin: ehafdi-ros, where the image has no ROS command line)
    scripts = {**all_console_scripts(), **{p.name: ('docker', p) for p in (REPO / 'docker' / 'bin').glob('ehafdi-*')}}
    for path, text in docker_and_script_texts():
        for tool in re.findall(r'(?<![\w/.-])(ehafdi-[a-z]+)(?![\w.-])', text):
            assert tool in scripts, f'{path.relative_to(REPO)} runs {tool}, which no setup.py provides'


def test_docker_copies_the_repository_and_builds_it_with_its_scripts():
    dockerfile = (REPO / 'docker' / 'Dockerfile').read_text()
    copies = re.findall(r'^COPY\s+(?!--from)(.+)\s+(\S+)$', dockerfile, flags=re.M)
    assert copies
    for sources, _ in copies:
        for source in sources.split():
            assert (REPO / source).exists(), f'Dockerfile copies {source}, which does not exist'
    assert ('.', '/opt/eha-fdi/') in copies, 'the image copies the whole repository (layout-agnostic)'
    image_sh = (REPO / 'docker' / 'image.sh').read_text()
    assert 'scripts/build_workspace.sh' in image_sh and 'scripts/setup_env.sh' in image_sh, \
        'the image must use the native set-up and build scripts'


def test_compose_file_builds_the_image_and_launches_the_node_set():
    import yaml  # PyYAML comes with colcon; imported here so the module stays import-light

    compose = yaml.safe_load((REPO / 'docker' / 'compose.yaml').read_text())
    service = compose['services']['eha-fdi']
    context = (REPO / 'docker' / service['build']['context']).resolve()
    assert context == REPO
    assert (context / service['build']['dockerfile']).is_file()
    assert 'command' not in service, "the image's default command (docker/start.sh) starts the node set"
