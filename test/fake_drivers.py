"""Broken base drivers for the check-driver tests: plant_node with one contract fault.

Faults that plant_node's own parameters cannot make (wheel order, inverted wheels,
no dead-man and wrong frames can: see test_check_driver.py) are made here by
overriding how it publishes:

    python test/fake_drivers.py FAULT --ros-args --params-file FILE

FAULT: ``stale_stamps`` (every stamp is the first one), ``vy_sign`` (the published
lateral speed has the wrong sign).
"""

import sys

import rclpy

from twomr_control.ros.node_process import spin
from twomr_sim.ros.plant_node import PlantNode


class FaultyPlant(PlantNode):
    def __init__(self, fault, argv):
        super().__init__(argv)
        self.fault = fault
        self.first_stamp = None

    def _publish(self, stamp_ns=None):
        if self.fault == "stale_stamps" and stamp_ns is not None:
            if self.first_stamp is None:
                self.first_stamp = stamp_ns
            stamp_ns = self.first_stamp
        if self.fault == "vy_sign":
            pose, twist = self.plant.measure()
            measure = self.plant.measure
            self.plant.measure = lambda: (pose, (twist[0], -twist[1], twist[2]))
            try:
                return super()._publish(stamp_ns)
            finally:
                self.plant.measure = measure
        return super()._publish(stamp_ns)


def main():
    fault, argv = sys.argv[1], [sys.argv[0]] + sys.argv[2:]
    if fault not in ("stale_stamps", "vy_sign"):
        raise SystemExit(f"unknown fault {fault!r}")
    rclpy.init(args=argv)
    spin(FaultyPlant(fault, argv))


if __name__ == "__main__":
    main()
