"""ROS 2 monitor node: diagnoses every valid step window, publishes health, prognosis, diagnostics.

Thin wrapper around core.monitoring.ActuatorMonitor (the Diagnoser that ehafdi-eval uses, and the
actuator's history and prognosis). It refuses to run without a model trained for the current
feature pipeline. It keeps the evidence of its alarms (core.health.evidence): the features,
health, prognosis and its /diagnostics around each alarm, and the raw sensor blocks of that span
asked of the feature node (~/evidence_blocks), written to MCAP by a thread of the core's, after
the health is published.
"""

from __future__ import annotations

import dataclasses
import os
import sys
import time
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import FluidPressure
from std_srvs.srv import Trigger

from ehafdi_common.contract import (
    DIAGNOSTICS,
    DIAGNOSTICS_PERIOD_S,
    DIAGNOSTICS_QOS,
    FEATURES,
    FEATURES_QOS,
    HEALTH,
    HEALTH_QOS,
    PROGNOSIS,
    PROGNOSIS_QOS,
    SENSOR_TOPICS,
    SUPPLY_PRESSURE,
    SUPPLY_PRESSURE_QOS,
    UNIT_SERIAL_PATTERN,
    actuator_name,
)
from ehafdi_common.diagnostics import diagnostic_status, publish_statuses, status_name
from ehafdi_common.node_runner import spin
from ehafdi_common.parameter_table import ParameterSpec
from ehafdi_common.parameters import ChangeCounter, declare_table
from ehafdi_monitor.core.diagnosis.commissioning import COMMISSION_WINDOWS
from ehafdi_monitor.core.diagnosis.diagnoser import STEP_TOLERANCE, Diagnoser, resolve_model_path
from ehafdi_monitor.core.health.confirmation import (
    CONFIRMATION_VOTES,
    CONFIRMATION_WINDOWS,
    LevelConfirmation,
    confirmation_problem,
)
from ehafdi_monitor.core.health.evidence import (
    AlarmWatch,
    EvidenceConfig,
    EvidenceJob,
    EvidenceRecorder,
    EvidenceRing,
    EvidenceWriter,
    PackedBlocks,
    check_packed,
    evidence_metadata,
    file_name,
    file_prefix,
    full_definition,
)
from ehafdi_monitor.core.health.monitoring import ActuatorMonitor
from ehafdi_monitor.core.prognosis.history import Retention, default_history_dir, store_name
from ehafdi_monitor.core.prognosis.operating import DEFAULT_MAX_GAP_S
from ehafdi_monitor.core.prognosis.tracker import HealthTracker
from ehafdi_monitor.core.prognosis.trend import PrognosisConfig
from ehafdi_monitor.nodes.messages import health_message, prognosis_message, window_input
from ehafdi_msgs.msg import Health, Prognosis, SampleBlock, StepFeatures
from ehafdi_msgs.srv import EvidenceBlocks, RecordMaintenance
from ehafdi_physics.tolerances import ToleranceTable

# Damage moves over hours: a forecast per step test (every 0.5 s in the simulation) repeats the
# last one, and costs as much as the diagnosis's fit.
PROGNOSIS_PERIOD_S = 5.0

