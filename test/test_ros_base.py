"""A base as ROS users have one: reference limits, wheel odometry, URDF, /tf, joint_states.

Tiers: the pure math first (limits, wheel odometry, the URDF read back by a
URDF library), then the closed loop offline, then over DDS (the plant's
topics, a ros2_control-shaped stand-in base, bad joint_states).
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from twomr_control.parameters.config import load_scenario
from twomr_control.robot.description import urdf
from twomr_control.robot.kinematics import layout_jacobian
from twomr_control.parameters.table import defaults
from twomr_control.laws.reference_limits import ReferenceLimiter
from twomr_control.robot.wheel_odometry import (WheelOdometry, arc_step,
                                                twist_from_joint_speeds, wheel_joint_speeds)

from ros_helpers import next_domain, ros_node, start_node, write_params

DT = 0.005
V_MAX = (0.3, 0.3, 1.0)
A_MAX = (0.5, 0.5, 2.0)
D_MAX = (1.0, 1.0, 4.0)
J_MAX = (5.0, 5.0, 20.0)
#: Wheel 1 at the front-left: 60, 180, 300 deg [rad].
KIWI_ANGLES = (math.pi / 3.0, math.pi, 5.0 * math.pi / 3.0)


def _step_train(n_steps: int, seed: int = 1, every: int = 20):
    """Random steps, held ``every`` periods (10 Hz at 200 Hz), beyond the velocity bound."""
    rng = np.random.default_rng(seed)
    out, req = [], None
    for k in range(n_steps):
        if k % every == 0:
            req = tuple(rng.uniform(-0.5, 0.5, 3) * np.array([1.0, 1.0, 3.0]))
        out.append(req)
    return out


def _bounds_used(z, dt=DT):
    """Largest |v| / v_max, |a| / a_max (speeding up), / d_max (slowing down), |j| / j_max."""
    z = np.vstack([np.zeros(3), np.asarray(z)])
    a = np.diff(z, axis=0) / dt
    j = np.diff(np.vstack([np.zeros(3), a]), axis=0) / dt
    prev = z[:-1]
    up = (prev == 0.0) | (np.sign(prev) == np.sign(a))
    return (np.abs(z).max(0) / V_MAX, (np.abs(a) * up).max(0) / A_MAX,
            (np.abs(a) * ~up).max(0) / D_MAX, np.abs(j).max(0) / J_MAX)


# ------------------------------------------------------------ reference limits

def test_a_10_hz_step_train_is_limited_within_every_bound():
    lim = ReferenceLimiter(V_MAX, A_MAX, D_MAX, J_MAX)
    z = [lim.step(r, DT) for r in _step_train(4000)]
    for name, used in zip(("velocity", "acceleration", "deceleration", "jerk"),
                          _bounds_used(z)):
        assert np.all(used <= 1.0 + 1e-9), (name, used)
        assert np.all(used > 0.5), (name, used)     # the train does use the bounds
    # and it follows: within 0.3 s of a step the reference is near its target
    target = np.array([lim.step(r, DT) for r in [(0.2, 0.0, 0.0)] * 200])
    assert abs(target[-1, 0] - 0.2) < 1e-3


def test_acceleration_limits_scale_the_whole_twist_so_the_direction_is_kept():
    lim = ReferenceLimiter((0.0,) * 3, A_MAX, D_MAX, (0.0,) * 3)
    req = (0.4, 0.1, 1.0)
    for _ in range(30):
        z = lim.step(req, DT)
        assert np.allclose(np.asarray(z) / np.linalg.norm(z),
                           np.asarray(req) / np.linalg.norm(req), atol=1e-12)


def test_velocity_limit_scales_the_request_as_a_whole():
    lim = ReferenceLimiter(V_MAX, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3)
    assert lim.step((0.6, 0.15, 0.5), DT) == pytest.approx((0.3, 0.075, 0.25))


def test_no_bounds_pass_the_request_and_next_changes_nothing():
    assert ReferenceLimiter((0.0,) * 3, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3).step(
        (1.0, 2.0, 3.0), DT) == (1.0, 2.0, 3.0)
    lim = ReferenceLimiter(V_MAX, A_MAX, D_MAX, J_MAX)
    lim.step((0.2, 0.0, 0.0), DT)
    before = (lim.z, lim.a)
    lim.next((0.0, 0.3, 0.0), DT)
    assert (lim.z, lim.a) == before
    lim.reset()
    assert lim.z == (0.0, 0.0, 0.0) and lim.a == (0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="max_jerk"):
        ReferenceLimiter(V_MAX, A_MAX, D_MAX, (1.0, -1.0, 0.0))


# ------------------------------------------------------------ wheel odometry

@pytest.mark.parametrize("layout", [{}, {"wheel_angles": KIWI_ANGLES,
                                         "wheel_signs": (1.0, -1.0, 1.0),
                                         "wheel_distances": (0.15, 0.17, 0.19)}])
def test_joint_speeds_and_twist_are_each_others_inverse(layout):
    v = dict(defaults("plant_node"), **layout)
    J = layout_jacobian(v)
    nu = (0.3, -0.2, 0.7)
    omega = wheel_joint_speeds(nu, J, 0.05)
    assert np.allclose(np.asarray(J) @ nu / 0.05, omega, atol=1e-15)
    assert twist_from_joint_speeds(omega, J, 0.05) == pytest.approx(nu, abs=1e-12)


def test_the_arc_step_is_the_exact_motion_under_a_constant_twist():
    nu, pose = (0.3, 0.1, 0.8), (1.0, -2.0, 0.4)
    fine = np.array(pose)
    n = 100_000
    for _ in range(n):             # the same motion in very small straight steps
        c, s = math.cos(fine[2]), math.sin(fine[2])
        fine += np.array([c * nu[0] - s * nu[1], s * nu[0] + c * nu[1], nu[2]]) * (0.5 / n)
    assert arc_step(pose, nu, 0.5) == pytest.approx(tuple(fine), abs=1e-5)
    # no rotation: a straight line, and the small-angle branch agrees with the arc
    assert arc_step((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), 0.1) == pytest.approx((0.1, 0.0, 0.0))
    a = arc_step(pose, (0.3, 0.1, 1e-10), 0.5)
    b = arc_step(pose, (0.3, 0.1, 1e-6), 0.5)
    assert a == pytest.approx(b, abs=1e-6)


def test_wheel_odometry_closes_a_circle():
    J = layout_jacobian(defaults("plant_node"))
    odo = WheelOdometry(J, 0.05)
    nu = (0.2, 0.0, 0.5)                       # radius 0.4 m, one turn in 4 pi s
    omega = wheel_joint_speeds(nu, J, 0.05)
    steps = int(round(4 * math.pi / DT))
    for k in range(steps + 1):
        odo.update(int(round(k * DT * 1e9)), omega)
    assert odo.pose[0] == pytest.approx(0.0, abs=1e-3)
    assert odo.pose[1] == pytest.approx(0.0, abs=1e-3)


# ------------------------------------------------------------ the URDF

def test_the_urdf_has_the_layouts_joints_and_drive_directions(tmp_path):
    yourdfpy = pytest.importorskip("yourdfpy")
    v = dict(defaults("plant_node"), wheel_angles=KIWI_ANGLES,
             wheel_signs=(1.0, -1.0, 1.0), wheel_distances=(0.15, 0.0, 0.19))
    path = tmp_path / "base.urdf"
    path.write_text(urdf(v))
    robot = yourdfpy.URDF.load(str(path), build_scene_graph=False, load_meshes=False)
    J = layout_jacobian(v)
    wheels = [j for j in robot.robot.joints if j.type != "fixed"]
    assert [j.name for j in wheels] == list(v["wheel_joint_names"])
    for i, joint in enumerate(wheels):
        assert joint.type == "continuous" and joint.parent == "base_link"
        r = v["wheel_distances"][i] or v["r_o"]
        phi = v["wheel_angles"][i]
        T = joint.origin
        assert T[:3, 3] == pytest.approx([r * math.cos(phi), r * math.sin(phi),
                                          v["wheel_radius"]], abs=1e-9)
        # a positive joint speed turns the wheel about its axis; the rim's contact
        # point (wheel_radius below the axle) slips backwards, so the base moves
        # along axis x (0, 0, -r_w) reversed: that must be the wheel's drive direction
        axis = T[:3, :3] @ joint.axis
        push = -np.cross(axis, [0.0, 0.0, -1.0])
        drive = np.array([J[i][0], J[i][1]])      # the body-x, body-y part of J_b's row
        assert push[:2] == pytest.approx(drive, abs=1e-9)


#: A four-wheel X-drive, its wheel 2 mounted the other way round (model.md section 8).
XDRIVE_LAYOUT = {"wheel_angles": tuple(math.pi / 4 + k * math.pi / 2 for k in range(4)),
                 "wheel_distances": (0.0,) * 4, "wheel_signs": (1.0, -1.0, 1.0, 1.0),
                 "wheel_joint_names": tuple(f"wheel_{i}_joint" for i in range(1, 5)),
                 "disturbance_direction": (1.0,) * 4}


@pytest.mark.parametrize("root,body,layout", [
    ("base_link", "base_link_inertia", {"wheel_angles": KIWI_ANGLES,
                                        "wheel_signs": (1.0, -1.0, 1.0)}),
    ("base_footprint", "base_link", {"wheel_angles": KIWI_ANGLES,
                                     "wheel_signs": (1.0, -1.0, 1.0)}),
    ("base_link", "base_link_inertia", XDRIVE_LAYOUT)], ids=["kiwi", "footprint", "x-drive"])
def test_the_urdf_is_what_urdfdom_and_mujoco_accept(tmp_path, root, body, layout):
    """urdfdom's check_urdf parses it with a massless root (base_frame; REP 120's
    base_footprint -> base_link when base_frame is base_footprint); MuJoCo loads it (every
    moving body with mass and inertia), its total mass is the model's, and spinning each
    wheel joint turns that wheel about the axis the layout's drive direction needs."""
    import os
    import subprocess
    import sys
    from pathlib import Path
    import mujoco                      # requirements/dev.txt: both are test dependencies
    v = dict(defaults("plant_node"), base_frame=root, **layout)
    n = len(v["wheel_angles"])
    text = urdf(v)
    path = tmp_path / "base.urdf"
    path.write_text(text)
    prefix = Path(sys.prefix) / "lib" / f"python{sys.version_info[0]}.{sys.version_info[1]}" \
        / "site-packages" / "cmeel.prefix"
    check = prefix / "bin" / "check_urdf"
    r = subprocess.run([str(check), str(path)], capture_output=True, text=True, timeout=60,
                       env=dict(os.environ, LD_LIBRARY_PATH=str(prefix / "lib")))
    assert r.returncode == 0 and f"root Link: {root} has {n + 1} child(ren)" in r.stdout, \
        r.stdout + r.stderr
    # the root has no inertial, the body link has; every wheel link has inertial and collision
    import xml.etree.ElementTree as ET
    links = {link.get("name"): link for link in ET.fromstring(text).iter("link")}
    assert links[root].find("inertial") is None
    assert links[body].find("inertial") is not None
    for i in range(1, n + 1):
        wheel = links[f"wheel_{i}_link"]
        assert wheel.find("inertial") is not None and wheel.find("collision") is not None
    # MuJoCo, static bodies kept apart so the body's mass is counted
    model = mujoco.MjModel.from_xml_string(text.replace(
        '<robot name="twomr">', '<robot name="twomr"><mujoco><compiler fusestatic="false"/>'
        "</mujoco>"))
    assert float(np.sum(model.body_mass)) == pytest.approx(v["mass"], rel=1e-12)
    J = layout_jacobian(v)
    for i, name in enumerate(v["wheel_joint_names"]):
        data = mujoco.MjData(model)
        joint = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        data.qvel[model.jnt_dofadr[joint]] = 1.0
        mujoco.mj_forward(model, data)
        body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"wheel_{i + 1}_link")
        vel = np.zeros(6)
        mujoco.mj_objectVelocity(model, data, mujoco.mjtObj.mjOBJ_BODY, body, vel, 0)
        # a positive joint speed drives the base along the wheel's drive direction
        # (J_b's row): the spin axis is that direction turned by -90 deg about z
        drive = np.array([J[i][0], J[i][1]]) / np.hypot(J[i][0], J[i][1])
        assert vel[:3] == pytest.approx([-drive[1], drive[0], 0.0], abs=1e-9), name


