"""Node parameters from ``stableinv_ros.params`` tables: descriptors and validation.

``declare(node, params)`` declares each ``Param`` with a ParameterDescriptor
(type, description with unit, integer/floating-point range, read-only flag) and
installs one on-set-parameters callback that rejects wrong types and out-of-range
values with the reason ``Param.check`` gives (e.g. "step must be >= 0.0001 and
<= 0.2 s, got 0.5"), and a pre-set callback that takes an integer for a float
parameter as that float (rclpy would refuse ``rate := 500`` by its type).
"""
from __future__ import annotations

import re

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType, SetParametersResult)
from rclpy.exceptions import ParameterUninitializedException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.parameter import Parameter

from ..errors import ParameterError
from ..params import Param

_TYPES = {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
          float: ParameterType.PARAMETER_DOUBLE, str: ParameterType.PARAMETER_STRING,
          list: ParameterType.PARAMETER_STRING_ARRAY}


#: what rcl raises for ROS arguments it refuses (a --params-file it cannot open or
#: parse) and for an invalid topic name
RCLError = _rclpy.RCLError


def rcl_reason(exc: BaseException) -> str:
    """rcl's message without its C source locations (', at /project/src/...c:271')."""
    return re.sub(r',? at /\S+:\d+', '', str(exc)).strip()


def topic_name_error(node, value: str) -> str:
    """Why rcl cannot resolve the topic name ``value`` on ``node``, or '' where it can."""
    try:
        node.resolve_topic_name(value)
    except RCLError as exc:
        return rcl_reason(exc)
    return ''


def check_topic_name(node, name: str) -> None:
    """ParameterError unless the string parameter ``name`` is '' or a topic name rcl
    can resolve (an invalid one killed the node when its publisher was made)."""
    value = node.get_parameter(name).value
    why = topic_name_error(node, value) if value else ''
    if why:
        raise ParameterError(f'{node.get_name()}: {name} must be a valid ROS topic name '
                             f"('' = the default), got {value!r}: {why}")


def descriptor(p: Param, read_only=False) -> ParameterDescriptor:
    unit = f' [{p.unit}]' if p.unit else ''
    ptype = (ParameterType.PARAMETER_DOUBLE_ARRAY if p.type is list and p.item is float
             else _TYPES[p.type])
    d = ParameterDescriptor(name=p.name, type=ptype,
                            description=f'{p.help}{unit}', read_only=read_only,
                            additional_constraints=p.range_text())
    if p.type is int and (p.min is not None or p.max is not None):
        lo = int(p.min if p.min is not None else -2 ** 62)
        d.integer_range = [IntegerRange(from_value=lo + (1 if p.min_exclusive else 0),
                                        to_value=int(p.max if p.max is not None else 2 ** 62),
                                        step=1)]
    elif p.type is float and (p.min is not None or p.max is not None):
        lo = p.min if p.min is not None else -1e308
        if p.automatic is not None:      # the range must let the sentinel through
            lo = min(lo, p.automatic)
        d.floating_point_range = [FloatingPointRange(
            from_value=float(lo),
            to_value=float(p.max if p.max is not None else 1e308), step=0.0)]
    return d


def check(p: Param, value):
    """Param.check with the strict types of ROS parameters (no str -> float)."""
    if p.type is list:
        if isinstance(value, (str, bytes)) or not hasattr(value, '__len__'):
            raise ParameterError(f'{p.name} must be a list ({p.range_text()}), got {value!r}')
        if p.item is float:
            value = [float(v) if isinstance(v, int) and not isinstance(v, bool) else v
                     for v in value]
            if not all(isinstance(v, float) for v in value):
                raise ParameterError(f'{p.name} must be a list of floats ({p.range_text()}), '
                                     f'got {list(value)!r}')
        return p.check(list(value))
    if p.type is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if p.type is float and not isinstance(value, float):
        raise ParameterError(f'{p.name} must be of type float ({p.range_text()}), got {value!r}')
    if p.type is int and not isinstance(value, int):
        raise ParameterError(f'{p.name} must be of type int ({p.range_text()}), got {value!r}')
    if p.type is str and not isinstance(value, str):
        raise ParameterError(f'{p.name} must be a string ({p.range_text()}), got {value!r}')
    return p.check(value)


def declare(node, params, read_only=(), on_change=None):
    """Declare ``params`` (iterable of Param) on ``node``; returns {name: Param}."""
    table = {p.name: p for p in params}
    for p in table.values():
        default = list(p.default) if p.type is list else p.default
        node.declare_parameter(p.name, default, descriptor(p, p.name in read_only))

    def _on_set(parameters):
        for param in parameters:
            p = table.get(param.name)
            if p is None:
                continue
            if param.type_ == Parameter.Type.NOT_SET:
                return SetParametersResult(successful=False,
                                           reason=f'{param.name} cannot be undeclared')
            try:
                check(p, param.value)
            except ParameterError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        if on_change is not None:
            reason = on_change(parameters)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _int_to_double(parameters):
        # `ros2 param set /player_node rate 500` sends an INTEGER, which rclpy refuses for a
        # DOUBLE parameter before any callback sees it; a whole number is a float here
        out = []
        for param in parameters:
            p = table.get(param.name)
            if p is not None and param.type_ == Parameter.Type.INTEGER and p.type is float:
                param = Parameter(param.name, Parameter.Type.DOUBLE, float(param.value))
            elif (p is not None and p.type is list and p.item is float
                  and param.type_ == Parameter.Type.INTEGER_ARRAY):
                param = Parameter(param.name, Parameter.Type.DOUBLE_ARRAY,
                                  [float(v) for v in param.value])
            out.append(param)
        return out

    node.add_pre_set_parameters_callback(_int_to_double)
    node.add_on_set_parameters_callback(_on_set)
    # Values given at start-up (--params-file, -p) bypass the callback: check them now.
    for p in table.values():
        try:
            value = node.get_parameter(p.name).value
        except ParameterUninitializedException:
            # a params file's empty list has no type in ROS 2, so rclpy leaves it unset
            empty = " (an empty list [] has no type in ROS 2: write [''])" if p.type is list \
                else ''
            raise ParameterError(f'{node.get_name()}: {p.name} has no value{empty}') from None
        try:
            check(p, value)
        except ParameterError as exc:
            raise ParameterError(f'{node.get_name()}: {exc}') from None
    return table


def values(node, table) -> dict:
    return {name: node.get_parameter(name).value for name in table}


def freeze_use_sim_time(node):
    """Refuse changes of ``use_sim_time`` after start-up, for a node that reads it once
    (its /clock subscription, or the clock of the recording's log times, is set up from
    it). rclpy accepted the set and the node went on as before (the player, the plant),
    or the recorder wrote log time 0 from then on (a robustness review)."""
    def _on_set(parameters):
        for param in parameters:
            if param.name == 'use_sim_time':
                return SetParametersResult(
                    successful=False,
                    reason=f'{node.get_name()} reads use_sim_time once at start-up: give it as '
                           '--ros-args -p use_sim_time:=true|false when the node starts')
        return SetParametersResult(successful=True)
    node.add_on_set_parameters_callback(_on_set)
