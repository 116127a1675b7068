"""A feature node fed by a test node publishing the three sensor topics, on one executor."""

from helpers.ros import spin_until


class FeatureHarness:
    """A feature node in namespace eha, fed by a test node publishing the three sensor topics."""

    def __init__(self, context, **parameters):
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.parameter import Parameter

        from ehafdi_common.contract import FEATURES_QOS, SENSOR_QOS, SENSOR_TOPICS
        from ehafdi_monitor.nodes.feature_node import FeatureNode
        from ehafdi_msgs.msg import SampleBlock, StepFeatures

        self.node = FeatureNode(context=context, namespace="eha",
                                parameter_overrides=[Parameter(k, value=v) for k, v in parameters.items()])
        self.tester = Node("feature_tester", namespace="eha", context=context)
        self.executor = SingleThreadedExecutor(context=context)
        for node in (self.node, self.tester):
            self.executor.add_node(node)
        self.publishers = {t: self.tester.create_publisher(SampleBlock, t, SENSOR_QOS) for t in SENSOR_TOPICS}
        self.features, self.diagnostics = [], []
        self.tester.create_subscription(StepFeatures, "features", self.features.append, FEATURES_QOS)
        self.tester.create_subscription(DiagnosticArray, "/diagnostics",
                                        lambda m: self.diagnostics.extend(m.status), 10)
        assert spin_until(self.executor, lambda: all(p.get_subscription_count() > 0
                                                     for p in self.publishers.values())
                          and self.node.features_publisher.get_subscription_count() > 0)

    def send(self, messages, spin_every=30):
        """Publish (topic, SampleBlock) pairs in order, letting the node keep up."""
        for k, (topic, msg) in enumerate(messages):
            self.publishers[topic].publish(msg)
            if k % spin_every == spin_every - 1:
                for _ in range(spin_every):
                    self.executor.spin_once(timeout_sec=0)

    def wait_for_features(self, n):
        assert spin_until(self.executor, lambda: len(self.features) >= n), \
            f"{len(self.features)} features messages, expected {n}"
        spin_until(self.executor, lambda: False, timeout_s=0.1)   # and no more than that
        return self.features

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        self.tester.destroy_node()
