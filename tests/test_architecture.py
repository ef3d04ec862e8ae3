"""The shape of the code (issue 8), counted with ``ast``: sizes, and where ROS may be imported.

* no class in src/ over 450 lines, no function over 80;
* at most a quarter of src/ lines in files that import ROS (rclpy, launch, message packages);
* the pure cores import no ROS at all: the procedure, the identification library, the models.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / 'src'
MAX_CLASS, MAX_FUNCTION, MAX_ROS_SHARE = 450, 80, 0.25
ROS_MODULES = ('rclpy', 'launch', 'launch_ros', 'rcl_interfaces', 'std_msgs', 'std_srvs',
               'sensor_msgs', 'geometry_msgs', 'diagnostic_msgs', 'builtin_interfaces')
#: Modules that must stay free of ROS (pure cores, STYLE.md).
PURE = ('fivebar_calibration/procedure.py', 'fivebar_calibration/run_record.py',
        'fivebar_calibration/rig_port.py', 'fivebar_calibration/settings.py',
        'fivebar_calibration/sweep_plan.py', 'fivebar_calibration/sampling.py',
        'fivebar_calibration/persist.py', 'fivebar_calibration/report.py',
        'fivebar_calibration/sweep_csv.py', 'fivebar_calibration/identification/',
        'fivebar_driver/motor.py', 'fivebar_driver/controller.py', 'fivebar_driver/backend.py',
        'fivebar_driver/sim_motors.py', 'fivebar_driver/sensor.py',
        'fivebar_driver/interferometer_model.py', 'fivebar_driver/params.py',
        'fivebar_interfaces_py/kinematics.py', 'fivebar_interfaces_py/measurement.py',
        'fivebar_interfaces_py/names.py', 'fivebar_interfaces_py/param_spec.py',
        'fivebar_interfaces_py/naming.py', 'fivebar_calibration/repeatability.py',
        'fivebar_calibration/adoption.py', 'fivebar_driver/index_slip.py',
        'fivebar_driver/lease.py', 'fivebar_driver/calibration_record.py',
        'fivebar_driver/plant_errors.py', 'fivebar_driver/profiles.py')


def _files() -> list[Path]:
    return sorted(p for p in SRC.rglob('*.py') if 'build' not in p.parts)


def _imports_ros(tree: ast.AST) -> bool:
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            mods = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            mods = [node.module or '']
        else:
            continue
        if any(m.split('.')[0] in ROS_MODULES for m in mods):
            return True
    return False


def _sizes(tree: ast.AST):
    for node in ast.walk(tree):
        if isinstance(node, (ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            yield node, node.end_lineno - node.lineno + 1


def test_no_class_over_450_lines_and_no_function_over_80():
    big = []
    for path in _files():
        for node, n in _sizes(ast.parse(path.read_text())):
            limit = MAX_CLASS if isinstance(node, ast.ClassDef) else MAX_FUNCTION
            if n > limit:
                big.append(f'{path.relative_to(SRC)}:{node.lineno} {node.name} {n} lines')
    assert not big, big


def test_at_most_a_quarter_of_the_lines_live_in_files_that_import_ros():
    total = ros = 0
    for path in _files():
        text = path.read_text()
        n = len(text.splitlines())
        total += n
        ros += n if _imports_ros(ast.parse(text)) else 0
    assert ros / total <= MAX_ROS_SHARE, f'{ros} of {total} lines ({ros / total:.1%})'


@pytest.mark.parametrize('module', PURE)
def test_pure_cores_import_no_ros(module):
    paths = [p for p in _files() if f'/{module}' in str(p) or
             (module.endswith('/') and f'/{module}' in str(p.parent) + '/')]
    assert paths, f'{module} not found'
    for path in paths:
        assert not _imports_ros(ast.parse(path.read_text())), path
