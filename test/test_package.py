"""Packaging checks: package.xml, setup.py, the reference scenarios, import hygiene, and a real
colcon build of the package into a temporary workspace."""

from __future__ import annotations

import ast
import configparser
import os
import re
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import setuptools
import yaml

REPO = Path(__file__).resolve().parent.parent
SOURCE_DIRS = ("rcs_planner", "msg_adapters")
LINT_DIRS = ("rcs_planner", "msg_adapters", "test")

# Message packages and ROS libraries the package is declared to use at run time.
REQUIRED_EXEC_DEPENDS = {
    "rclpy",
    "nav_msgs",
    "sensor_msgs",
    "geometry_msgs",
    "std_msgs",
    "builtin_interfaces",
    "trajectory_msgs",
    "visualization_msgs",
    "diagnostic_msgs",
    "rcl_interfaces",
    "python3-numpy",
    "python3-yaml",
    "python3-matplotlib",
}

CONSOLE_SCRIPTS = {
    "rcs-plan": "rcs_planner.tools.cli:main",
    "rcs-experiments": "rcs_planner.tools.experiments:main",
    "rcs-bench": "rcs_planner.tools.bench:main",
    "rcs_planner_node": "rcs_planner.ros.node:main",
    "fake_obstacle_publisher": "rcs_planner.ros.fake_obstacles:main",
}

REFERENCE_SCENARIOS = {
    "single_obstacle": 1,
    "car_vs_train": 1,
    "multi_n2": 2,
    "multi_n3": 3,
    "multi_n5": 5,
    "multi_n10": 10,
}

# Where rclpy may be imported: the ROS layer, and the demo and the benchmark, which drive the
# nodes over DDS from beside them.
ROS_ALLOWED = ("rcs_planner/ros/", "rcs_planner/tools/demo.py", "rcs_planner/tools/bench")

PURE_CORE = [
    "rcs_planner.core.ocp",
    "rcs_planner.core.sensitivity",
    "rcs_planner.core.transcription",
    "rcs_planner.core.solver",
    "rcs_planner.core.relevance",
    "rcs_planner.planning.scene",
    "rcs_planner.planning.plan",
    "rcs_planner.planning.planner",
    "rcs_planner.planning.risk",
    "rcs_planner.planning.guesses",
    "rcs_planner.core.codegen",
    "rcs_planner.planning.obstacles",
    "rcs_planner.planning.exact_risk",
    "rcs_planner.planning.limit",
    "rcs_planner.planning.crossings",
    "rcs_planner.planning.budget",
    "rcs_planner.planning.budget_chains",
    "rcs_planner.core.sqp",
    "rcs_planner.core.sqp_calls",
    "rcs_planner.core.sqp_qp",
    "rcs_planner.core.sqp_iteration",
    "rcs_planner.core.families",
    "rcs_planner.core.symbols",
    "rcs_planner.ros.tracks",
    "rcs_planner.ros.scheduler",
    "rcs_planner.tools.cli",
    "msg_adapters",
]
OPTIONAL_PURE_CORE: list[str] = []


# ---------------------------------------------------------------------------------------------
# helpers


def python_files(*dirs: str) -> list[Path]:
    files: list[Path] = []
    for d in dirs:
        files.extend(p for p in sorted((REPO / d).rglob("*.py")) if "__pycache__" not in p.parts)
    return files


def parse(path: Path) -> ast.Module:
    return ast.parse(path.read_text(encoding="utf-8"), filename=str(path))


def imported_modules(tree: ast.AST) -> set[str]:
    """Dotted names of all absolute imports anywhere in the tree (``from a.b import c`` gives a.b and a.b.c)."""
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module)
            names.update(f"{node.module}.{alias.name}" for alias in node.names)
    return names


def imported_top_level(tree: ast.AST) -> set[str]:
    """Top-level names of all absolute imports anywhere in the tree (also inside functions)."""
    return {name.split(".")[0] for name in imported_modules(tree)}


def is_ros_package(name: str) -> bool:
    return (
        name in {"rclpy", "builtin_interfaces", "ament_index_python"}
        or name.endswith("_msgs")
        or name.endswith("_interfaces")
    )


def module_exists(dotted: str) -> bool:
    path = REPO.joinpath(*dotted.split("."))
    return path.with_suffix(".py").is_file() or (path / "__init__.py").is_file()


def load_package_xml() -> ET.Element:
    return ET.parse(REPO / "package.xml").getroot()