def test_twomr_urdf_writes_the_file_and_refuses_bad_input(tmp_path, capsys):
    from twomr_sim.cli import main
    out = tmp_path / "base.urdf"
    assert main(["urdf", "--out", str(out)]) == 0
    assert "wheel_3_joint" in out.read_text()
    assert main(["urdf", "--out", str(out)]) == 2          # exists, no --force
    assert main(["urdf", "-p", "plant_node.wheel_radius:=0.0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "wheel_radius" in err[1]


# ------------------------------------------------------------ closed loop offline

def _train_scenario(limits: bool, seconds: float = 12.0):
    sc = load_scenario("config/paper_uturn.yaml")
    seg = []
    for k, req in enumerate(_step_train(int(seconds / 0.1), every=1)):
        seg += [round(0.1 * k, 6), float(req[0]), float(req[1]), float(req[2])]
    return sc.with_values(
        trajectory={"profile": "segments", "segments": tuple(seg), "duration": seconds},
        plant={"disturbance_amplitude": 0.0},
        controller={"max_velocity": V_MAX, "max_acceleration": A_MAX,
                    "max_deceleration": D_MAX, "max_jerk": J_MAX} if limits else None)


def _rms_error(run):
    e = np.column_stack([run["e_vx"], run["e_vy"], run["e_w"]])
    return np.sqrt(np.mean(e ** 2, axis=0))


def test_a_limited_step_train_is_tracked_as_tightly_as_a_smooth_profile():
    from twomr_sim.engine.simulator import simulate
    limited = simulate(_train_scenario(True))
    raw = simulate(_train_scenario(False))
    zd = np.column_stack([limited["vx_d"], limited["vy_d"], limited["w_d"]])
    for name, used in zip(("velocity", "acceleration", "deceleration", "jerk"),
                          _bounds_used(zd)):
        assert np.all(used <= 1.0 + 1e-9), (name, used)
    u = np.column_stack([limited["u1"], limited["u2"], limited["u3"]])
    assert np.abs(u).max() <= 24.0
    # the smooth profile: a multisine (0.1-1.5 Hz) with the same peaks, which crosses
    # zero as often (friction's sign changes are most of the error on either)
    sc = load_scenario("config/paper_uturn.yaml")
    sc = sc.with_values(plant={"disturbance_amplitude": 0.0},
                        trajectory={"profile": "excitation", "duration": 12.0,
                                    "excitation_amplitude": V_MAX})
    smooth = _rms_error(simulate(sc))          # 0.010, 0.011, 0.066 here
    assert np.all(_rms_error(limited) <= 1.25 * smooth), (_rms_error(limited), smooth)
    # without the limits the same train is tracked far worse (the steps)
    assert np.all(_rms_error(raw) > 3.0 * _rms_error(limited))


def test_the_batch_twin_limits_the_reference_as_the_single_run_does():
    from twomr_sim.engine.batch import simulate_batch
    from twomr_sim.engine.simulator import simulate
    sc = _train_scenario(True, seconds=4.0)
    for controller in ("aismc", "pid"):
        single = simulate(sc, controller)
        b = simulate_batch(sc, controller, {"mass": np.array([9.5, 9.5])}, 2)
        assert abs(single["x"][-1] - b["final_x"][0]) < 1e-9
        assert abs(single["y"][-1] - b["final_y"][0]) < 1e-9
        assert abs(single["theta"][-1] - b["final_theta"][0]) < 1e-9


# ------------------------------------------------------------ over DDS

COMMANDS = "/wheel_voltage_controller/commands"


def _last(bag, topic):
    from rosbags.highlevel import AnyReader
    from pathlib import Path
    with AnyReader([Path(bag)]) as r:
        conns = [c for c in r.connections if c.topic == topic]
        last = None
        for c, _t, raw in r.messages(connections=conns):
            last = r.deserialize(raw, c.msgtype)
        return last


@pytest.mark.dds
@pytest.mark.parametrize("feedback", ["velocity", "position", "open_loop"])
def test_a_ros2_control_shaped_base_is_tracked_as_the_odometry_fed_run(
        tmp_path, paper_scenario, feedback):
    """plant_node as a stand-in ros2_control base: joint_states only, commands on
    /wheel_voltage_controller/commands; the controller's wheel odometry closes the loop,
    from the joints' velocities, or from their positions alone (position_feedback: a
    base that reports positions only).  The reference is the odometry-fed run offline
    (which lockstep equals, test_system): the end within 1 cm of it either way.  With
    open_loop the law still closes on the wheels, and the published odometry is the
    integral of the reference it tracked."""
    import subprocess
    from ros_helpers import BIN, ros_env
    from twomr_sim.engine.simulator import simulate
    bag = tmp_path / "bag"
    over = ["-p", "plant_node.publish_odom:=false", "-p", f"plant_node.commands_topic:={COMMANDS}",
            "-p", "controller_node.measurement:=joint_states",
            "-p", f"controller_node.commands_topic:={COMMANDS}",
            "-p", "controller_node.publish_tf:=true", "-p", "plant_node.publish_tf:=false",
            "-p", f"controller_node.position_feedback:={str(feedback == 'position').lower()}",
            "-p", f"controller_node.open_loop:={str(feedback == 'open_loop').lower()}"]
    r = subprocess.run([str(BIN / "twomr"), "bringup", "--lockstep", "--duration", "10.0",
                        "--record", str(bag), *over], env=ros_env(next_domain()),
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    truth = _last(bag, "/ground_truth/odom")
    wheel_odom = _last(bag, "/odom")              # the controller's wheel odometry
    off = simulate(paper_scenario, "aismc", duration=10.0)
    x, y = truth.pose.pose.position.x, truth.pose.pose.position.y
    print(f"{feedback}-fed joint_states: end "
          f"{100 * math.hypot(x - off['x'][-1], y - off['y'][-1]):.3f} cm from the "
          "odometry-fed run")
    assert math.hypot(x - off["x"][-1], y - off["y"][-1]) < 0.01
    assert wheel_odom.header.frame_id == "odom" and wheel_odom.child_frame_id == "base_link"
    if feedback == "open_loop":                   # the reference path, not the robot's
        from twomr_control.robot.wheel_odometry import arc_step
        pose = (0.0, 0.0, 0.0)
        for k in range(1, len(off["t"])):         # the reference in force over each step
            pose = arc_step(pose, (off["vx_d"][k - 1], off["vy_d"][k - 1], off["w_d"][k - 1]),
                            off["t"][k] - off["t"][k - 1])
        x, y = pose[:2]
    gap = math.hypot(wheel_odom.pose.pose.position.x - x, wheel_odom.pose.pose.position.y - y)
    print(f"{feedback}: wheel odometry ends {1000 * gap:.3f} mm from its reference")
    # the robot itself ends 6 mm short of the reference path at 10 s: 0.5 mm tells them apart
    assert gap < (0.0005 if feedback == "open_loop" else 0.01)


@pytest.mark.dds
def test_the_plant_publishes_tf_joint_states_ground_truth_and_its_description(tmp_path):
    from geometry_msgs.msg import Twist  # noqa: F401 (message packages importable)
    from nav_msgs.msg import Odometry
    from rclpy.qos import DurabilityPolicy, QoSProfile
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray, String
    from tf2_msgs.msg import TFMessage
    d = next_domain()
    params = write_params(tmp_path / "p.yaml", {"plant_node": {
        "publish_robot_description": "true", "encoder_counts_per_rev": 4096,
        "odom_twist_noise_std": "[0.0, 0.0, 0.0]"}})
    plant = start_node("plant_node", d, tmp_path, params)
    got = {"odom": [], "tf": [], "joints": [], "truth": [], "urdf": []}
    try:
        with ros_node(d) as (node, spin):
            node.create_subscription(Odometry, "odom", got["odom"].append, 50)
            node.create_subscription(TFMessage, "/tf", got["tf"].append, 50)
            node.create_subscription(JointState, "joint_states", got["joints"].append, 50)
            node.create_subscription(Odometry, "ground_truth/odom", got["truth"].append, 50)
            latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
            node.create_subscription(String, "robot_description", got["urdf"].append, latched)
            pub = node.create_publisher(Float64MultiArray, "wheel_voltages", 10)
            per_count = 2 * math.pi / 4096

            def moved():        # the voltages reached the plant: its wheels turned
                return bool(got["joints"]) and max(
                    abs(p) for p in got["joints"][-1].position) > 10 * per_count
            # (on a busy machine the voltage subscription can match after 300 joint
            # states have come: the wheels had turned 10 counts in a fresh-clone run)
            t_end = time.monotonic() + 30.0
            while time.monotonic() < t_end and (len(got["joints"]) < 300 or not moved()):
                pub.publish(Float64MultiArray(data=[3.0, -2.0, 1.0]))
                spin(0.01)
    finally:
        plant.stop()
    assert got["urdf"] and "wheel_2_joint" in got["urdf"][0].data, plant.log()[-2000:]
    assert len(got["joints"]) >= 300, plant.log()[-2000:]
    odom = {(m.header.stamp.sec, m.header.stamp.nanosec): m for m in got["odom"]}
    J = layout_jacobian(defaults("plant_node"))
    checked = 0
    for j in got["joints"][-100:]:
        key = (j.header.stamp.sec, j.header.stamp.nanosec)
        if key not in odom:
            continue
        tw = odom[key].twist.twist
        assert list(j.name) == ["wheel_1_joint", "wheel_2_joint", "wheel_3_joint"]
        assert list(j.velocity) == pytest.approx(wheel_joint_speeds(
            (tw.linear.x, tw.linear.y, tw.angular.z), J, 0.05), abs=1e-9)
        checked += 1
    assert checked > 50
    # the encoder counts: positions on the count grid, and they moved
    last = got["joints"][-1]
    assert all(abs(p / per_count - round(p / per_count)) < 1e-6 for p in last.position)
    assert max(abs(p) for p in last.position) > 10 * per_count
    for m in got["tf"][-20:]:
        t = m.transforms[0]
        key = (t.header.stamp.sec, t.header.stamp.nanosec)
        assert (t.header.frame_id, t.child_frame_id) == ("odom", "base_link")
        if key in odom:
            p = odom[key].pose.pose
            assert (t.transform.translation.x, t.transform.translation.y,
                    t.transform.rotation.z, t.transform.rotation.w) == (
                p.position.x, p.position.y, p.orientation.z, p.orientation.w)
    truth = got["truth"][-1]
    assert truth.header.frame_id == "odom"
    assert abs(truth.twist.twist.angular.z) > 0.0


def _joint_states(stamp_ns, names, velocity, position=None):
    from sensor_msgs.msg import JointState
    m = JointState(name=list(names), velocity=[float(v) for v in velocity],
                   position=[float(v) for v in (position or [0.0] * len(velocity))])
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(stamp_ns, 10 ** 9)
    return m


@pytest.mark.dds
def test_bad_joint_states_never_move_the_robot_and_good_ones_in_any_order_do(tmp_path):
    from geometry_msgs.msg import Twist
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray
    d = next_domain()
    params = write_params(tmp_path / "p.yaml", {"controller_node": {
        "measurement": "joint_states", "odom_timeout": "5.0"}})
    ctrl = start_node("controller_node", d, tmp_path, params)
    volts = []
    names = ("wheel_1_joint", "wheel_2_joint", "wheel_3_joint")
    try:
        with ros_node(d) as (node, spin):
            js = node.create_publisher(JointState, "joint_states", 10)
            cmd = node.create_publisher(Twist, "cmd_vel", 10)
            node.create_subscription(Float64MultiArray, "wheel_voltages",
                                     lambda m: volts.append(list(m.data)), 100)
            assert spin(20.0, until=lambda: js.get_subscription_count() > 0
                        and cmd.get_subscription_count() > 0), ctrl.log()[-2000:]
            spin(0.5)
            now = node.get_clock().now().nanoseconds
            bad = [
                _joint_states(now, names[:2], (1.0, 1.0)),                       # missing
                _joint_states(now, ("a", "b", "c"), (1.0, 1.0, 1.0)),             # not ours
                _joint_states(now, names, (1.0, 1.0)),                            # length
                _joint_states(now, names, (1.0, math.nan, 1.0)),                  # NaN
                _joint_states(now, names, (math.inf, 1.0, 1.0)),                  # inf
                _joint_states(now + 10 ** 11, names, (1.0, 1.0, 1.0)),            # future
            ]
            for k in range(60):
                cmd.publish(Twist())
                js.publish(bad[k % len(bad)])
                spin(0.02)
            # (no valid reading yet: the controller answers none, or with 0 V)
            assert all(v == [0.0, 0.0, 0.0] for v in volts), volts[:3]
            # a good reading, names in another order: the controller answers it
            n0 = len(volts)
            order = (2, 0, 1)
            t0 = node.get_clock().now().nanoseconds
            for k in range(20):
                ref = Twist()
                ref.linear.x = 0.2
                cmd.publish(ref)
                js.publish(_joint_states(t0 + k * 5_000_000, [names[i] for i in order],
                                         [0.0, 0.0, 0.0]))
                spin(0.02)
            answered = volts[n0:]
            assert any(max(abs(x) for x in v) > 0.0 for v in answered), answered[-3:]
            # then one stamped before the last: dropped (stale)
            js.publish(_joint_states(t0, names, (5.0, 5.0, 5.0)))
            spin(0.3)
    finally:
        ctrl.stop()
    log = ctrl.log()
    for phrase in ("without the wheel joints", "velocities", "non-finite wheel velocity",
                   "ahead of this node's clock", "older than the last one"):
        assert phrase in log, (phrase, log[-3000:])


@pytest.mark.dds
def test_report_tells_odometry_error_from_control_error_with_ground_truth(tmp_path):
    """Pose noise on odom: the report's ground truth says how far the odometry is off
    and how far the true robot ends from the ideal end (what the noise did not move)."""
    import json
    import subprocess
    from ros_helpers import BIN, ros_env
    bag, out = tmp_path / "bag", tmp_path / "report"
    d = next_domain()
    r = subprocess.run([str(BIN / "twomr"), "bringup", "--lockstep", "--duration", "3.0",
                        "--record", str(bag), "-p",
                        "plant_node.odom_pose_noise_std:=[0.01,0.01,0.0]"],
                       env=ros_env(d), capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    r = subprocess.run([str(BIN / "twomr"), "report", str(bag), "--out", str(out)],
                       env=ros_env(d), capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    m = json.loads((out / "metrics.json").read_text())["aismc"]
    truth = m["ground_truth"]
    assert 0.01 < truth["max_odometry_error"] < 0.1         # the 1-cm pose noise
    # the controller sees the twist only: the true robot ends where the noise-free run does
    from twomr_sim.engine.simulator import ideal_path, simulate
    t_a, t_b = m["profile_time_covered"]
    sc = load_scenario("config/paper_uturn.yaml")
    off = simulate(sc, "aismc", duration=t_b)
    end = ideal_path(sc, t_b, t_a, (0.0, 0.0, 0.0))[2]
    want = math.hypot(off["x"][-1] - end[0], off["y"][-1] - end[1])
    assert truth["final_distance_to_ideal_end"] == pytest.approx(want, abs=1e-4)
    assert "ground truth in the bag" in (out / "report.md").read_text()


def test_a_driver_base_may_publish_joint_states_ground_truth_and_tf():
    """bringup --driver: what a base publishes beside odom is its own, not another
    system's; without --driver a second plant on joint_states is foreign."""
    from twomr_control.contracts.interfaces import expected_graph
    from twomr_sim.system.foreign import Endpoint, foreign_endpoints
    topics = expected_graph("/", description=True)
    base = {"/odom", "/joint_states", "/ground_truth/odom", "/robot_description", "/tf"}

    def pubs(topic):
        return [Endpoint("/plant_node", False, False)] if topic in base else []
    assert foreign_endpoints(topics, pubs, lambda t: [], False, True) == []
    found = foreign_endpoints(topics, pubs, lambda t: [], False, False)
    assert ("/joint_states", "publisher", "/plant_node") in found
    assert not any(t == "/tf" for t, _, _ in found)            # /tf is shared by design


@pytest.mark.dds
def test_rerun_of_a_limited_run_takes_the_recorded_reference_as_it_is(tmp_path):
    """Lockstep with reference limits: ~/reference is the limited reference, and
    twomr rerun reproduces the voltages from it without limiting it twice."""
    import subprocess
    from ros_helpers import BIN, ros_env
    bag = tmp_path / "bag"
    d = next_domain()
    r = subprocess.run([str(BIN / "twomr"), "bringup", "--lockstep", "--duration", "3.0",
                        "--record", str(bag), "-p",
                        "controller_node.max_acceleration:=[0.05,0.05,0.2]",
                        "-p", "controller_node.max_jerk:=[0.2,0.2,1.0]"],
                       env=ros_env(d), capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    ref = _last(bag, "/controller_node/reference")
    assert 0.0 < ref.twist.linear.x < 0.05 * 3.0 + 1e-9       # ramped, not the step
    r = subprocess.run([str(BIN / "twomr"), "rerun", str(bag)], env=ros_env(d),
                       capture_output=True, text=True, timeout=120)
    # (limited twice, the jerk ramps of the recorded reference come out 7.8 V apart)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "equal to the recorded voltages" in r.stdout, r.stdout


def test_wheel_odometry_never_moves_time_back_nor_takes_a_nan_nor_integrates_a_gap():
    import math
    from twomr_control.robot.kinematics import layout_jacobian
    from twomr_control.parameters.table import defaults
    from twomr_control.robot.wheel_odometry import WheelOdometry
    v = defaults("controller_node")
    odo = WheelOdometry(layout_jacobian(v, "nominal_"), 0.05, max_gap=0.5)
    odo.update(0, (10.0, 10.0, 10.0))                  # spinning in place
    odo.update(5_000_000, (10.0, 10.0, 10.0))
    before = (odo.pose, odo.twist, odo.last_t_ns)
    for t, w in ((4_000_000, (1.0, 1.0, 1.0)), (5_000_000, (1.0, 1.0, 1.0)),
                 (6_000_000, (math.nan, 0.0, 0.0))):
        with pytest.raises(ValueError):
            odo.update(t, w)
        assert (odo.pose, odo.twist, odo.last_t_ns) == before   # state untouched
    odo.update(5_000_000 + 2_000_000_000, (10.0, 10.0, 10.0))   # 2 s later: a gap
    assert odo.gaps == 1 and odo.pose == before[0]            # not integrated
    odo.update(5_000_000 + 2_005_000_000, (10.0, 10.0, 10.0))
    assert odo.pose[2] != before[0][2]                         # integrating again


@pytest.mark.dds
@pytest.mark.slow
def test_two_namespaced_robots_share_tf_without_a_collision(tmp_path):
    """Two robots in one ROS graph (--namespace /robot1, /robot2, real time): each one's
    frames carry its namespace (tf_frame_prefix empty: the namespace, as the peer), so
    /tf never holds two odom -> base_link, and each odom topic holds its own frames."""
    import subprocess
    from ros_helpers import BIN, ros_env, ros_node, stop_bringup
    from nav_msgs.msg import Odometry
    from tf2_msgs.msg import TFMessage
    d = next_domain()
    env = dict(ros_env(d), TWOMR_FOREIGN_CHECK="0.5")
    pairs, odom = set(), {"robot1": set(), "robot2": set()}
    runs = []
    try:
        with ros_node(d) as (node, spin):
            node.create_subscription(TFMessage, "/tf", lambda m: pairs.update(
                (t.header.frame_id, t.child_frame_id) for t in m.transforms), 100)
            for r in odom:
                node.create_subscription(Odometry, f"/{r}/odom", lambda m, r=r: odom[r].add(
                    (m.header.frame_id, m.child_frame_id)), 100)
            for r in odom:
                runs.append(subprocess.Popen(
                    [str(BIN / "twomr"), "bringup", "--namespace", f"/{r}", "--duration", "4"],
                    env=env,
                    stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True))
            assert spin(120.0, until=lambda: all(odom.values()) and len(pairs) >= 2), \
                (pairs, odom)
            spin(1.0)
        for b in runs:
            assert b.wait(120) == 0, b.stderr.read()[-2000:]
    finally:
        for b in runs:
            stop_bringup(b)
    assert pairs == {("robot1/odom", "robot1/base_link"), ("robot2/odom", "robot2/base_link")}
    assert odom == {r: {(f"{r}/odom", f"{r}/base_link")} for r in odom}


@pytest.mark.dds
def test_reset_odometry_and_set_pose_move_the_wheel_odometry():
    """~/reset_odometry (std_srvs/Trigger) and ~/set_pose, called in-process: the pose
    jumps there, and the next reading integrates from it."""
    import rclpy
    from geometry_msgs.msg import PoseWithCovarianceStamped
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import JointState
    from std_srvs.srv import Trigger
    from twomr_control.ros.controller_node import ControllerNode
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=next_domain())
    node = ControllerNode(argv=[], context=ctx, parameter_overrides=[
        Parameter("measurement", value="joint_states")])
    try:
        assert any(n.endswith("/reset_odometry") for n, _ in
                   node.get_service_names_and_types_by_node("controller_node", "/"))
        now = node.get_clock().now().nanoseconds
        for k in range(3):                     # spinning in place
            m = JointState(name=["wheel_1_joint", "wheel_2_joint", "wheel_3_joint"],
                           velocity=[10.0, 10.0, 10.0])
            m.header.stamp.sec, m.header.stamp.nanosec = divmod(now + k * 5_000_000, 10 ** 9)
            node._on_joint_states(m)
        assert node.wheel_odometry.pose[2] != 0.0
        res = node._on_reset_odometry(Trigger.Request(), Trigger.Response())
        assert res.success and node.wheel_odometry.pose == (0.0, 0.0, 0.0)
        pose = PoseWithCovarianceStamped()
        pose.pose.pose.position.x, pose.pose.pose.position.y = 1.0, -2.0
        pose.pose.pose.orientation.z, pose.pose.pose.orientation.w = math.sin(0.25), \
            math.cos(0.25)
        node._on_set_pose(pose)
        assert node.wheel_odometry.pose == pytest.approx((1.0, -2.0, 0.5))
        # a NaN x, then a NaN yaw at once: each refused and said, none throttled
        said = []
        node.get_logger().warning = said.append          # (rclpy's Logger takes it)
        for bad in ("x", "yaw"):
            p = PoseWithCovarianceStamped()
            p.pose.pose.orientation.w = 1.0
            if bad == "x":
                p.pose.pose.position.x = float("nan")
            else:
                p.pose.pose.orientation.z = p.pose.pose.orientation.w = float("nan")
            node._on_set_pose(p)
            assert node.wheel_odometry.pose == pytest.approx((1.0, -2.0, 0.5))
        assert len(said) == 2 and "x not finite" in said[0] and "yaw" in said[1], said
    finally:
        node.destroy_node()
        ctx.try_shutdown()
