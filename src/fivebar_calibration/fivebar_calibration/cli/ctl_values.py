"""What ``fivebarctl`` reads from a command line and prints (pure: no rclpy).

* ``parse_value``: a parameter value typed on the command line, read as ``ros2 param set`` reads
  it (YAML: ``true``, ``3``, ``0.5``, ``[0.7, 2.4]``, ``abc``), as (ParameterType, value). Types
  stay strict, as in rclpy: ``10`` is an integer and a double parameter refuses it (the
  refusal gets a hint, ``type_hint``). The one exception is ``[]``, which has no type of its own:
  it is sent as the declared array type. ``1e-5`` is a double (YAML 1.1 would make it a string).
* ``format_value``: a parameter value as YAML that ``parse_value`` reads back to the same value.
* ``message_data``: any ROS message as plain dicts and lists (for YAML and JSON output).
* ``status_text``: a DiagnosticStatus (the driver's ``~/status``, the calibration node's
  ``~/progress``, an entry of ``/diagnostics``) as a few lines for people.
"""

from __future__ import annotations

import array
import difflib
import json
import math
import re
from collections.abc import Iterable, Sequence
from typing import Any

import yaml

# rcl_interfaces/msg/ParameterType, spelled here so that this module needs no ROS import
NOT_SET, BOOL, INTEGER, DOUBLE, STRING = 0, 1, 2, 3, 4
BYTE_ARRAY, BOOL_ARRAY, INTEGER_ARRAY, DOUBLE_ARRAY, STRING_ARRAY = 5, 6, 7, 8, 9
TYPE_NAMES = {NOT_SET: 'not set', BOOL: 'bool', INTEGER: 'integer', DOUBLE: 'double',
              STRING: 'string', BYTE_ARRAY: 'byte[]', BOOL_ARRAY: 'bool[]',
              INTEGER_ARRAY: 'integer[]', DOUBLE_ARRAY: 'double[]', STRING_ARRAY: 'string[]'}
ARRAY_TYPES = (BYTE_ARRAY, BOOL_ARRAY, INTEGER_ARRAY, DOUBLE_ARRAY, STRING_ARRAY)
LEVELS = {0: 'OK', 1: 'WARN', 2: 'ERROR', 3: 'STALE'}
#: A number in exponent form without a point (``1e-5``): YAML 1.1 reads it as a string.
_EXPONENT = re.compile(r'[-+]?(\d+\.?\d*|\.\d+)[eE][-+]?\d+')


def _number(value: Any) -> Any:
    return float(value) if isinstance(value, str) and _EXPONENT.fullmatch(value) else value


def parse_value(text: str, declared: int = NOT_SET) -> tuple[int, Any]:
    """(ParameterType, value) of ``text`` as ``ros2 param set`` reads it; ``declared`` (the
    parameter's type) only gives ``[]`` its array type."""
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        return STRING, text
    value = [_number(v) for v in value] if isinstance(value, list) else _number(value)
    if isinstance(value, bool):
        return BOOL, value
    if isinstance(value, int):
        return INTEGER, value
    if isinstance(value, float):
        return DOUBLE, value
    if isinstance(value, list):
        if not value:
            return (declared if declared in ARRAY_TYPES else BOOL_ARRAY), []
        for kind, ptype in ((bool, BOOL_ARRAY), (int, INTEGER_ARRAY), (float, DOUBLE_ARRAY),
                            (str, STRING_ARRAY)):
            # bool is an int in Python: an integer array holds no bools
            if all(isinstance(v, kind) and (kind is bool or not isinstance(v, bool))
                   for v in value):
                return ptype, value
        return STRING, text
    # a YAML string as YAML reads it (quotes make '1' a string); anything else as typed
    return STRING, value if isinstance(value, str) else text