@pytest.fixture(scope="module")
def setup_kwargs() -> dict:
    """The keyword arguments setup.py passes to setuptools.setup(), without running a build."""
    captured: dict = {}
    original = setuptools.setup
    cwd = os.getcwd()
    setuptools.setup = lambda **kwargs: captured.update(kwargs)
    try:
        os.chdir(REPO)
        code = compile((REPO / "setup.py").read_text(encoding="utf-8"), "setup.py", "exec")
        exec(code, {"__name__": "__main__", "__file__": str(REPO / "setup.py")})
    finally:
        setuptools.setup = original
        os.chdir(cwd)
    assert captured, "setup.py did not call setuptools.setup()"
    return captured


# ---------------------------------------------------------------------------------------------
# (1) package.xml


def test_package_xml_is_format3_ament_python():
    root = load_package_xml()
    assert root.tag == "package"
    assert root.get("format") == "3"
    assert root.findtext("name") == "rcs_planner"
    assert root.findtext("version") == "0.1.0"
    assert root.findtext("license") == "Apache-2.0"
    assert (root.findtext("description") or "").strip()
    maintainer = root.find("maintainer")
    assert maintainer is not None and maintainer.get("email") and (maintainer.text or "").strip()
    assert root.findtext("export/build_type") == "ament_python"
    assert (REPO / "resource" / "rcs_planner").is_file()


def test_package_xml_declares_required_dependencies():
    root = load_package_xml()
    exec_depends = {e.text.strip() for e in root.findall("exec_depend")}
    missing = REQUIRED_EXEC_DEPENDS - exec_depends
    assert not missing, f"package.xml lacks exec_depend for {sorted(missing)}"
    assert {e.text.strip() for e in root.findall("test_depend")} == {"python3-pytest"}
    # casadi comes from PyPI; it has no rosdep key that could be listed here
    assert not any("casadi" in dep for dep in exec_depends)


def test_package_xml_covers_every_ros_import():
    exec_depends = {e.text.strip() for e in load_package_xml().findall("exec_depend")}
    used: dict[str, list[str]] = {}
    for path in python_files(*SOURCE_DIRS):
        for name in imported_top_level(parse(path)):
            if is_ros_package(name):
                used.setdefault(name, []).append(str(path.relative_to(REPO)))
    missing = {name: files for name, files in used.items() if name not in exec_depends}
    assert not missing, f"imported but not an exec_depend in package.xml: {missing}"


def test_versions_agree(setup_kwargs):
    assert setup_kwargs["name"] == load_package_xml().findtext("name")
    assert setup_kwargs["version"] == load_package_xml().findtext("version")


# ---------------------------------------------------------------------------------------------
# (2) the planning core does not depend on ROS


@pytest.mark.slow
def test_pure_core_imports_without_rclpy():
    modules = PURE_CORE + [m for m in OPTIONAL_PURE_CORE if module_exists(m)]
    code = (
        "import importlib, sys\n"
        f"for name in {modules!r}:\n"
        "    importlib.import_module(name)\n"
        "leaked = sorted(m for m in sys.modules if m == 'rclpy' or m.startswith('rclpy.'))\n"
        "print(','.join(leaked))\n"
        "sys.exit(1 if leaked else 0)\n"
    )
    result = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, (
        f"importing the core pulled in rclpy or failed:\nstdout: {result.stdout}\nstderr: {result.stderr}"
    )


def test_only_the_ros_layer_and_the_dds_tools_import_rclpy():
    offenders = []
    for path in python_files("rcs_planner", "msg_adapters"):
        rel = str(path.relative_to(REPO))
        if rel.startswith(ROS_ALLOWED):
            continue
        if "rclpy" in imported_top_level(parse(path)):
            offenders.append(rel)
    assert not offenders, f"only {ROS_ALLOWED} may import rclpy, but so do: {offenders}"


def test_core_and_planning_import_no_ros_package():
    offenders = {}
    for path in python_files("rcs_planner/core", "rcs_planner/planning"):
        # ament_index_python only locates installed data (with a fallback); it is not a ROS API
        ros = sorted(name for name in imported_top_level(parse(path))
                     if is_ros_package(name) and name != "ament_index_python")
        if ros:
            offenders[str(path.relative_to(REPO))] = ros
    assert not offenders, f"core and planning must not import rclpy or messages: {offenders}"


@pytest.mark.parametrize("layer, above", [
    ("core", ("rcs_planner.planning", "rcs_planner.ros", "rcs_planner.tools", "msg_adapters")),
    ("planning", ("rcs_planner.ros", "rcs_planner.tools", "msg_adapters")),
    ("ros", ("rcs_planner.tools",)),
])
def test_layers_import_only_the_layers_below(layer: str, above: tuple[str, ...]):
    offenders = {}
    for path in python_files(f"rcs_planner/{layer}"):
        bad = sorted(m for m in imported_modules(parse(path)) if m.startswith(above))
        if bad:
            offenders[str(path.relative_to(REPO))] = bad
    assert not offenders, f"rcs_planner/{layer} imports from a layer above it: {offenders}"


