"""Node logic that depends on time, with a controlled clock (in-process, no spinning).

The nodes' callbacks are called directly with the node's clock replaced, so the
timing rules are tested exactly, whatever the load of the machine.
"""

import pytest

from ros_helpers import next_domain

pytestmark = pytest.mark.dds
rclpy = pytest.importorskip("rclpy")


class FakeClock:
    def __init__(self):
        self.ns = 1_000_000_000_000

    def now(self):
        return self

    @property
    def nanoseconds(self):
        return self.ns


class Sink:
    def __init__(self):
        self.msgs = []

    def publish(self, msg):
        self.msgs.append(msg.header.stamp.sec * 10 ** 9 + msg.header.stamp.nanosec)


@pytest.fixture()
def plant():
    from twomr_sim.ros.plant_node import PlantNode
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=next_domain())
    node = PlantNode(argv=[], context=ctx)
    clock, sink = FakeClock(), Sink()
    node.get_clock = lambda: clock
    node.odom_pub = sink
    yield node, clock, sink
    node.destroy_node()
    ctx.try_shutdown()


def test_a_tick_more_than_half_a_period_late_is_a_reported_deadline_miss(plant):
    node, clock, sink = plant
    period = 5_000_000
    t0 = clock.ns
    # ticks at 0, 5, 10 ms on time; 17.4 ms is 2.4 ms late (< 2.5: not a miss);
    # 22.6 ms is 2.6 ms late after the 20-ms slot: a miss; then on time again
    ticks = [t0 + i * period + late
             for i, late in enumerate((0, 0, 0, 2_400_000, 2_600_000, 0))]
    for t in ticks:
        clock.ns = t
        node._tick()
    assert node.deadline_misses == 1
    # the physics follows the wall clock: 25 ms have passed, so 5 periods were
    # integrated; the tick 2.6 ms late (22.6 ms) integrated two of them, so the
    # one at 25 ms found nothing new to publish
    assert node.plant.k == 5
    assert len(sink.msgs) == 5
    assert sink.msgs == [sink.msgs[0] + k * period for k in (0, 1, 2, 3, 5)]


def test_real_time_physics_follows_the_clock_it_stamps(plant):
    """However late the ticks, every stamp = start + simulated time, 0 to 1 period old."""
    import random
    node, clock, sink = plant
    period = 5_000_000
    rng = random.Random(7)
    start = clock.ns
    node._tick()
    published_at = [clock.ns]
    for _ in range(400):           # late by up to 12 periods, often a little early
        clock.ns += period + rng.choice((-400_000, 0, 300_000, 2_600_000, 9_000_000,
                                         60_000_000))
        n = len(sink.msgs)
        node._tick()
        if len(sink.msgs) > n:
            published_at.append(clock.ns)
    stamps = sink.msgs
    assert node.realtime_resets == 0
    assert all(b > a for a, b in zip(stamps, stamps[1:]))
    assert stamps[-1] - stamps[0] == node.plant.t_ns          # physics = stamped time
    age = [w - s for w, s in zip(published_at, stamps)]
    assert min(age) >= 0 and max(age) < period                # never ahead of the clock
    assert abs((clock.ns - start) - node.plant.t_ns) <= period
    assert node.caught_up > 0 and node.deadline_misses > 0


def test_a_stall_beyond_the_catch_up_cap_is_said_and_restarts_the_schedule(plant):
    node, clock, sink = plant
    period = 5_000_000
    node._tick()
    clock.ns += 3_000_000_000                      # 3 s frozen: more than the 0.5-s cap
    node._tick()
    assert node.realtime_resets == 1
    assert node.plant.k == 100                     # 0.5 s integrated, not 3 s
    clock.ns += period                             # then real time again, one step
    node._tick()
    assert node.plant.k == 101 and node.realtime_resets == 1
    assert sink.msgs[-1] - sink.msgs[-2] == period


def test_a_hiccup_is_one_miss_and_the_schedule_follows_the_timers_grid(plant):
    # rcl's timer keeps its grid and skips the periods it missed: after a tick
    # 13 ms late (the 10-ms slot served at 23 ms), it fires at 25, 30, 35 ms, on
    # time.  Counting from the late tick instead would call each of them 3 ms late:
    # a miss on every later tick of the run (60 s at 200 Hz once gave 11,985)
    node, clock, sink = plant
    t0 = clock.ns
    for t_ms in (0, 5, 23, 25, 30, 35):
        clock.ns = t0 + t_ms * 1_000_000
        node._tick()
    assert node.deadline_misses == 1
    assert node.next_tick_ns == t0 + 40_000_000


