"""Parameter fuzzing: an independent rclpy participant calls the SetParameters and
SetParametersAtomically services of each node process with wrong types, NaN, infinities, values out
of range, huge strings, read-only and undeclared parameters. Every one is refused with a reason, no
value changes, the process keeps running, and its memory does not grow with further rounds."""
import math
import time

import pytest

from helpers.processes import NodeProcess, Observer, stop_all

# rcl_interfaces/msg/ParameterType
NOT_SET, BOOL, INTEGER, DOUBLE, STRING, BYTES, BOOLS, INTEGERS, DOUBLES, STRINGS = range(10)
HUGE = "x" * 1_000_000
ROUNDS = int(__import__("os").environ.get("EHAFDI_FUZZ_ROUNDS", "5"))
STATUS = {"simulator_node": "eha: simulator", "feature_node": "eha/feature_node: sensor input",
          "monitor_node": "eha: EHA health"}


def value(kind: int, v):
    from rcl_interfaces.msg import ParameterValue
    field = {BOOL: "bool_value", INTEGER: "integer_value", DOUBLE: "double_value", STRING: "string_value",
             BYTES: "byte_array_value", BOOLS: "bool_array_value", INTEGERS: "integer_array_value",
             DOUBLES: "double_array_value", STRINGS: "string_array_value"}.get(kind)
    msg = ParameterValue(type=kind)
    if field:
        setattr(msg, field, v)
    return msg


def attacks(name: str, descriptor, current) -> list:
    """(ParameterValue, what) pairs that must all be refused for this parameter."""
    kind = current.type
    out = []
    wrong = {BOOL: True, INTEGER: 7, DOUBLE: 0.5, STRING: "0.5", BYTES: [b"\x00"] * 3, BOOLS: [True] * 3,
             INTEGERS: [1] * 3, DOUBLES: [1.0] * 3, STRINGS: ["a"]}
    # an integer is taken where a float is asked (as that float): for a double, an integer past its range
    out += [(value(k, v), f"type {k}") for k, v in wrong.items() if k != kind and not (kind == DOUBLE and k == INTEGER)]
    if kind == DOUBLE:
        out += [(value(INTEGER, min(math.floor(r.from_value) - 1, 2**63 - 1)), "an integer below range")
                for r in descriptor.floating_point_range if r.from_value > -2**62]
    out.append((value(NOT_SET, None), "not set (undeclare)"))
    if descriptor.read_only:
        same = {BOOL: current.bool_value, INTEGER: current.integer_value, DOUBLE: current.double_value,
                STRING: current.string_value}[kind]
        out.append((value(kind, same), "read-only, its own value"))
    if kind == DOUBLE:
        # NaN and the infinities always (a range refuses them; a double without one would not)
        out += [(value(DOUBLE, v), repr(v)) for v in (math.nan, math.inf, -math.inf)]
        out += [(value(DOUBLE, v), repr(v)) for v in (-1e308, 1e308, -5e-324, 5e-324)
                if not any(r.from_value <= v <= r.to_value for r in descriptor.floating_point_range)]
        for r in descriptor.floating_point_range:
            span = max(abs(r.to_value - r.from_value), 1e-9)
            out += [(value(DOUBLE, r.from_value - 1e-3 * span), "below range"),
                    (value(DOUBLE, r.to_value + 1e-3 * span), "above range")]
    if kind == INTEGER:
        out += [(value(INTEGER, v), repr(v)) for v in (-2**63, -1)] if descriptor.integer_range else []
        for r in descriptor.integer_range:
            out += [(value(INTEGER, r.from_value - 1), "below range")]
            if r.to_value < 2**63 - 1:
                out.append((value(INTEGER, r.to_value + 1), "above range"))
    if kind == STRING and not descriptor.read_only:
        out.append((value(STRING, "bogus \u00ff"), "not a choice"))
    return out


