"""Parameter texts shared by the nodes: the one line for a start value rclpy refused.

A node declares its parameters at start; rclpy refuses a ``-p`` / ``--params-file`` value of the
wrong type or outside the descriptor's range with an exception. Every fivebar node turns that
into one line (FATAL in the log, non-zero exit), never a traceback. Types are strict, as in
rclpy: ``-p time_scale:=10`` is an integer and a double parameter refuses it; the line says how
to write the value instead (``10.0``). Runtime writes (``ros2 param set``) are refused by rclpy
with the same reason in the answer.
"""

from __future__ import annotations

import re

from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterException,
)

_TYPE_TEXT = re.compile(r"to '(?P<value>.*)' of type '(?P<got>\w+)', "
                        r"expecting type '(?:Type\.)?(?P<want>\w+)'")
START_VALUE_ERRORS = (InvalidParameterTypeException, InvalidParameterValueException,
                      ParameterException)


def _hint(value: str, got: str, want: str) -> str:
    if got == 'INTEGER' and want == 'DOUBLE':
        return f' (write {value}.0 for a double)'
    if got == 'INTEGER_ARRAY' and want == 'DOUBLE_ARRAY':
        items = [v.strip() for v in value.strip('[]').split(',') if v.strip()]
        return f' (write [{", ".join(v if "." in v else v + ".0" for v in items)}])'
    if got == 'DOUBLE' and want == 'INTEGER':
        return ' (an integer, without a decimal point)'
    return ''


def start_value_error(name: str, exc: Exception) -> str:
    """One line for a start value of ``name`` that rclpy refused at declaration."""
    text = str(exc.args[0]) if exc.args else str(exc)
    text = text.removesuffix(f': {name}')   # rclpy appends the name
    m = _TYPE_TEXT.search(text)
    hint = _hint(m['value'], m['got'], m['want']) if m else ''
    return f'bad start value for {name}: {text}{hint}'
