"""Node parameters declared from the node's one table (ehafdi_common.parameter_table): declared,
described, taken as declared and checked here; the node applies what is accepted."""

from __future__ import annotations

from typing import Callable, Mapping

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult

from ehafdi_common.parameter_table import ParameterSpec, ParameterValueError


def descriptor(spec: ParameterSpec) -> ParameterDescriptor:
    """What `ros2 param describe` shows of a parameter: its text, read-only flag and range."""
    out = ParameterDescriptor(description=spec.text(), read_only=spec.read_only)
    if spec.choices or spec.low is None or spec.high is None or spec.kind is bool:
        return out
    if spec.kind is int:
        out.integer_range = [IntegerRange(from_value=int(spec.low), to_value=int(spec.high), step=1)]
    elif spec.kind is float:
        out.floating_point_range = [FloatingPointRange(from_value=float(spec.low), to_value=float(spec.high))]
    return out


def _as_declared(parameter, table: Mapping[str, ParameterSpec]):
    """An integer given for a float parameter, as the float (YAML `12`, `ros2 param set ... 12`);
    integers for a float array likewise."""
    from rclpy.parameter import Parameter

    spec = table.get(parameter.name)
    if spec is not None and spec.kind is float and parameter.type_ == Parameter.Type.INTEGER:
        return Parameter(parameter.name, value=float(parameter.value))
    if (spec is not None and isinstance(spec.default, (list, tuple)) and spec.default
            and isinstance(spec.default[0], float) and parameter.type_ == Parameter.Type.INTEGER_ARRAY):
        return Parameter(parameter.name, value=[float(v) for v in parameter.value])
    return parameter


def declare_table(node, table: Mapping[str, ParameterSpec],
                  check: Callable[[Mapping], str] | None = None) -> dict:
    """Declare every parameter of the node's table; returns {name: value} as set at start-up.

    Requested changes are then taken as declared (an integer for a float) before the node's
    on-set callbacks, and every one is checked against its spec there; `check` gets the checked
    {name: value} of one request and returns why it is refused ('' to accept), for what a spec
    cannot say (one parameter against another). The node applies accepted changes in its own
    post-set callback.
    """
    overrides = getattr(node, "_parameter_overrides", {})      # rclpy keeps them here, by name
    for name in table:
        if name in overrides:
            overrides[name] = _as_declared(overrides[name], table)
    values = {name: node.declare_parameter(name, spec.default, descriptor(spec)).value
              for name, spec in table.items()}
    # rclpy sets the concatenation of what its pre-set callbacks return: this one returns the
    # request as declared, and a node's other pre-set callbacks (counters) return nothing
    node.add_pre_set_parameters_callback(lambda parameters: [_as_declared(p, table) for p in parameters])

    def on_set(parameters) -> SetParametersResult:
        try:
            checked = {p.name: table[p.name].check(p.name, p.value) for p in parameters if p.name in table}
        except ParameterValueError as error:
            return SetParametersResult(successful=False, reason=str(error))
        reason = check(checked) if check is not None and checked else ""
        return SetParametersResult(successful=not reason, reason=reason)

    node.add_on_set_parameters_callback(on_set)
    return values


class ChangeCounter:
    """Counts the changes of a node's own parameters that were asked for and that were applied:
    the difference was refused (its range, its read-only flag, or the node's own check), which
    /diagnostics shows as refused_parameter_changes."""

    def __init__(self, node, names):
        self.names = frozenset(names)
        self.requested = self.applied = 0
        node.add_pre_set_parameters_callback(self._requested)
        node.add_post_set_parameters_callback(self._applied)

    @property
    def refused(self) -> int:
        return self.requested - self.applied

    def _requested(self, parameters):
        self.requested += sum(p.name in self.names for p in parameters)
        return []       # rclpy sets what every pre-set callback returns, joined: declare_table's list alone

    def _applied(self, parameters) -> None:
        self.applied += sum(p.name in self.names for p in parameters)


def answer_malformed_parameter_requests(node) -> None:
    """Make the node's set_parameters services refuse a parameter whose value type is unknown.

    rclpy's own service callbacks raise on it (Parameter.Type(99)), and the exception would leave
    the executor and end the node; the caller would get no answer either.
    """
    from rcl_interfaces.srv import SetParameters, SetParametersAtomically

    for service in node.services:
        if service.srv_type in (SetParameters, SetParametersAtomically):
            service.callback = _refusing_malformed(service.callback, service.srv_type is SetParametersAtomically)


def _known_type(parameter_msg) -> bool:
    from rclpy.parameter import Parameter

    try:
        Parameter.Type(parameter_msg.value.type)
        return True
    except ValueError:
        return False


def _refusing_malformed(callback, atomically: bool):
    from rcl_interfaces.msg import SetParametersResult

    def refusal(p):
        return SetParametersResult(successful=False,
                                   reason=f"parameter {p.name!r}: unknown value type {p.value.type}")

    def answer(request, response):
        bad = [p for p in request.parameters if not _known_type(p)]
        if not bad:
            return callback(request, response)
        if atomically:      # all or nothing: nothing is applied
            response.result = refusal(bad[0])
            return response
        good = type(request)(parameters=[p for p in request.parameters if _known_type(p)])
        results = iter(callback(good, type(response)()).results if good.parameters else ())
        response.results = [next(results) if _known_type(p) else refusal(p) for p in request.parameters]
        return response

    return answer