class Fuzzer:
    """The attacker's clients of one node's parameter services."""

    def __init__(self, observer: Observer, node: str):
        from rcl_interfaces.srv import (
            DescribeParameters,
            GetParameters,
            ListParameters,
            SetParameters,
            SetParametersAtomically,
        )

        n, base = observer.node, f"/eha/{node}"
        self.observer = observer
        self.clients = {"list": n.create_client(ListParameters, f"{base}/list_parameters"),
                        "describe": n.create_client(DescribeParameters, f"{base}/describe_parameters"),
                        "get": n.create_client(GetParameters, f"{base}/get_parameters"),
                        "set": n.create_client(SetParameters, f"{base}/set_parameters"),
                        "atomic": n.create_client(SetParametersAtomically, f"{base}/set_parameters_atomically")}

    def ready(self, timeout_s: float) -> bool:
        return self.observer.spin_until(lambda: all(c.service_is_ready() for c in self.clients.values()), timeout_s)

    def call(self, which: str, request, timeout_s: float = 10.0):
        # a service can be ready before its reply reaches this client (Fast DDS matches the two
        # topics of a service one after the other): a request lost so is asked once more
        for _ in range(2):
            future = self.clients[which].call_async(request)
            if self.observer.spin_until(future.done, timeout_s):
                return future.result()
            self.clients[which].remove_pending_request(future)
        raise AssertionError(f"{which} got no reply within 2 x {timeout_s} s")

    def table(self):
        from rcl_interfaces.srv import DescribeParameters, GetParameters, ListParameters
        names = sorted(self.call("list", ListParameters.Request()).result.names)
        descriptors = self.call("describe", DescribeParameters.Request(names=names)).descriptors
        values = self.call("get", GetParameters.Request(names=names)).values
        return names, descriptors, values


def snapshot(values) -> list:
    # NaN never equals itself: compare the fields as text
    return [repr((v.type, v.bool_value, v.integer_value, v.double_value, v.string_value, list(v.double_array_value)))
            for v in values]


@pytest.mark.parametrize("node, parameters", [
    ("simulator_node", ["step_test_period_s:=0.0"]),     # no step tests: nothing to diagnose here
    ("feature_node", []),
    ("monitor_node", []),
])
def test_every_bad_parameter_is_refused_and_the_node_stays_up(ros_context, tmp_path, node, parameters):
    from rcl_interfaces.msg import Parameter
    from rcl_interfaces.srv import SetParameters, SetParametersAtomically

    if node == "monitor_node":
        parameters = [f"history_dir:={tmp_path}"]
    process = NodeProcess(node, *parameters)
    observer = Observer(ros_context, name="parameter_fuzzer")
    try:
        fuzzer = Fuzzer(observer, node)
        assert fuzzer.ready(30), f"{node} services did not come up: {process.stderr_tail()}"
        names, descriptors, before = fuzzer.table()
        assert len(names) >= 4 and "use_sim_time" in names
        plan = [(name, v, what) for name, d, current in zip(names, descriptors, before)
                for v, what in attacks(name, d, current)]
        plan += [("no_such_parameter", value(DOUBLE, 1.0), "undeclared"),
                 ("x" * 65_536, value(DOUBLE, 1.0), "64 KiB undeclared name")]
        # the large payloads once per request: 1 MB strings to the read-only string parameters (10 kB to
        # the others, see test_a_huge_refused_value_is_not_kept), 1e5 doubles
        plan += [(n, value(STRING, HUGE if d.read_only else HUGE[:10_000]), "long string")
                 for n, d, c in zip(names, descriptors, before) if c.type == STRING]
        plan += [(next(n for n, c in zip(names, before) if c.type == DOUBLE), value(DOUBLES, [1.0] * 100_000),
                  "1e5 doubles")]
        request = SetParameters.Request(parameters=[Parameter(name=n, value=v) for n, v, _ in plan])
        # atomically: one good value among bad ones must not go through either
        good = next(Parameter(name=n, value=c) for n, d, c in zip(names, descriptors, before)
                    if not d.read_only and c.type == DOUBLE)
        mixed = SetParametersAtomically.Request(parameters=[good, request.parameters[0], request.parameters[-1]])
        rss = []
        for round_ in range(ROUNDS):
            results = fuzzer.call("set", request).results
            assert len(results) == len(plan)
            accepted = [(n[:40], what) for (n, _, what), r in zip(plan, results) if r.successful]
            assert not accepted, f"{node} accepted {accepted}"
            silent = [(n[:40], what) for (n, _, what), r in zip(plan, results) if not r.reason.strip()]
            assert not silent, f"{node} refused without a reason: {silent}"
            assert not fuzzer.call("atomic", mixed).result.successful
            rss.append(process.rss_mib())
        assert process.alive(), process.stderr_tail()
        _, _, after = fuzzer.table()
        assert snapshot(after) == snapshot(before), "a refused change took effect"
        # the node still works: it keeps publishing its status
        since = time.monotonic()
        assert observer.spin_until(lambda: observer.last(STATUS[node], since) is not None, 5)
        # each round sends 9+ MB of refused values; the first round may grow the DDS and allocator
        # pools to that size once, later ones must not
        assert rss[-1] - rss[1] < 8.0, rss
        print(f"{node}: {len(plan)} bad values x {ROUNDS} rounds refused; RSS by round {[round(r) for r in rss]} MiB")
        if node == "simulator_node":
            from ehafdi_sim.core.simulator import SETTINGS
            counted = int(observer.values(STATUS[node], since)["refused_parameter_changes"])
            assert counted >= ROUNDS * sum(n in SETTINGS for n, _, _ in plan), counted
            # position commands that are not a position within the end stops: refused and counted
            from std_msgs.msg import Float64

            from ehafdi_common.contract import CMD_POSITION
            command = observer.node.create_publisher(Float64, CMD_POSITION, 10)
            assert observer.spin_until(lambda: command.get_subscription_count() > 0, 5)
            bad = (math.nan, math.inf, -math.inf, 1e308, 0.07, -0.07)
            for v in bad:
                command.publish(Float64(data=v))
                observer.wait(0.02)
            since = time.monotonic()
            assert observer.spin_until(lambda: observer.values(STATUS[node], since).get("refused_commands")
                                       == str(len(bad)), 5), observer.values(STATUS[node])
    finally:
        observer.close()
        codes = stop_all([process])
    assert codes == [0], process.stderr_tail()


