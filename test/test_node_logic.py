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
    for late in (0, 0, 0, 2_400_000, 2_600_000, 0):
        clock.ns = t0 + len(sink.msgs) * period + late
        node._tick()
    assert node.deadline_misses == 1
    assert len(sink.msgs) == 6                     # no tick lost: one state each
    assert node.plant.k == 5                       # the first tick publishes the start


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
