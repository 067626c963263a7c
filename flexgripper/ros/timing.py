"""What the sim node's tick costs on the rclpy side (``benchmarks/sim_tick.py --ros``):
filling the rclpy messages and publishing them on real publishers, no subscriber."""

from __future__ import annotations

__all__ = ["publish_costs"]


def publish_costs(device, median_us, n: int) -> list:
    """[(part, median us)]: ``device(msgs, **kw)`` builds the device logic, ``median_us``
    times a callable ``n`` times."""
    import rclpy

    from .common import qos_for, ros_msgs, topic_class
    from .sample_bytes import SampleBytes

    rclpy.init()
    node = rclpy.create_node("sim_tick_benchmark", namespace="benchmark")
    try:
        dev = device(ros_msgs(), reuse_messages=True)
        # every topic a tick publishes (the sensors' too), and the markers
        pubs = {t: node.create_publisher(topic_class(t), t, qos_for(t))
                for t in [t for t, _ in dev.on_timer(0)] + ["markers"]}
        js, pc = dev.state_messages(0)
        data = dev.markers(0)[0][1]
        k = [0]

        def tick():
            k[0] += 1
            for topic, msg in dev.on_timer(k[0] * 1_000_000):
                pubs[topic].publish(msg)

        measured = dev.measured.messages(0.0, dev.values, 0, 0)
        as_bytes = SampleBytes(dev).tick

        def tick_bytes():
            k[0] += 1
            for topic, data in as_bytes(k[0] * 1_000_000):
                pubs[topic].publish(data)

        return [("tick with rclpy messages, published", median_us(tick, n)),
                ("tick as CDR bytes, published", median_us(tick_bytes, n)),
                ("  joint_states + point_c (rclpy)",
                 median_us(lambda: dev.state_messages(0), n)),
                ("  the sensors' messages (rclpy)",
                 median_us(lambda: dev.measured.messages(0.0, dev.values, 0, 0), n)),
                ("  publish the sensors' messages", median_us(
                    lambda: [pubs[t].publish(m) for t, m in measured], n)),
                ("  publish joint_states", median_us(lambda: pubs["joint_states"].publish(js), n)),
                ("  publish point_c", median_us(lambda: pubs["point_c"].publish(pc), n)),
                ("markers rendered + published raw",
                 median_us(lambda: pubs["markers"].publish(dev.markers(0)[0][1]), n // 5)),
                ("  publish markers' bytes",
                 median_us(lambda: pubs["markers"].publish(data), n // 5))]
    finally:
        node.destroy_node()
        rclpy.shutdown()