PARAMETERS = {  # the node's one table: name -> ParameterSpec (ehafdi_common.parameter_table)
    "model_file": ParameterSpec("", description="trained cascade; empty: the model shipped with ehafdi_monitor",
                                read_only=True),
    "stale_timeout_s": ParameterSpec(3.0, 0.1, 3600.0, "s", "no current diagnosis for this long: STALE, and the "
                                     "health is republished with current false; a window older than this on "
                                     "arrival is not current"),
    "step_tolerance": ParameterSpec(STEP_TOLERANCE, 0.0, 0.05, "fraction", "allowed relative difference of the "
                                    "step amplitude from the trained step (the nets know no other)"),
    "history_dir": ParameterSpec("", description="folder of the diagnosis history, one SQLite file per actuator; "
                                 "empty: $ROS_HOME/ehafdi (~/.ros/ehafdi)", read_only=True),
    "history_max_rows": ParameterSpec(200_000, 100, 100_000_000, "", "diagnoses the history keeps per actuator",
                                      read_only=True),
    "end_of_life_pct": ParameterSpec(15.0, 1.0, 50.0, "%", "damage that ends a fault's useful life", read_only=True),
    "eol_warn_horizon_h": ParameterSpec(24.0, 0.0, 1e6, "h", "WARN when the 5 % bound of the time to the end of "
                                        "life is within this many operating hours and the trend shows growth (damage's lower 95 % bound "
                                        "above 1 %, rate's above 0)"),
    "prognosis_period_s": ParameterSpec(PROGNOSIS_PERIOD_S, 0.0, 86400.0, "s", "forecast and publish the prognosis "
                                        "again after this much window time, and at once when a trend begins a new "
                                        "segment; every diagnosis still goes into the history and the trend; 0: "
                                        "after every diagnosis"),
    "operating_gap_s": ParameterSpec(DEFAULT_MAX_GAP_S, 1.0, 86400.0, "s", "the trends run on operating time: "
                                     "each window adds the time since the one before, up to this; a longer gap is "
                                     "the unit parked, and ages it only this much"),
    "supply_pressure_timeout_s": ParameterSpec(1.0, 0.01, 3600.0, "s", "a supply_pressure reading older than this is "
                                               "not used: the nominal pressure is assumed"),
    "unit_serial": ParameterSpec("", description="serial of the unit on this actuator; its baseline and history are "
                                 "kept under it; a new serial is a new unit, diagnosed against its tolerances until "
                                 "commissioned; empty: the actuator's name", pattern=UNIT_SERIAL_PATTERN),
    "auto_commission": ParameterSpec(True, description="commission a serial never seen on its first diagnosable "
                                     "windows, unless it reads worn (then ~/commission does it); false: only by "
                                     "~/commission"),
    "commission_windows": ParameterSpec(COMMISSION_WINDOWS, 5, 1000, "", "diagnosable windows a commissioning takes; "
                                        "applies to the next commissioning"),
    "confirmation_windows": ParameterSpec(CONFIRMATION_WINDOWS, 1, 100, "", "the diagnosed windows a fault level is "
                                          "confirmed on, for /diagnostics and /fleet_health (Health also gives "
                                          "each window's own level)"),
    "confirmation_votes": ParameterSpec(CONFIRMATION_VOTES, 1, 100, "", "of those, how many must put the fault at a "
                                        "level or above to raise it, and how many must exclude it (their 95 % "
                                        "upper bound below it) to lower it; at most confirmation_windows"),
    "tolerance_file": ParameterSpec("", description="manufacturing tolerances of the units (YAML), the prior before "
                                    "commissioning; empty: the table shipped with ehafdi_physics", read_only=True),
    "evidence": ParameterSpec(True, description="at every alarm (a fault level that rises, a verdict that becomes "
                              "unknown, a status that turns ERROR) write an MCAP file of the raw sensor blocks, "
                              "features, health, prognosis and /diagnostics around it (the sensor blocks asked of the "
                              "feature node, evidence_blocks_service)"),
    "evidence_dir": ParameterSpec("", description="folder of the evidence files; empty: evidence/<actuator> in the "
                                  "history folder", read_only=True),
    "evidence_pre_s": ParameterSpec(10.0, 0.0, 60.0, "s", "an evidence file starts this long before its alarm"),
    "evidence_post_s": ParameterSpec(2.0, 0.0, 30.0, "s", "and ends this long after it; alarms within this of each "
                                     "other go into one file"),
    "evidence_max_files": ParameterSpec(100, 1, 100_000, "", "evidence files kept for the actuator; the oldest go "
                                        "first"),
    "evidence_max_mb": ParameterSpec(500.0, 1.0, 1e6, "MB", "evidence kept for the actuator, all files together; the "
                                     "oldest go first"),
    "evidence_blocks_service": ParameterSpec("feature_node/evidence_blocks", description="the feature node's service "
                                             "that gives an evidence file its raw sensor blocks (relative names "
                                             "resolve in the monitor's namespace)", read_only=True),
}
BLOCKS_TIMEOUT_S = 5.0    # an evidence file waits this long for its sensor blocks, BLOCKS_ATTEMPTS times,
BLOCKS_ATTEMPTS = 2       # then is written without them
# the evidence parameters and the fields of core.health.evidence.EvidenceConfig they set
EVIDENCE_PARAMETERS = {"evidence": "enabled", "evidence_dir": "directory", "evidence_pre_s": "pre_s",
                       "evidence_post_s": "post_s", "evidence_max_files": "max_files", "evidence_max_mb": "max_mb"}