def test_msg_adapters_import_only_planning_from_the_package():
    offenders = {}
    for path in python_files("msg_adapters"):
        bad = sorted(m for m in imported_modules(parse(path))
                     if m.startswith("rcs_planner") and not m.startswith(("rcs_planner.planning", "rcs_planner.core")))
        if bad:
            offenders[str(path.relative_to(REPO))] = bad
    assert not offenders, f"msg_adapters may use only the core and planning layers: {offenders}"


def test_no_module_is_over_600_lines_and_the_node_is_under_300():
    long = {str(p.relative_to(REPO)): n for p in python_files("rcs_planner", "msg_adapters")
            if (n := len(p.read_text(encoding="utf-8").splitlines())) > 600}
    assert not long, f"modules over 600 lines: {long}"
    node = len((REPO / "rcs_planner/ros/node.py").read_text(encoding="utf-8").splitlines())
    assert node < 300, f"rcs_planner/ros/node.py has {node} lines"


# ---------------------------------------------------------------------------------------------
# (3) setup.py and setup.cfg


def test_setup_declares_console_scripts(setup_kwargs):
    entries = setup_kwargs["entry_points"]["console_scripts"]
    declared = {}
    for entry in entries:
        name, _, target = entry.partition("=")
        declared[name.strip()] = target.strip()
    assert declared == CONSOLE_SCRIPTS


def test_console_script_targets_exist():
    missing = []
    for name, target in CONSOLE_SCRIPTS.items():
        module, _, func = target.partition(":")
        path = REPO.joinpath(*module.split(".")).with_suffix(".py")
        if not path.is_file() and (REPO.joinpath(*module.split(".")) / "__init__.py").is_file():
            path = REPO.joinpath(*module.split(".")) / "__init__.py"
        if not path.is_file():
            missing.append(f"{name}: {path.relative_to(REPO)} does not exist")
            continue
        functions = {n.name for n in parse(path).body if isinstance(n, ast.FunctionDef)}
        if func not in functions:
            missing.append(f"{name}: {path.relative_to(REPO)} defines no top-level {func}()")
    assert not missing, "\n".join(missing)


def test_setup_declares_packages_and_data_files(setup_kwargs):
    packages = set(setup_kwargs["packages"])
    assert {"rcs_planner", "msg_adapters"} <= packages
    assert not any(p == "test" or p.startswith("test.") for p in packages)

    data = {dest: list(files) for dest, files in setup_kwargs["data_files"]}
    assert data["share/ament_index/resource_index/packages"] == ["resource/rcs_planner"]
    assert "package.xml" in data["share/rcs_planner"]
    config = sorted(str(p.relative_to(REPO)) for p in (REPO / "config").glob("*.yaml"))
    config += sorted(str(p.relative_to(REPO)) for p in (REPO / "config").glob("*.rviz"))
    assert sorted(data["share/rcs_planner/config"]) == sorted(config)
    assert data["share/rcs_planner/launch"] == ["launch/rcs_planner.launch.py"]
    scenarios = set(data["share/rcs_planner/config/scenarios"])
    assert {f"config/scenarios/{name}.yaml" for name in REFERENCE_SCENARIOS} <= scenarios

    requires = {re.split(r"[<>=!~ ;\[]", r)[0].lower() for r in setup_kwargs["install_requires"]}
    assert {"numpy", "casadi", "pyyaml"} <= requires
    assert not any(r.startswith("ros-") or r == "rclpy" for r in requires)


def test_launch_file_parses_and_names_what_the_install_has():
    """The pip venv has no launch: the launch file is checked as source. It defines
    generate_launch_description, starts executables that setup.py installs, and reads the params file
    that the install puts in share/rcs_planner/config."""
    path = REPO / "launch" / "rcs_planner.launch.py"
    tree = ast.parse(path.read_text(), filename=str(path))
    functions = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
    assert "generate_launch_description" in functions
    strings = {n.value for n in ast.walk(tree) if isinstance(n, ast.Constant) and isinstance(n.value, str)}
    executables = {kw.value.value for n in ast.walk(tree) if isinstance(n, ast.Call)
                   for kw in n.keywords if kw.arg == "executable" and isinstance(kw.value, ast.Constant)}
    assert executables == {"rcs_planner_node", "fake_obstacle_publisher"}
    assert executables <= set(CONSOLE_SCRIPTS)
    assert {"config", "rcs_planner.yaml", "rcs_planner"} <= strings
    assert (REPO / "config" / "rcs_planner.yaml").is_file()
    scenario = next(s for s in strings if s.endswith(".yaml") and s.startswith("multi_"))
    assert (REPO / "config" / "scenarios" / scenario).is_file()
    rviz = yaml.safe_load((REPO / "config" / "rcs_planner.rviz").read_text())
    topics = {d.get("Topic", {}).get("Value") for d in rviz["Visualization Manager"]["Displays"]}
    assert {"/plan", "/plan_markers", "/goal_pose"} <= topics


