"""Every parameter with a fixed set of choices refuses any other start value, with the words
a refused write gets at run time (``parameters.declare_parameters``), in this process."""

from __future__ import annotations

import pytest
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter

from fivebar_calibration import settings as cfg
from fivebar_driver.nodes import driver as driver_node
from fivebar_driver.nodes import interferometer as interferometer_node
from fivebar_interfaces_py.contract import names
from fivebar_interfaces_py.contract.param_spec import ParamSpec
from fivebar_interfaces_py.runtime.parameters import StartupError, declare_parameters


def _choice_specs() -> list[ParamSpec]:
    specs = {(s.name, s.choices): s for s in (*driver_node.ALL_PARAMS,
                                              *interferometer_node.ALL_PARAMS,
                                              *cfg.PARAMETERS.values()) if s.choices}
    return list(specs.values())


@pytest.mark.parametrize('spec', _choice_specs(), ids=lambda s: s.name)
def test_every_parameter_with_choices_refuses_another_start_value(ros_domain, spec):
    context = Context()
    rclpy.init(context=context, domain_id=ros_domain)
    try:
        node = Node('n', context=context, parameter_overrides=[Parameter(spec.name,
                                                                         value='maybe')])
        with pytest.raises(StartupError) as refused:
            declare_parameters(node, [spec])
        node.destroy_node()
    finally:
        context.try_shutdown()
    assert str(refused.value) == \
        f'bad start value: {spec.name} must be one of {", ".join(spec.choices)}, got \'maybe\''


def test_the_driver_refuses_an_unknown_slip_policy_at_start_as_a_write_is_refused(make_driver,
                                                                                 ros_domain):
    runtime = make_driver().set_parameters([Parameter(names.P_INDEX_SLIP_POLICY,
                                                      value='maybe')])[0]
    assert not runtime.successful
    context = Context()
    rclpy.init(context=context, domain_id=ros_domain)
    try:
        with pytest.raises(StartupError) as refused:
            driver_node.DriverNode(context=context, parameter_overrides=[
                Parameter(names.P_SIM_PROFILE, value='paper_simulation'),
                Parameter(names.P_INDEX_SLIP_POLICY, value='maybe')])
    finally:
        context.try_shutdown()
    assert str(refused.value) == f'bad start value: {runtime.reason}'