def test_refused_parameter_changes_are_counted_on_diagnostics(ros_context, tmp_path):
    from rcl_interfaces.msg import Parameter
    from rcl_interfaces.srv import SetParameters

    processes = [NodeProcess("feature_node"), NodeProcess("monitor_node", f"history_dir:={tmp_path}")]
    observer = Observer(ros_context, name="parameter_counter")
    try:
        counted = {}
        for node, name in (("feature_node", "input_timeout_s"), ("monitor_node", "stale_timeout_s")):
            fuzzer = Fuzzer(observer, node)
            assert fuzzer.ready(30), [p.stderr_tail() for p in processes]
            bad = [Parameter(name=name, value=value(DOUBLE, v)) for v in (math.nan, -1.0, 1e9)]
            assert not any(r.successful for r in fuzzer.call("set", SetParameters.Request(parameters=bad)).results)
            since = time.monotonic()
            assert observer.spin_until(lambda: observer.last(STATUS[node], since) is not None, 5)
            counted[node] = observer.values(STATUS[node], since).get("refused_parameter_changes")
        assert counted == {"feature_node": "3", "monitor_node": "3"}
    finally:
        observer.close()
        stop_all(processes)


def test_a_huge_refused_value_is_not_kept(ros_context):
    from rcl_interfaces.msg import Parameter
    from rcl_interfaces.srv import SetParameters

    process = NodeProcess("simulator_node", "step_test_period_s:=0.0")
    observer = Observer(ros_context, name="huge_value_fuzzer")
    try:
        fuzzer = Fuzzer(observer, "simulator_node")
        assert fuzzer.ready(30), process.stderr_tail()
        request = SetParameters.Request(parameters=[Parameter(name="degradation_profile", value=value(STRING, HUGE))])
        assert not fuzzer.call("set", request).results[0].successful
        before = process.rss_mib()
        for _ in range(20):
            assert not fuzzer.call("set", request).results[0].successful
        grown = process.rss_mib() - before
        assert grown < 8.0, f"20 refused 1 MB values grew the simulator by {grown:.1f} MiB"
    finally:
        observer.close()
        stop_all([process])


def test_a_parameter_of_unknown_type_does_not_kill_the_node(ros_context):
    from rcl_interfaces.msg import Parameter
    from rcl_interfaces.srv import SetParameters

    process = NodeProcess("feature_node")
    observer = Observer(ros_context, name="type_fuzzer")
    try:
        fuzzer = Fuzzer(observer, "feature_node")
        assert fuzzer.ready(30), process.stderr_tail()
        bad = SetParameters.Request(parameters=[Parameter(name="input_timeout_s", value=value(99, None))])
        # the reply within the 10 s of every other call here: 3 s was missed once in a loaded CI run
        result = fuzzer.call("set", bad)
        assert process.alive(), process.stderr_tail()
        assert not result.results[0].successful
    finally:
        observer.close()
        stop_all([process])
