"""The one parameter-declaration helper of all nodes: ParamSpec (pure), declare_parameters and
parameter_value (rclpy, on a node of the test's own Context), StartupError for a refused value."""

import pytest
import rclpy
from rclpy.context import Context
from rclpy.parameter import Parameter

from fivebar_interfaces_py.contract.param_spec import ParamSpec, usage
from fivebar_interfaces_py.runtime.parameters import (
    StartupError,
    declare_parameters,
    descriptor,
    parameter_value,
)

SPECS = (
    ParamSpec('rate', 100.0, 'sample rate', 'Hz', (0.1, 2000.0)),
    ParamSpec('count', 3, 'points per side', range=(1, 50)),
    ParamSpec('flag', True, 'a switch'),
    ParamSpec('mode', 'a', 'the mode', choices=('a', 'b')),
    ParamSpec('home', [0.7, 2.4], 'home angles', 'rad', length=(2,)),
    ParamSpec('extended', [], 'five lengths or none', 'm', length=(0, 5)),
    ParamSpec('ids', [], 'node ids', type='integer[]'),
    ParamSpec('fixed', [], 'read-only empty list', read_only=True),
    ParamSpec('whole', [1, 2], 'a double list given as integers'),
)


def test_types_follow_the_default_unless_given():
    types = [s.param_type for s in SPECS]
    assert types == ['double', 'integer', 'bool', 'string', 'double[]', 'double[]',
                     'integer[]', 'double[]', 'double[]']
    assert SPECS[4].type_text == 'double[2]' and SPECS[5].type_text == 'double[0 or 5]'
    assert SPECS[0].describe() == 'sample rate [Hz]' and SPECS[2].describe() == 'a switch'
    assert SPECS[3].constraints() == 'one of a, b'
    assert SPECS[5].constraints() == '0 or 5 values'
    with pytest.raises(TypeError, match='no ROS type'):
        ParamSpec('x', None, 'nothing')
    with pytest.raises(ValueError, match='type must be one of'):
        ParamSpec('x', [], 'bad', type='float[]')


def test_usage_lists_type_unit_range_and_choices():
    text = usage('prog', 'what it does', SPECS)
    assert text.startswith('usage: prog [-h] [--ros-args')
    assert '  rate (double, Hz, range [0.1, 2000]) default 100.0' in text
    assert '  mode (string, one of a|b) default' in text
    assert '  fixed (double[], read only) default []' in text


def test_descriptor_has_text_ranges_and_read_only():
    d = descriptor(SPECS[0])
    assert d.description == 'sample rate [Hz]' and not d.read_only
    assert (d.floating_point_range[0].from_value, d.floating_point_range[0].to_value) == \
        (0.1, 2000.0)
    d = descriptor(SPECS[1])
    assert (d.integer_range[0].from_value, d.integer_range[0].to_value) == (1, 50)
    assert descriptor(SPECS[3]).additional_constraints == 'one of a, b'


@pytest.fixture
def make_node(ros_domain):
    context = Context()
    rclpy.init(context=context, domain_id=ros_domain)
    nodes = []

    def make(**overrides):
        node = rclpy.create_node('param_spec_test', context=context, parameter_overrides=[
            Parameter(k, value=v) for k, v in overrides.items()])
        nodes.append(node)
        return node

    yield make
    for node in nodes:
        node.destroy_node()
    context.try_shutdown()


def test_declare_parameters_declares_defaults_and_empty_arrays(make_node):
    node = make_node()
    declare_parameters(node, SPECS)
    values = {s.name: parameter_value(node, s.name) for s in SPECS}
    assert values == {'rate': 100.0, 'count': 3, 'flag': True, 'mode': 'a', 'home': [0.7, 2.4],
                      'extended': [], 'ids': [], 'fixed': [], 'whole': [1.0, 2.0]}
    assert isinstance(values['whole'][0], float) and type(values['home']) is list
    assert node.get_parameter('extended').type_ == Parameter.Type.DOUBLE_ARRAY
    assert node.get_parameter('ids').type_ == Parameter.Type.INTEGER_ARRAY
    assert node.describe_parameter('fixed').read_only
    assert node.describe_parameter('rate').description == 'sample rate [Hz]'
    r, = node.set_parameters([Parameter('rate', value=5000.0)])
    assert not r.successful and 'out of range' in r.reason
    r, = node.set_parameters([Parameter('fixed', Parameter.Type.DOUBLE_ARRAY, [1.0])])
    assert not r.successful


def test_start_values_override_and_refusals_are_one_line(make_node):
    node = make_node(extended=[0.025, 0.07, 0.07, 0.1, 0.1], ids=[3, 4], rate=250.0)
    declare_parameters(node, SPECS)
    assert parameter_value(node, 'extended') == [0.025, 0.07, 0.07, 0.1, 0.1]
    assert parameter_value(node, 'ids') == [3, 4] and parameter_value(node, 'rate') == 250.0
    for bad, text in [({'rate': 10}, "bad start value for rate: Trying to set parameter 'rate' "
                       "to '10' of type 'INTEGER', expecting type 'DOUBLE' (write 10.0 for a "
                       "double)"),
                      ({'count': 0}, 'bad start value for count: '),
                      ({'home': [1, 2]}, '(write [1.0, 2.0])')]:
        node = make_node(**bad)
        with pytest.raises(StartupError) as info:
            declare_parameters(node, SPECS)
        assert text in str(info.value) and '\n' not in str(info.value), str(info.value)
