"""docs/nodes.md is what the parameter registry renders, so the node reference cannot go stale.

The renderer is ``scripts/node_reference.py`` (``python scripts/node_reference.py`` rewrites the
file); these tests fail when a parameter's name, default, unit, range, choices or access in the
registry changes and the file does not, and when the reference leaves out a parameter a node
declares.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import re
import subprocess
import sys
from pathlib import Path

import pytest

from fivebar_calibration import settings
from fivebar_driver.control import params
from fivebar_driver.nodes import backends as hardware
from fivebar_driver.nodes import interferometer_params as sensor_params

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / 'scripts' / 'node_reference.py'
NODES_MD = ROOT / 'docs' / 'nodes.md'


def _load():
    spec = importlib.util.spec_from_file_location('node_reference', SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules['node_reference'] = module
    spec.loader.exec_module(module)
    return module


ref = _load()


def _rows(text: str) -> dict[str, list[str]]:
    """Parameter names per node section (## heading) of a rendered reference."""
    rows: dict[str, list[str]] = {}
    node = None
    for line in text.splitlines():
        if line.startswith('## '):
            node = re.search(r'`([^`]+)`', line).group(1)
            rows[node] = []
        elif line.startswith('| `') and node is not None:
            rows[node].append(line.split('`')[1])
    return rows


def test_docs_nodes_md_is_what_the_registry_renders():
    assert NODES_MD.read_text() == ref.render(ref.registry_nodes()), (
        'docs/nodes.md differs from the parameter registry: run python scripts/node_reference.py')


def test_the_reference_lists_every_parameter_each_node_declares_and_prints_with_h():
    rows = _rows(NODES_MD.read_text())
    driver = hardware.all_params(hardware.MOTOR_BACKENDS, params.DRIVER_PARAMS)
    sensor = hardware.all_params(hardware.SENSOR_BACKENDS, sensor_params.INTERFEROMETER_PARAMS)
    assert set(rows['fivebar_driver']) == {s.name for s in driver}
    assert set(rows['interferometer']) == {s.name for s in sensor}
    assert rows['fivebar_calibration'] == list(settings.PARAMETERS)


def test_home_position_bound_is_documented_read_only():
    line = next(x for x in NODES_MD.read_text().splitlines()
                if x.startswith('| `home_position_bound`'))
    assert '| read only |' in line and '`0.2`' in line


@pytest.mark.parametrize('change', [
    {'default': 0.3}, {'unit': 'deg'}, {'read_only': False}, {'range': (0.0, 1.0)},
    {'description': 'something else'}])
def test_a_change_in_the_registry_changes_the_rendered_reference(change):
    nodes = ref.registry_nodes()
    driver = nodes[0]
    group = driver.groups[0]
    specs = tuple(dataclasses.replace(s, **change) if s.name == 'home_position_bound' else s
                  for s in group.specs)
    changed = dataclasses.replace(driver, groups=(dataclasses.replace(group, specs=specs),
                                                  *driver.groups[1:]))
    assert ref.render((changed, *nodes[1:])) != ref.render(nodes)


@pytest.mark.parametrize('value, text', [
    (100.0, '100.0'), (1e-05, '1.0e-05'), (2 ** 22, '4194304'), (True, 'true'), ('', "''"),
    ([1e-05, 2.0], '[1.0e-05, 2.0]'), ([1, 2], '[1, 2]'), ('correct', 'correct')])
def test_defaults_are_spelt_as_a_params_file_takes_them(value, text):
    # a double written 100 would be an integer to ROS and 1e-05 a string to YAML
    assert ref.value_text(value) == text


def test_check_mode_exits_0_on_the_committed_file():
    out = subprocess.run([sys.executable, str(SCRIPT), '--check'], capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0, out.stderr