def test_setup_cfg_puts_scripts_where_ros2_run_looks():
    cfg = configparser.RawConfigParser()
    cfg.read(REPO / "setup.cfg")
    assert cfg.get("develop", "script_dir") == "$base/lib/rcs_planner"
    assert cfg.get("install", "install_scripts") == "$base/lib/rcs_planner"


# ---------------------------------------------------------------------------------------------
# (4) reference scenarios


@pytest.mark.parametrize("name", sorted(REFERENCE_SCENARIOS))
def test_reference_scenario_present(name):
    path = REPO / "config" / "scenarios" / f"{name}.yaml"
    assert path.is_file(), f"missing reference scenario {path.relative_to(REPO)}"
    data = yaml.safe_load(path.read_text(encoding="utf-8"))
    assert isinstance(data, dict)
    assert data.get("name", name) == name
    assert len(data["obstacles"]) == REFERENCE_SCENARIOS[name]


# ---------------------------------------------------------------------------------------------
# (5) import and exception hygiene


def hygiene_problems(path: Path) -> list[str]:
    rel = path.relative_to(REPO)
    problems = []
    for node in ast.walk(parse(path)):
        where = f"{rel}:{getattr(node, 'lineno', '?')}"
        if isinstance(node, ast.ImportFrom) and any(alias.name == "*" for alias in node.names):
            problems.append(f"{where}: star import from {node.module}")
        elif isinstance(node, ast.ExceptHandler) and node.type is None:
            problems.append(f"{where}: bare except:")
        elif (
            isinstance(node, ast.Attribute)
            and node.attr == "path"
            and isinstance(node.value, ast.Name)
            and node.value.id == "sys"
        ):
            problems.append(f"{where}: sys.path manipulation")
        elif isinstance(node, ast.ImportFrom) and node.module == "sys" and any(a.name == "path" for a in node.names):
            problems.append(f"{where}: sys.path manipulation")
    return problems


def test_no_star_imports_bare_excepts_or_sys_path():
    files = python_files(*LINT_DIRS)
    assert files
    problems = [p for path in files for p in hygiene_problems(path)]
    assert not problems, "\n".join(problems)


# ---------------------------------------------------------------------------------------------
# (6) colcon build


def colcon_command() -> list[str]:
    script = Path(sys.executable).parent / "colcon"
    assert script.is_file(), f"colcon is not installed next to {sys.executable} (see requirements.txt)"
    return [str(script)]