def test_after_a_long_stall_the_schedule_restarts_instead_of_catching_up(plant):
    node, clock, sink = plant
    period = 5_000_000
    node._tick()
    clock.ns += 20 * period                        # the machine froze for 100 ms
    node._tick()
    assert node.deadline_misses == 1
    clock.ns += period                             # then on the new schedule
    node._tick()
    assert node.deadline_misses == 1 and node.next_tick_ns == clock.ns + period


@pytest.fixture()
def lockstep_plant():
    from twomr_sim.ros.plant_node import PlantNode
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=next_domain())
    from rclpy.parameter import Parameter
    node = PlantNode(argv=[], context=ctx,
                     parameter_overrides=[Parameter("lockstep", value=True)])
    sink, applied = Sink(), []
    node.odom_pub = sink
    node.applied_pub.get_subscription_count = lambda: 1
    node.applied_pub.publish = lambda m: applied.append(
        (m.header.stamp.sec * 10 ** 9 + m.header.stamp.nanosec,
         (m.vector.x, m.vector.y, m.vector.z)))
    yield node, sink, applied
    node.destroy_node()
    ctx.try_shutdown()


def _answer(stamp_ns, u):
    from geometry_msgs.msg import Vector3Stamped
    m = Vector3Stamped()
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(stamp_ns, 10 ** 9)
    m.vector.x, m.vector.y, m.vector.z = u
    return m


def test_lockstep_steps_only_on_the_answer_stamped_with_the_awaited_step(lockstep_plant):
    """Resends, duplicates, stale and early answers never step the plant (stamped answers)."""
    node, sink, applied = lockstep_plant
    period = node.plant.period_ns
    node.started = True
    node._publish()                                   # odometry t = 0 waits for its answer
    node._on_stamped_voltages(_answer(0, (1.0, 1.0, 1.0)))           # steps to t = 5 ms
    assert node.plant.k == 1
    for _ in range(5):                                # the plant resends t = 5 ms ...
        node._publish()
    for _ in range(3):                                # ... late answers to t = 0 come in
        node._on_stamped_voltages(_answer(0, (1.0, 1.0, 1.0)))
    node._on_stamped_voltages(_answer(3 * period, (9.0, 9.0, 9.0)))  # from a broken peer
    assert node.plant.k == 1                          # nothing of that stepped
    node._on_stamped_voltages(_answer(period, (2.0, 2.0, 2.0)))      # the awaited one
    node._on_stamped_voltages(_answer(period, (2.0, 2.0, 2.0)))      # its duplicate
    assert node.plant.k == 2
    assert applied == [(0, (1.0, 1.0, 1.0)), (period, (2.0, 2.0, 2.0))]
    assert node.dropped_answers == {"stale": 4, "early": 1, "unsolicited": 0}
    assert node.resends == 0                          # (the watchdog counts its own)
    assert sorted(set(sink.msgs)) == [0, period, 2 * period]


def test_throttled_log_takes_every_severity_from_one_call_site():
    """rclpy refuses one source line logging at two severities; the log must not care."""
    import rclpy.logging
    from twomr_control.ros.node_common import ThrottledLog
    log = ThrottledLog(rclpy.logging.get_logger("twomr_test_throttle"), period=0.0)
    for kind, level in (("a", "info"), ("b", "warning"), ("a", "info"), ("c", "error")):
        log(kind, "a line", level)
    assert log.counts == {"a": 2, "b": 1, "c": 1}


def test_odometry_covariances_are_the_parameters_plus_the_noise_model():
    from twomr_control.ros.base_messages import covariance_diagonal
    c = covariance_diagonal((1e-3, 1e-3, 1e6, 1e6, 1e6, 1e-2), (0.1, 0.2, 0.3))
    assert [c[7 * i] for i in range(6)] == pytest.approx(
        [1e-3 + 0.01, 1e-3 + 0.04, 1e6, 1e6, 1e6, 1e-2 + 0.09])
    assert sum(c) == pytest.approx(sum(c[7 * i] for i in range(6)))    # diagonal
