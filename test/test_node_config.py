"""Every node's ``config/<node>.yaml`` against the parameters the node declares.

The defaults live in the node's code (its ``declare_parameter`` calls; the controller's
``PARAMETERS`` table); the YAML files repeat them, with units and ranges, for whoever reads or
deploys the cell, and this test keeps the two equal. For every node of setup.py's ``NODES``:

- ``config/<node>.yaml`` exists, in the ``/**:`` + ``ros__parameters:`` form;
- it sets exactly the parameters the node declares with a default (none missing, no extra),
  each to the code's default, of the same type (``1`` is not ``1.0``, a bool is not an int);
- a parameter declared without a default (there is no YAML for "not set") is not set in the
  file but documented there in a comment line ``# name: ...``;
- the node constructed with ``--params-file`` of its file has the very values it has without,
  so loading the file (scripts/cell_up.sh, scripts/start_node.sh do) changes nothing.

No node is started: test/node_defaults.py constructs each one in a process of its own (on the
module's ``module_ros_domain``, discovery on this machine only), reads its parameters and
destroys it without spinning.
Besides, the controller's table is checked against the defaults of the dataclasses it fills
(robot.control_law.LawParams, robot.safety.SafetyParams), so a default is written once in the
node and nowhere disagrees with it.
"""
from __future__ import annotations

import ast
import dataclasses
import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "config"
#: Played by bag_player's construction (it refuses to start without a bag).
BAG = ROOT / "bags" / "chamfer" / "edge"

#: (node, parameter) -> why the YAML's value is not the code's default. Empty: every file
#: repeats the defaults, so loading it changes nothing.
EXCEPTIONS: dict[tuple[str, str], str] = {}


def _nodes() -> list[str]:
    """setup.py's NODES (read, not imported: importing setup.py runs setup())."""
    tree = ast.parse((ROOT / "setup.py").read_text())
    for stmt in tree.body:
        if isinstance(stmt, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "NODES" for t in stmt.targets):
            return list(ast.literal_eval(stmt.value))
    raise AssertionError("setup.py has no NODES")


NODES = _nodes()


@pytest.fixture(scope="module")
def declared(tmp_path_factory: pytest.TempPathFactory, module_ros_domain: int) -> dict:
    """node -> what test/node_defaults.py found (its docstring)."""
    cwd = tmp_path_factory.mktemp("node_config")  # relative default paths land here, not in the tree
    env = dict(os.environ, ROS_DOMAIN_ID=str(module_ros_domain),
               PYTHONPATH=os.pathsep.join([str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]))
    r = subprocess.run([sys.executable, str(ROOT / "test" / "node_defaults.py"), str(BAG), str(CONFIG), *NODES],
                       capture_output=True, text=True, timeout=300, cwd=cwd, env=env)
    assert r.returncode == 0, f"node_defaults.py failed:\n{r.stderr[-4000:]}"
    lines = [ln for ln in r.stdout.splitlines() if ln.startswith("{")]
    assert lines, f"node_defaults.py printed no result:\n{r.stdout[-2000:]}\n{r.stderr[-2000:]}"
    return json.loads(lines[-1])


def _same(a: object, b: object) -> bool:
    """Equal and of the same type (ROS parameter types: bool, int, double, string, arrays)."""
    if isinstance(b, list):
        return isinstance(a, list) and len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return type(a) is type(b) and a == b


def _file(node: str) -> tuple[dict, str]:
    path = CONFIG / f"{node}.yaml"
    assert path.is_file(), f"config/{node}.yaml is missing"
    text = path.read_text()
    doc = yaml.safe_load(text)
    assert isinstance(doc, dict) and list(doc) == ["/**"] and list(doc["/**"]) == ["ros__parameters"], \
        f"config/{node}.yaml: expected '/**:' with 'ros__parameters:' only"
    return doc["/**"]["ros__parameters"], text


@pytest.mark.parametrize("node", NODES)
def test_config_file_lists_the_declared_defaults(node: str, declared: dict) -> None:
    params, text = _file(node)
    found = declared[node]
    assert isinstance(found["values"], dict), f"{node} could not be constructed: {found['values']}"
    decl = found["declared"]
    # Every parameter the node has was declared through declare_parameter (so recorded above).
    assert sorted(decl) == sorted(found["values"])
    defaults = {n: d["default"] for n, d in decl.items() if "default" in d}
    unset = sorted(n for n, d in decl.items() if "unset" in d)
    missing, extra = sorted(set(defaults) - set(params)), sorted(set(params) - set(defaults))
    assert not missing and not extra, f"config/{node}.yaml: missing {missing}, not declared by the node {extra}"
    wrong = {n: (params[n], defaults[n]) for n in defaults
             if not _same(params[n], defaults[n]) and (node, n) not in EXCEPTIONS}
    assert not wrong, f"config/{node}.yaml: (file, code default) differ: {wrong}"
    for n in unset:
        assert re.search(rf"^\s*#\s*{re.escape(n)}:", text, re.M), \
            f"config/{node}.yaml: {n} (declared without a default) is not documented in a '# {n}:' comment"


@pytest.mark.parametrize("node", NODES)
def test_loading_the_config_file_changes_nothing(node: str, declared: dict) -> None:
    found = declared[node]
    with_file = found.get("values_with_file")
    assert with_file is not None, f"config/{node}.yaml is missing"
    assert isinstance(with_file, dict), f"{node} refused config/{node}.yaml: {with_file}"
    changed = {n: (with_file.get(n), v) for n, v in found["values"].items()
               if not _same(with_file.get(n), v) and (node, n) not in EXCEPTIONS}
    assert not changed, f"{node}: (with config/{node}.yaml, without) differ: {changed}"


def test_exceptions_name_real_parameters(declared: dict) -> None:
    for node, name in EXCEPTIONS:
        assert name in declared[node]["declared"], (node, name)


#: LawParams / SafetyParams field -> (controller parameter, its value turned into the field's unit).
_CONVERTED = {
    "dt": ("rate", lambda v: 1.0 / v),
    "stiffness": ("stiffness", lambda v: np.full(7, v)),
    "joint_margin": ("joint_margin_deg", math.radians),
    "max_jump_angle": ("max_jump_angle_deg", math.radians),
    "workspace_min": ("workspace_min", np.asarray),
    "workspace_max": ("workspace_max", np.asarray),
}


def test_controller_table_agrees_with_the_law_dataclasses() -> None:
    """Where the controller's parameters fill a field of LawParams or SafetyParams, the field's
    own default is the parameter's default (the dataclasses are used without the node too)."""
    from geo_dmp_ros.nodes.impedance_controller import PARAMETERS
    from geo_dmp_ros.robot.control_law import LawParams
    from geo_dmp_ros.robot.safety import SafetyParams

    table = {p.name: p.default for p in PARAMETERS}
    checked = []
    for cls in (LawParams, SafetyParams):
        for f in dataclasses.fields(cls):
            if f.name in _CONVERTED:
                name, convert = _CONVERTED[f.name]
            elif f.name in table:
                name, convert = f.name, (lambda v: v)
            else:
                continue  # fixed in the law, not a node parameter
            if f.default is not dataclasses.MISSING:
                default = f.default
            elif f.default_factory is not dataclasses.MISSING:
                default = f.default_factory()
            else:
                continue
            expected = convert(table[name])
            assert np.allclose(default, expected, rtol=1e-12, atol=0.0), \
                f"{cls.__name__}.{f.name} = {default}, but the controller's {name} default gives {expected}"
            checked.append(f.name)
    assert len(checked) > 20, checked