def type_hint(text: str, sent: int, declared: int) -> str:
    """How to write ``text`` for a parameter of type ``declared`` ('' when nothing helps)."""
    if sent == INTEGER and declared == DOUBLE:
        return f' (write {text.strip()}.0 for a double)'
    if sent == INTEGER_ARRAY and declared == DOUBLE_ARRAY:
        _, items = parse_value(text)
        return f' (write [{", ".join(f"{float(v)!r}" for v in items)}] for a double[])'
    if sent == DOUBLE and declared == INTEGER:
        return ' (an integer, without a decimal point)'
    if sent != declared and declared != NOT_SET:
        return f' ({TYPE_NAMES.get(declared, "?")} expected, {TYPE_NAMES.get(sent, "?")} given)'
    return ''


def _scalar(v: Any) -> str:
    if isinstance(v, bool):
        return 'true' if v else 'false'
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ('.nan' if math.isnan(v) else
                                                  ('.inf' if v > 0 else '-.inf'))
    if isinstance(v, int):
        return str(v)
    text = str(v)
    try:
        plain = text != '' and yaml.safe_load(text) == text and ',' not in text \
            and not text.startswith(('[', '{', "'", '"'))
    except yaml.YAMLError:
        plain = False
    # quoted where YAML would read it as something else ('true', '1', '')
    return text if plain else "'" + text.replace("'", "''") + "'"


def format_value(value: Any) -> str:
    """A parameter value as one line of YAML (``[0.785, 2.356]``, ``true``, ``''``)."""
    if isinstance(value, (list, tuple, array.array)) or hasattr(value, 'tolist'):
        items = value.tolist() if hasattr(value, 'tolist') else list(value)
        return '[' + ', '.join(_scalar(v) for v in items) + ']'
    return _scalar(value)


def plain(value: Any) -> Any:
    """A parameter value as JSON-able data (arrays as lists)."""
    if hasattr(value, 'tolist'):
        return value.tolist()
    if isinstance(value, (tuple, array.array)):
        return list(value)
    return value


def close_names(name: str, known: Iterable[str]) -> str:
    """' (did you mean a, b?)' for a misspelt name, '' when nothing is close."""
    near = difflib.get_close_matches(name, list(known), n=3, cutoff=0.6)
    return f' (did you mean {", ".join(near)}?)' if near else ''


def message_data(msg: Any) -> Any:
    """A ROS message (or a field of one) as plain dicts, lists and scalars."""
    fields = getattr(type(msg), 'get_fields_and_field_types', None)
    if fields is not None:
        return {name: message_data(getattr(msg, name)) for name in fields()}
    if isinstance(msg, (bytes, bytearray)):
        return list(msg) if len(msg) != 1 else msg[0]
    if isinstance(msg, (list, tuple, array.array)) or hasattr(msg, 'tolist'):
        items = msg.tolist() if hasattr(msg, 'tolist') else list(msg)
        return [message_data(v) for v in items]
    if isinstance(msg, float) and not math.isfinite(msg):
        return str(msg)   # JSON has no NaN or infinity
    return msg


def message_text(msg: Any, data: Any = None) -> str:
    """A message for people: a String's text (JSON indented), else YAML of its fields."""
    data = message_data(msg) if data is None else data
    if isinstance(data, dict) and list(data) == ['data'] and isinstance(data['data'], str):
        try:
            return json.dumps(json.loads(data['data']), indent=2)
        except ValueError:
            return data['data']
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=99).rstrip()


def level_name(level: Any) -> str:
    raw = level[0] if isinstance(level, (bytes, bytearray)) else int(level)
    return LEVELS.get(raw, str(raw))


def status_text(name: str, level: Any, message: str,
                values: Sequence[tuple[str, str]]) -> str:
    """``<name>: <LEVEL>: <message>`` and one indented ``key: value`` line per entry."""
    lines = [f'{name}: {level_name(level)}: {message}']
    lines += [f'  {k}: {v}'.rstrip() for k, v in values]
    return '\n'.join(lines)