class MonitorNode(Node):
    """Subscribes features; publishes health and prognosis (both latched) and /diagnostics."""

    def __init__(self, **node_kwargs):
        super().__init__("monitor_node", **node_kwargs)
        values = declare_table(self, PARAMETERS, self._check_parameters)
        problem = confirmation_problem(values["confirmation_windows"], values["confirmation_votes"])
        if problem:
            self.destroy_node()
            raise ValueError(problem)
        try:
            self.model_path = resolve_model_path(values["model_file"])
            diagnoser = Diagnoser.from_file(self.model_path)
            diagnoser.use_tolerances(ToleranceTable.load(values["tolerance_file"] or None))
        except Exception:
            self.destroy_node()
            raise
        diagnoser.step_tolerance = values["step_tolerance"]
        self.actuator = actuator_name(self)
        serial = values["unit_serial"] or self.actuator or "eha"
        tracker = HealthTracker.for_actuator(self.actuator, values["history_dir"] or None,
                                             Retention(max_rows=values["history_max_rows"]),
                                             PrognosisConfig(end_of_life_pct=values["end_of_life_pct"]),
                                             forecast_period_s=values["prognosis_period_s"], unit_serial=serial,
                                             operating_gap_s=values["operating_gap_s"])
        if tracker.store_error is not None:
            self.get_logger().error(f"diagnosis history unavailable, the prognosis runs from memory: "
                                    f"{tracker.store_error}")
        self.monitor = ActuatorMonitor(diagnoser, tracker, values["stale_timeout_s"], values["eol_warn_horizon_h"],
                                       started_s=time.monotonic(),
                                       supply_pressure_timeout_s=values["supply_pressure_timeout_s"],
                                       auto_commission=values["auto_commission"],
                                       commission_windows=values["commission_windows"], unit_serial=serial,
                                       confirmation=LevelConfirmation(values["confirmation_windows"],
                                                                      values["confirmation_votes"]))
        unit_line = self.monitor.unit_line
        self.add_post_set_parameters_callback(self._apply_parameters)
        self.create_service(Trigger, "~/commission", self._on_commission)
        self.create_service(Trigger, "~/save_evidence", self._on_save_evidence)
        self.create_service(RecordMaintenance, "~/record_maintenance", self._on_record_maintenance)
        self.parameter_changes = ChangeCounter(self, PARAMETERS)

        self.health_publisher = self.create_publisher(Health, HEALTH, HEALTH_QOS)
        self.prognosis_publisher = self.create_publisher(Prognosis, PROGNOSIS, PROGNOSIS_QOS)
        self.diagnostics_publisher = self.create_publisher(DiagnosticArray, DIAGNOSTICS, DIAGNOSTICS_QOS)
        self._features_publishers = 0
        self._evidence_setup(values)
        # raw: the bytes go into the evidence as received; reading them costs what rclpy's own conversion does
        self.create_subscription(StepFeatures, FEATURES, self._on_features_bytes, FEATURES_QOS, raw=True,
                                 event_callbacks=SubscriptionEventCallbacks(matched=self._on_features_matched))
        self.create_subscription(FluidPressure, SUPPLY_PRESSURE, self._on_supply_pressure, SUPPLY_PRESSURE_QOS)
        self._last_features: StepFeatures | None = None     # of the last diagnosis, for its republication
        # wall-clock pacing: diagnostics keep coming (STALE) even if a simulated clock stops
        self.diagnostics_timer = self.create_timer(DIAGNOSTICS_PERIOD_S, self.publish_diagnostics,
                                                   clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f"model {self.model_id} from {self.model_path}; trained step "
                               f"{diagnoser.step_m:g} m; history {tracker.history_text()}, "
                               f"{tracker.resumed} diagnoses resumed; {unit_line}")

    @property
    def diagnoser(self) -> Diagnoser:
        return self.monitor.diagnoser

    @property
    def tracker(self) -> HealthTracker:
        return self.monitor.tracker

    @property
    def model_id(self) -> str:
        return self.monitor.diagnoser.model_id

    def _apply_parameters(self, parameters) -> None:
        for p in parameters:
            if p.name in ("stale_timeout_s", "eol_warn_horizon_h", "supply_pressure_timeout_s"):
                setattr(self.monitor, p.name, p.value)
            elif p.name == "step_tolerance":
                self.monitor.diagnoser.step_tolerance = p.value
            elif p.name == "prognosis_period_s":
                self.monitor.tracker.forecast_period_s = p.value
            elif p.name == "operating_gap_s":
                self.monitor.tracker.clock.max_gap_s = float(p.value)
            elif p.name == "auto_commission":
                self.monitor.auto_commission = p.value
            elif p.name == "commission_windows":
                self.monitor.commission_windows = p.value
            elif p.name == "unit_serial":
                self.get_logger().info(self.monitor.open_unit(p.value or self.actuator or "eha"))
        counts = {p.name: p.value for p in parameters if p.name in ("confirmation_windows", "confirmation_votes")}
        if counts:
            c = self.monitor.confirmation
            c.resize(counts.get("confirmation_windows", c.windows), counts.get("confirmation_votes", c.votes))
        changed = {p.name: p.value for p in parameters if p.name in EVIDENCE_PARAMETERS}
        if changed:
            self._configure_evidence(changed)

    def _check_parameters(self, checked) -> str:
        """Why a request is refused that each parameter's own range allows; '' to accept it."""
        if "confirmation_windows" not in checked and "confirmation_votes" not in checked:
            return ""
        c = self.monitor.confirmation
        return confirmation_problem(checked.get("confirmation_windows", c.windows),
                                    checked.get("confirmation_votes", c.votes))

    def _on_record_maintenance(self, request, response):
        try:
            response.message = self.monitor.record_maintenance(request.action, request.note,
                                                               request.new_unit_serial, self._now_s())
            response.success = True
            self.get_logger().info(response.message)
        except ValueError as error:     # a request that makes no action: refused, nothing recorded
            response.success, response.message = False, str(error)
            self.get_logger().warning(f"record_maintenance refused: {error}")
        except Exception as error:  # noqa: BLE001 - the caller is told; the node goes on
            response.success, response.message = False, f"{type(error).__name__}: {error}"
            self.monitor.callback_error(f"record_maintenance: {response.message}")
        return response

    def _on_commission(self, request, response):
        try:
            response.message = self.monitor.request_commissioning(self._now_s())
            response.success = True
            self.get_logger().info(response.message)
        except Exception as error:  # noqa: BLE001 - the caller is told; the node goes on
            response.success, response.message = False, f"{type(error).__name__}: {error}"
            self.monitor.callback_error(f"commission: {response.message}")
        return response

    def _now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    # ---- windows in, health and prognosis out ------------------------------------------------

    def _on_features_bytes(self, data: bytes) -> None:
        try:
            msg = deserialize_message(data, StepFeatures)
        except Exception as error:  # noqa: BLE001 - bytes that are no StepFeatures: counted, the node goes on
            self.monitor.callback_error(f"features message not read: {type(error).__name__}: {error}")
            return
        self._on_features(msg)
        if self.evidence.enabled:
            self._keep(self._evidence_topics[FEATURES], self._now_ns(), data)

    def _on_features(self, msg: StepFeatures) -> None:
        try:
            assessment = self.monitor.receive(window_input(msg), self._now_s(), time.monotonic(), track=False)
            if assessment is not None:
                self._last_features = msg
                health = self._publish_health(assessment, msg)
                self._evidence_health(health, assessment)
                # the trend after the alarm: the health does not wait for the prognosis
                tracked = self.monitor.track(assessment)
                if tracked.forecast:
                    self._publish_prognosis(tracked)
        except Exception as error:  # never let one bad message stop the monitor; its status says so
            self.monitor.callback_error(f"window {msg.window_index}: {type(error).__name__}: {error}")
            self.get_logger().error(f"features message {msg.window_index} not diagnosed: "
                                    f"{type(error).__name__}: {error}", throttle_duration_sec=5.0)

    def _on_features_matched(self, status) -> None:
        # Windows come once DDS has matched a feature node's writer (and its kept windows with it):
        # the moment the monitor is really ready, which the start-up line alone is not.
        if status.current_count > self._features_publishers:
            self.get_logger().info(f"features: {status.current_count} publisher(s) matched")
        self._features_publishers = status.current_count

    def _on_supply_pressure(self, msg: FluidPressure) -> None:
        refused = self.monitor.pressure_reading(float(msg.fluid_pressure), time.monotonic())
        if refused:
            self.get_logger().warning(refused, throttle_duration_sec=5.0)
        if self.evidence.enabled:
            self._keep(self._evidence_topics[SUPPLY_PRESSURE], self._now_ns(), serialize_message(msg))

    def _publish_health(self, assessment, msg: StepFeatures) -> Health:
        health = health_message(assessment, self.model_id, msg)
        health.header.stamp = self.get_clock().now().to_msg()
        self.health_publisher.publish(health)
        return health

    def _publish_prognosis(self, assessment) -> None:
        prognosis = prognosis_message(assessment.prognosis, self.tracker, self.model_id, self.monitor.advice())
        prognosis.header.stamp = self.get_clock().now().to_msg()
        self.prognosis_publisher.publish(prognosis)
        if self.evidence.enabled:
            self._keep(self._evidence_topics[PROGNOSIS], _stamp_ns(prognosis.header.stamp), serialize_message(prognosis))

    # ---- evidence of the alarms (core.health.evidence) -----------------------------------------

    def _evidence_setup(self, values: dict) -> None:
        self.evidence = EvidenceConfig(values["evidence"], values["evidence_dir"] or self._default_evidence_dir(values),
                                       values["evidence_pre_s"], values["evidence_post_s"],
                                       values["evidence_max_files"], values["evidence_max_mb"])
        types = {**{name: SampleBlock for name in SENSOR_TOPICS}, FEATURES: StepFeatures, HEALTH: Health,
                 PROGNOSIS: Prognosis, SUPPLY_PRESSURE: FluidPressure, DIAGNOSTICS: DiagnosticArray}
        self._evidence_topics = {name: self.resolve_topic_name(name) for name in types}
        self._evidence_types = {self._evidence_topics[name]: _type_name(kind) for name, kind in types.items()}
        latched = {self._evidence_topics[name] for name in (HEALTH, PROGNOSIS, SUPPLY_PRESSURE)}
        self._ring = EvidenceRing(self.evidence.keep_s, latched)
        self._recorder = EvidenceRecorder(self.evidence.pre_s, self.evidence.post_s)
        self._watch = AlarmWatch()
        self._writer: EvidenceWriter | None = None
        self._evidence_problem = ""
        try:
            self._blocks_service = self.resolve_service_name(values["evidence_blocks_service"])
        except Exception as error:  # noqa: BLE001 - rclpy's name exceptions share no base but Exception
            self.destroy_node()
            raise ValueError(f"evidence_blocks_service {values['evidence_blocks_service']!r} is no service name: "
                             f"{error}") from None
        self._blocks_client = self.create_client(EvidenceBlocks, self._blocks_service)
        self._spent_timers: list = []
        self._sensor_topics = tuple(self._evidence_topics[name] for name in SENSOR_TOPICS)
        self._evidence_on(self.evidence.enabled)

    def _default_evidence_dir(self, values: dict) -> str:
        history = Path(values["history_dir"]) if values["history_dir"] else default_history_dir()
        return str(history / "evidence" / store_name(self.actuator or "eha").removesuffix(".sqlite"))

    def _evidence_on(self, enabled: bool) -> None:
        """Subscribe to the sensor blocks and start the writer, or stop both and forget what was kept."""
        if enabled and self._writer is None:
            try:
                schemas = {name: full_definition(name, installed_msg_text) for name in set(self._evidence_types.values())}
                self._writer = EvidenceWriter(schemas, self._evidence_types)
                self._evidence_problem = ""
            except Exception as error:  # noqa: BLE001 - no evidence then, said on /diagnostics
                self._evidence_problem = f"evidence off: message definitions not found ({type(error).__name__}: " \
                                         f"{error})"
                self.get_logger().error(self._evidence_problem)
                return
            self._writer.check_folder(self.evidence.directory)
        if not enabled:
            self._ring.clear()
            self._recorder.flush()

    def _configure_evidence(self, changed: dict) -> None:
        self.evidence = dataclasses.replace(self.evidence, **{EVIDENCE_PARAMETERS[k]: v for k, v in changed.items()})
        self._ring.set_keep(self.evidence.keep_s)
        self._recorder.configure(self.evidence.pre_s, self.evidence.post_s)
        self._evidence_on(self.evidence.enabled)

    def _keep(self, topic: str, t_ns: int, data: bytes) -> None:
        self._ring.add(topic, t_ns, data)
        span = self._recorder.due(t_ns)
        if span is not None:
            self._submit(span)

    def _evidence_health(self, health: Health, assessment) -> None:
        """After the health is out: keep it, and begin (or extend) a file if it is an alarm."""
        if not self.evidence.enabled:
            return
        t_ns = _stamp_ns(health.header.stamp)
        self._keep(self._evidence_topics[HEALTH], t_ns, serialize_message(health))
        for reason in self._watch.diagnosis(assessment.diagnosis, assessment.confirmed):
            self._alarm(t_ns, reason)

    def _alarm(self, t_ns: int, reason: str) -> None:
        done = self._recorder.alarm(t_ns, reason, time.time())
        self._ring.hold_from_ns = self._recorder.hold_from_ns
        if done is not None:
            self._submit(done)

    def _submit(self, span, stopping: bool = False, executor=None) -> str:
        """Hand a file to the writer's thread; its path, or '' when the writer is too far behind."""
        self._ring.hold_from_ns = self._recorder.hold_from_ns
        if self._writer is None:
            return ""
        messages, before = self._ring.snapshot()
        first = span.alarms[0]
        wall_s = first.wall_s if first.wall_s == first.wall_s else time.time()
        path = os.path.join(self.evidence.directory, file_name(self.actuator or "eha", wall_s, first.reason))
        unit = self.monitor.unit
        metadata = evidence_metadata(actuator=self.actuator, unit_serial=unit.serial, model_id=self.model_id,
                                     baseline=unit.baseline.to_dict() if unit.commissioned else None, span=span,
                                     config=self.evidence, node=self.get_fully_qualified_name(),
                                     baseline_time_ns=int(unit.baseline_time_s * 1e9)
                                     if unit.commissioned and unit.baseline_time_s == unit.baseline_time_s else None)
        job = EvidenceJob(path, span, messages, before, metadata, self.evidence, file_prefix(self.actuator or "eha"),
                          self._ring.latched)
        if not self.context.ok():       # a signal shut the context down: no service can be asked
            return path if self._with_blocks(job, None, "the monitor was stopping and could not ask the "
                                                        "feature node") else ""
        try:
            ready = self._blocks_client.service_is_ready()
        except Exception:  # noqa: BLE001 - RCLError: the context a signal shut down during the call
            ready = False
        if not ready:
            return path if self._with_blocks(job, None, f"no feature node answers on "
                                                        f"{self._blocks_service}") else ""
        if stopping:
            return path if self._with_blocks(job, *self._blocks_before_stopping(job, executor)) else ""
        self._ask_blocks(job)
        return path

    def _blocks_before_stopping(self, job: EvidenceJob, executor) -> tuple:
        """(reply, problem) for the file of a node that is stopping: the node set's executor spun
        for the answer while every node still runs (finish_evidence); none once nodes are being
        destroyed, or after a signal has shut the context down."""
        if executor is None or not self.context.ok():
            return None, "the monitor was stopping and could not ask the feature node"
        future = self._blocks_client.call_async(EvidenceBlocks.Request(from_ns=job.span.start_ns,
                                                                      to_ns=job.span.end_ns))
        try:
            executor.spin_until_future_complete(future, timeout_sec=BLOCKS_TIMEOUT_S)
        except Exception as error:  # noqa: BLE001 - an executor shut down: the file goes without its blocks
            return None, f"the monitor was stopping ({type(error).__name__}: {error})"
        if future.result() is None:
            self._blocks_client.remove_pending_request(future)
            return None, f"{self._blocks_service} did not answer as the monitor stopped"
        return future.result(), ""

    def _ask_blocks(self, job: EvidenceJob, attempt: int = 1) -> None:
        """Ask the feature node for the span's sensor blocks; the file goes to the writer with
        them, or after BLOCKS_TIMEOUT_S once more (a request can go before DDS has matched its
        reply path), and then without them and the reason."""
        future = self._blocks_client.call_async(EvidenceBlocks.Request(from_ns=job.span.start_ns,
                                                                      to_ns=job.span.end_ns))
        done = []

        def finish(reply, problem: str) -> None:
            if not done:
                done.append(True)
                timer.cancel()
                self._spent_timers.append(timer)     # destroyed on the next diagnostics period, not in its callback
                if reply is None and attempt < BLOCKS_ATTEMPTS:
                    self._ask_blocks(job, attempt + 1)
                else:
                    self._with_blocks(job, reply, problem)

        def late() -> None:
            self._blocks_client.remove_pending_request(future)
            finish(None, f"{self._blocks_service} did not answer within {BLOCKS_TIMEOUT_S:g} s, {attempt} times")

        timer = self.create_timer(BLOCKS_TIMEOUT_S, late)
        future.add_done_callback(lambda f: finish(f.result(), "" if f.result() is not None else
                                                  f"{self._blocks_service} failed"))

    def _with_blocks(self, job: EvidenceJob, reply, problem: str) -> bool:
        """The job with the reply's blocks (or the reason it has none) to the writer, whose
        thread unpacks them: a file's blocks are megabytes, and the health is not to wait."""
        packed = None
        if reply is not None:
            packed = PackedBlocks(reply.streams, reply.stamps_ns, reply.sizes, reply.data, reply.message)
            try:
                check_packed(*packed[:4], self._sensor_topics)
                problem = reply.message
            except ValueError as error:
                packed, problem = None, f"the feature node's blocks not read: {error}"
        metadata = {**job.metadata, "sensor_blocks": problem or "complete"}
        if problem:
            self.get_logger().warning(f"evidence {os.path.basename(job.path)}: sensor blocks: {problem}")
        return self._writer.submit(job._replace(packed=packed, block_topics=self._sensor_topics, metadata=metadata))

    def _on_save_evidence(self, request, response):
        if not self.evidence.enabled or self._writer is None:
            response.success = False
            response.message = self._evidence_problem or "evidence is off (parameter evidence)"
            return response
        path = self._submit(self._recorder.now(self._now_ns(), "on demand", time.time()))
        response.success = bool(path)
        response.message = path or "not written: the evidence writer is behind"
        if path:
            self.get_logger().info(f"evidence of the last {self.evidence.pre_s:g} s on demand: {path}")
        return response

    def _evidence_period(self, statuses: list) -> None:
        """Once a diagnostics period: the statuses kept (and an ERROR one is an alarm), a file
        whose span has passed written, what the writer did logged."""
        now_ns = self._now_ns()
        while self._spent_timers:
            self.destroy_timer(self._spent_timers.pop())
        for status in statuses:
            reason = self._watch.status(status.name, status.level[0], status.message)
            if reason:
                self._alarm(now_ns, reason)
        array = DiagnosticArray(status=statuses)
        array.header.stamp = self.get_clock().now().to_msg()
        self._keep(self._evidence_topics[DIAGNOSTICS], now_ns, serialize_message(array))
        for result in self._writer.results() if self._writer is not None else ():
            if result.error:
                self.get_logger().warning(f"evidence: {result.error}")
            else:
                self.get_logger().info(f"evidence written: {result.path} ({result.messages} messages, "
                                       f"{result.size_bytes / 1e6:.2f} MB, {result.cpu_s * 1e3:.0f} ms)")

    def evidence_values(self) -> tuple[dict, str]:
        """The evidence's key-values on /diagnostics and its problem ('' when none)."""
        values = {"evidence": "on" if self.evidence.enabled else "off", "evidence_dir": self.evidence.directory}
        if self._writer is None:
            return values, self._evidence_problem if self.evidence.enabled else ""
        state = self._writer.snapshot()
        values.update(state.values())
        values["evidence_alarms"] = self._recorder.alarms
        problem = state.problem or self._evidence_problem
        return values, f"evidence not written: {problem}" if problem and self.evidence.enabled else ""

    # ---- diagnostics -------------------------------------------------------------------------

    def on_diagnostics_period(self) -> list:
        """Once a diagnostics period: a health gone stale is published again, as STALE; the two
        statuses to publish (ehafdi_common.diagnostics.share_diagnostics)."""
        try:
            stale = self.monitor.health_to_republish(time.monotonic())
            if stale is not None and self._last_features is not None:
                health = health_message(stale, self.model_id, self._last_features)
                health.header.stamp = self.get_clock().now().to_msg()
                self.health_publisher.publish(health)
            statuses = [self.status(), self.prognosis_status()]
            if self.evidence.enabled:
                self._evidence_period(statuses)
            return statuses
        except Exception as error:  # noqa: BLE001 - counted and shown; the timer keeps running
            self.monitor.callback_error(f"diagnostics: {type(error).__name__}: {error}")
            return []

    def status(self):
        """The actuator's health status now: OK / WARN / ERROR from the last current diagnosis, or STALE."""
        clock_running = self.get_clock().now().nanoseconds > 0
        evidence, problem = self.evidence_values()
        report = self.monitor.health_report(time.monotonic(), clock_running, own_problem=problem)
        report.values["refused_parameter_changes"] = self.parameter_changes.refused
        report.values.update(evidence)
        return diagnostic_status(report, status_name(self.actuator, "EHA health"), self.actuator)

    def prognosis_status(self):
        """The actuator's prognosis status: WARN when an end of life comes within the horizon."""
        return diagnostic_status(self.monitor.prognosis_report(), status_name(self.actuator, "EHA prognosis"),
                                 self.actuator)

    def publish_diagnostics(self) -> None:
        # both statuses in one message, as diagnostic_updater publishes a node's statuses
        if not publish_statuses(self, self.diagnostics_publisher, self.on_diagnostics_period()):
            self.monitor.callback_error("diagnostics not published")

    def finish_evidence(self, executor) -> None:
        """Before a node set stops, on its executor while every node still runs: the file being
        collected is written now, with its sensor blocks (ehafdi-stack calls it)."""
        if self._writer is not None:
            span = self._recorder.flush()
            if span is not None:
                self._submit(span, stopping=True, executor=executor)

    def destroy_node(self):
        monitor = getattr(self, "monitor", None)   # absent when the model was refused at start
        writer = getattr(self, "_writer", None)
        if writer is not None:
            span = self._recorder.flush()            # a file being collected: as far as it goes
            if span is not None:
                self._submit(span, stopping=True)
            writer.close(timeout_s=5.0)
            self._writer = None
        if monitor is not None:
            monitor.tracker.close()
        return super().destroy_node()

    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds


def _stamp_ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def _type_name(kind) -> str:
    """pkg/msg/Name of a message class."""
    return f"{kind.__module__.split('.')[0]}/msg/{kind.__name__}"


def installed_msg_text(package: str, name: str) -> str:
    """The text of a .msg file from its package's installed share folder."""
    from ament_index_python.packages import get_package_share_directory
    return (Path(get_package_share_directory(package)) / "msg" / f"{name}.msg").read_text()


def main(args=None) -> int:
    return spin(MonitorNode, args)


if __name__ == "__main__":
    sys.exit(main())