@pytest.mark.slow
def test_colcon_build(tmp_path):
    # The workspace holds only this package, so no package selection (colcon-package-selection) is needed.
    src = tmp_path / "src" / "rcs_planner"
    shutil.copytree(
        REPO,
        src,
        ignore=shutil.ignore_patterns(
            ".venv", ".git", "build", "install", "log", "__pycache__", "*.egg-info", ".pytest_cache", ".ruff_cache"
        ),
    )
    env = dict(os.environ)
    env["COLCON_HOME"] = str(tmp_path / "colcon_home")
    env.pop("COLCON_DEFAULTS_FILE", None)
    env.pop("PYTHONPATH", None)
    cmd = colcon_command() + [
        "--log-base",
        str(tmp_path / "log"),
        "build",
        "--base-paths",
        str(tmp_path / "src"),
        "--build-base",
        str(tmp_path / "build"),
        "--install-base",
        str(tmp_path / "install"),
        "--event-handlers",
        "console_direct+",
        "console_start_end+",
    ]
    result = subprocess.run(
        cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300, stdin=subprocess.DEVNULL
    )
    output = f"stdout:\n{result.stdout[-6000:]}\nstderr:\n{result.stderr[-6000:]}"
    assert result.returncode == 0, f"colcon build failed:\n{output}"
    assert "Finished <<< rcs_planner" in result.stdout, output

    prefix = tmp_path / "install" / "rcs_planner"
    expected = [
        prefix / "lib" / "rcs_planner" / "rcs_planner_node",
        prefix / "lib" / "rcs_planner" / "fake_obstacle_publisher",
        prefix / "share" / "rcs_planner" / "package.xml",
        prefix / "share" / "rcs_planner" / "config" / "scenarios" / "multi_n3.yaml",
        prefix / "share" / "ament_index" / "resource_index" / "packages" / "rcs_planner",
        prefix / "share" / "rcs_planner" / "launch" / "rcs_planner.launch.py",
        prefix / "share" / "rcs_planner" / "config" / "rcs_planner.rviz",
        prefix / "share" / "rcs_planner" / "config" / "rcs_planner.yaml",
    ]
    missing = [str(p.relative_to(tmp_path)) for p in expected if not p.exists()]
    assert not missing, f"colcon install lacks {missing}\n{output}"
    assert os.access(expected[0], os.X_OK)
    installed = list(prefix.glob("lib/python3*/site-packages/rcs_planner/__init__.py"))
    assert installed, "the rcs_planner Python package was not installed"

    # the ament index of the install space resolves the package's share folder
    lookup = subprocess.run(
        [
            sys.executable,
            "-c",
            "from ament_index_python.packages import get_package_share_directory as share; print(share('rcs_planner'))",
        ],
        env={**env, "AMENT_PREFIX_PATH": str(prefix)},
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert lookup.returncode == 0, lookup.stderr
    assert Path(lookup.stdout.strip()) == prefix / "share" / "rcs_planner"


# ---------------------------------------------------------------------------------------------
# one source of truth for the parameters


def _between(text: str, start: str, end: str) -> str:
    i = text.index(start)
    i = text.index("\n", i) + 1
    return text[i:text.index(end, i)]


def test_params_file_is_generated_from_the_parameter_table():
    from rcs_planner.ros.parameters import render_yaml

    assert (REPO / "config" / "rcs_planner.yaml").read_text(encoding="utf-8") == render_yaml(), \
        "config/rcs_planner.yaml differs from the table: python -m rcs_planner.ros.parameters --yaml"


def test_params_file_holds_every_default_of_the_table():
    import yaml

    from rcs_planner.ros.parameters import FAKE_PUBLISHER_PARAMETERS, PLANNER_PARAMETERS

    data = yaml.safe_load((REPO / "config" / "rcs_planner.yaml").read_text(encoding="utf-8"))

    def flat(d: dict, prefix: str = "") -> dict:
        out = {}
        for k, v in d.items():
            out.update(flat(v, f"{prefix}{k}.") if isinstance(v, dict) else {f"{prefix}{k}": v})
        return out

    planner = flat(data["/**"]["ros__parameters"])
    fake = flat(data["/**/fake_obstacle_publisher"]["ros__parameters"])
    assert planner == {p.name: p.default for p in PLANNER_PARAMETERS}
    assert fake == {p.name: p.default for p in FAKE_PUBLISHER_PARAMETERS}
    for spec in PLANNER_PARAMETERS:  # the YAML types are the parameter types (doubles with a point)
        assert type(planner[spec.name]) is type(spec.default), spec.name


def test_readme_parameter_tables_match_the_table():
    from rcs_planner.ros.parameters import FAKE_PUBLISHER_PARAMETERS, PLANNER_PARAMETERS, render_markdown

    readme = (REPO / "README.md").read_text(encoding="utf-8")
    assert _between(readme, "<!-- parameters:", "<!-- /parameters -->") == render_markdown(PLANNER_PARAMETERS), \
        "README's parameter table differs: python -m rcs_planner.ros.parameters --markdown"
    assert _between(readme, "<!-- fake parameters:", "<!-- /fake parameters -->") == \
        render_markdown(FAKE_PUBLISHER_PARAMETERS), "python -m rcs_planner.ros.parameters --markdown-fake"


def test_descriptors_come_from_the_table():
    from rcs_planner.ros.parameters import PARAMETERS, PLANNER_PARAMETERS, check_parameter

    assert [name for name, _, _ in PARAMETERS] == [p.name for p in PLANNER_PARAMETERS]
    for (name, default, d), spec in zip(PARAMETERS, PLANNER_PARAMETERS):
        assert default == spec.default and d.read_only == spec.read_only and d.description
        if spec.floats is not None:
            assert (d.floating_point_range[0].from_value, d.floating_point_range[0].to_value) == spec.floats
        if spec.ints is not None:
            assert (d.integer_range[0].from_value, d.integer_range[0].to_value) == spec.ints
        if spec.choices is not None:  # every choice is accepted, anything else is refused naming the parameter
            assert all(check_parameter(name, c) is None for c in spec.choices)
            assert name in (check_parameter(name, "no such choice") or "")
