"""The least-privilege SROS2 policy: written from the interface table, checked on the graph."""

from __future__ import annotations

import subprocess
import xml.etree.ElementTree as ET

import pytest

from twomr_control.contracts.interfaces import NODES, PRINCIPALS, node_interfaces
from twomr_control.contracts.modes import describe_mode
from twomr_control.contracts.security_policy import dds_topics, enclave_path, policy_xml

from conftest import PAPER_CONFIG
from ros_helpers import BIN, next_domain, ros_env, ros_node, start_node, stop_bringup, write_params

ROOT = PAPER_CONFIG.parents[1]
KINDS = ("publish", "subscribe", "reply", "request")
VERB = {"publish": "publishes", "subscribe": "subscribes to", "reply": "offers",
        "request": "calls"}


#: Who may publish the wheel voltages: the controller (either kind) and check-driver.
COMMANDERS = {"controller_node", "managed_controller_node", "twomr_check_driver"}


def _allowed(text: str) -> dict:
    """``{enclave name: {kind: set of names}}`` of a policy file, read as sros2 reads it."""
    out = {}
    for enclave in ET.fromstring(text).iter("enclave"):
        for profile in enclave.iter("profile"):
            name = enclave.get("path").rsplit("/", 1)[1]
            d = out.setdefault(name, {k: set() for k in KINDS + ("request",)})
            for group in profile:
                kind = next(iter(group.attrib))
                assert group.attrib[kind] == "ALLOW"
                d[kind] |= {e.text for e in group}
    return out


def _run(params=(PAPER_CONFIG,), extra=None, namespace="/", lockstep=False, record=False):
    """What ``twomr security policy`` writes the policy of such a run for."""
    from twomr_sim.cli.security import written_for
    return written_for([str(p) for p in params], extra, namespace, lockstep, record)


def test_the_shipped_policy_is_the_generated_one():
    shipped = (ROOT / "config" / "sros2_policy.xml").read_text()
    w = _run()
    assert shipped == policy_xml(w.namespace, w.commands_topic, w.mode,
                                 "config/paper_uturn.yaml"), \
        "run: twomr security policy --params config/paper_uturn.yaml --out " \
        "config/sros2_policy.xml --force"
    assert "written for: real time, not recording, measurement odom" in shipped
    allowed = _allowed(policy_xml())      # the union of every mode
    assert list(allowed) == [p.enclave for p in PRINCIPALS]
    # who may command the wheels: the controller (plain or managed) and check-driver
    for name, d in allowed.items():
        assert ("/wheel_voltages" in d["publish"]) == (name in COMMANDERS), name
    assert allowed["trajectory_node"]["publish"] == {"/cmd_vel", "/rosout", "/parameter_events"}
    # the tools own no service; the managed controller is the controller plus the lifecycle
    assert not allowed["twomr_bringup"]["reply"] and not allowed["twomr_check_driver"]["reply"]
    assert allowed["twomr_bringup"]["publish"] == {"/rosout", "/parameter_events"}
    m, c = allowed["managed_controller_node"], allowed["controller_node"]
    assert m["reply"] - c["reply"] == {"/controller_node/change_state",
                                       "/controller_node/get_state",
                                       "/controller_node/get_available_states",
                                       "/controller_node/get_available_transitions",
                                       "/controller_node/get_transition_graph"}
    assert m["publish"] - c["publish"] == {"/controller_node/transition_event"}


def test_a_policy_grants_its_runs_mode_not_every_mode():
    """Written for measurement odom, the controller may not publish /odom or /tf (its keys
    could spoof the plant's odometry), nor read joint_states or serve reset_odometry; the
    plant publishes /clock only in lockstep; the supervisor calls set_parameters only when
    it records (the plant; in real time the trajectory too), and reads /clock (lockstep)
    or cmd_vel (real time); check-driver reads the measurement's topic only."""
    odom = _allowed(_run().policy())
    c, p, sup = odom["controller_node"], odom["plant_node"], odom["twomr_bringup"]
    assert "/odom" not in c["publish"] and "/tf" not in c["publish"]
    assert "/joint_states" not in c["subscribe"] and "/odom" in c["subscribe"]
    assert "/controller_node/reset_odometry" not in c["reply"]
    assert "/controller_node/set_pose" not in c["subscribe"] and "/clock" not in c["subscribe"]
    assert "/clock" not in p["publish"] and "/wheel_voltages_stamped" not in p["subscribe"]
    assert not sup["request"] and sup["subscribe"] == {"/cmd_vel"}
    assert odom["twomr_check_driver"]["subscribe"] == {"/odom", "/applied_voltages"}
    assert odom["managed_controller_node"]["publish"] - c["publish"] == {
        "/controller_node/transition_event"}
    lock = _allowed(_run(lockstep=True, record=True).policy())
    assert "/clock" in lock["plant_node"]["publish"]
    assert {"/clock"} <= lock["controller_node"]["subscribe"] & \
        lock["trajectory_node"]["subscribe"]
    assert lock["plant_node"]["subscribe"] == {"/wheel_voltages_stamped"}
    assert lock["twomr_bringup"]["request"] == {"/plant_node/set_parameters"}
    assert "/controller_node/u" in lock["twomr_bringup"]["subscribe"]
    joints = {"controller_node": {"measurement": "joint_states", "publish_tf": True},
              "plant_node": {"publish_tf": False}}
    real = _allowed(_run(extra=joints, namespace="/robot1", record=True).policy())
    c = real["controller_node"]
    assert {"/robot1/odom", "/tf"} <= c["publish"] and "/robot1/odom" not in c["subscribe"]
    assert "/robot1/controller_node/reset_odometry" in c["reply"]
    assert "/tf" not in real["plant_node"]["publish"]
    assert real["twomr_bringup"]["request"] == {"/robot1/plant_node/set_parameters",
                                                "/robot1/trajectory_node/set_parameters"}
    assert real["twomr_check_driver"]["subscribe"] == {
        "/robot1/joint_states", "/robot1/applied_voltages"}
    # every mode's grants are within the union's (what policy_xml() writes by default)
    union = _allowed(policy_xml("/robot1"))
    for name, d in real.items():
        for kind in KINDS:
            assert d[kind] <= union[name][kind], (name, kind)


def test_the_cli_says_the_mode_and_bringup_refuses_a_keystore_of_another(tmp_path):
    """twomr security policy --lockstep --record writes that mode's policy and says so; a
    keystore written for real time refuses a lockstep bring-up in one line naming both
    modes and the options to write the right one, before anything starts."""
    r = subprocess.run([str(BIN / "twomr"), "security", "policy", "--lockstep", "--record",
                        "--out", str(tmp_path / "p.xml")], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().endswith("the policy for lockstep, recording, measurement odom")
    assert (tmp_path / "p.xml").read_text() == _run(lockstep=True, record=True).policy()
    pytest.importorskip("cryptography")
    ks = tmp_path / "ks"
    r = subprocess.run([str(BIN / "twomr"), "security", "keystore", "--out", str(ks)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and "for real time, not recording" in r.stdout, r.stderr
    bag = tmp_path / "bag"
    r = subprocess.run([str(BIN / "twomr"), "bringup", "--secure", str(ks), "--lockstep",
                        "--record", str(bag)], env=ros_env(next_domain()),
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert ("its permissions are for real time, not recording, measurement odom, this run "
            "is lockstep, recording, measurement odom") in r.stderr, r.stderr
    assert "--lockstep, --record" in r.stderr and not bag.exists()


def test_a_namespace_and_a_remapped_command_topic_are_in_the_policy():
    text = policy_xml("/robot1", "/wheel_voltage_controller/commands")
    allowed = _allowed(text)
    c = allowed["controller_node"]
    assert {"/wheel_voltage_controller/commands",
            "/wheel_voltage_controller/commands_stamped"} <= c["publish"]
    assert "/robot1/odom" in c["subscribe"] and "/robot1/controller_node/u" in c["publish"]
    assert "/robot1/controller_node/reset_odometry" in c["reply"]
    assert "/rosout" in c["publish"] and not any(n == "/odom" for n in c["subscribe"])
    assert '<enclave path="/twomr/robot1/controller_node">' in text
    assert enclave_path("plant_node", "/") == "/twomr/plant_node"


def test_the_cli_refuses_voltages_the_plant_would_not_hear(tmp_path):
    r = subprocess.run([str(BIN / "twomr"), "security", "policy", "-p",
                        "controller_node.commands_topic:=/x", "--out", str(tmp_path / "p.xml")],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert not (tmp_path / "p.xml").exists()


def _endpoints(node, name: str, ns: str) -> dict:
    """What node ``ns``/``name`` has on the graph: ``{kind: set of names}``."""
    return {"publish": {n for n, _ in node.get_publisher_names_and_types_by_node(name, ns)},
            "subscribe": {n for n, _ in node.get_subscriber_names_and_types_by_node(name, ns)},
            "reply": {n for n, _ in node.get_service_names_and_types_by_node(name, ns)},
            "request": {n for n, _ in node.get_client_names_and_types_by_node(name, ns)}}


def _supervisor(node) -> str | None:
    """The node name of the bring-up's supervisor and recorder (twomr_bringup_<pid>)."""
    return next((n for n, _ in node.get_node_names_and_namespaces()
                 if n.startswith("twomr_bringup_")), None)


def _used(node, spin, namespace: str, calls: int) -> dict:
    """What the three nodes and the supervisor have: ``{enclave name: {kind: names}}``.

    ``calls``: the services the supervisor calls once it is matched (it un-pauses
    the plant, and in real time the trajectory, through their set_parameters).
    """
    ns = "/" + namespace.strip("/") if namespace.strip("/") else "/"

    def read():
        out = {}
        try:
            for name in NODES:
                out[name] = _endpoints(node, name, ns)
            sup = _supervisor(node)
            out["twomr_bringup"] = _endpoints(node, sup, "/") if sup else {}
        except Exception:                 # (a node is not discovered yet)
            return None
        return out

    def ready():
        r = read() or {}
        # the recorder subscribes to the controller's state topics last of all
        return r.get("controller_node", {}).get("publish") and any(
            t.endswith("controller_node/u") for t in r.get("twomr_bringup", {}).get(
                "subscribe", ())) and len(r["twomr_bringup"].get("request", ())) >= calls

    assert spin(30.0, until=ready), "the nodes did not appear on the graph"
    spin(2.0)                             # every endpoint discovered
    return read()


def _strip(names, namespace: str) -> set:
    ns = namespace.rstrip("/")
    return {n[len(ns):] if ns and n.startswith(ns + "/") else n for n in names}


def _within(used: dict, allowed: dict, where: str) -> None:
    for kind in KINDS:
        extra = used[kind] - set(allowed[kind])
        assert not extra, f"{where} {VERB[kind]} {sorted(extra)}: not in the policy"


#: A recorded real-time bring-up in /robot1 with a ros2_control shaped measurement, every
#: process in its enclave of KEYSTORE's names (security off: this middleware has none).
_SECURE_RUN = """
import json, sys
from twomr_sim.ros.bringup import Bringup
from twomr_sim.system.keystore import Security
extra = json.loads(sys.argv[4])
b = Bringup([sys.argv[1]], namespace="/robot1", record=sys.argv[2], extra=extra,
            security=Security(sys.argv[3], "/robot1", enforce=False), quiet=True)
sys.exit(b.run().status)
"""


#: The second run's overrides: a ros2_control shaped measurement and the URDF.
_JOINTS = {"controller_node": {"measurement": "joint_states", "publish_tf": True},
           "plant_node": {"publish_tf": False, "publish_robot_description": True}}


def _exactly(used: dict, allowed: dict, where: str, unseen=()) -> None:
    """``used`` is ``allowed`` both ways: nothing outside it, nothing of it unused
    (but ``unseen``: what exists only at moments the test does not make)."""
    _within(used, allowed, where)
    for kind in KINDS:
        unused = set(allowed[kind]) - used[kind] - set(unseen)
        assert not unused, f"{where} is allowed {sorted(unused)} ({kind}) but never used it"


@pytest.mark.dds
def test_every_node_uses_exactly_what_the_policy_allows(tmp_path):
    """Two recorded bring-ups: lockstep at the root, and real time in /robot1 with a
    ros2_control shaped measurement (joint_states, the controller's /tf and odometry,
    reset service, set-pose topic) and the URDF, started through bring-up's security
    plumbing.  In each, every node's and the supervisor's publishers, subscriptions,
    services and clients are exactly what the policy written for that run's mode grants
    (nothing more, nothing unused), and in the second every process sits in the enclave
    the policy names for it."""
    import json
    import sys
    runs = (("/", [str(BIN / "twomr"), "bringup", "--params", str(PAPER_CONFIG),
                   "--lockstep", "--record", str(tmp_path / "b1")],
             _run(lockstep=True, record=True)),
            ("/robot1", [sys.executable, "-c", _SECURE_RUN, str(PAPER_CONFIG),
                         str(tmp_path / "b2"), str(tmp_path / "keystore"), json.dumps(_JOINTS)],
             _run(extra=_JOINTS, namespace="/robot1", record=True)))
    watched = (*NODES, "twomr_bringup")
    for ns, argv, run in runs:
        d = next_domain()
        b = subprocess.Popen(argv, env=ros_env(d), stdout=subprocess.DEVNULL,
                             stderr=subprocess.PIPE, text=True)
        try:
            with ros_node(d) as (node, spin):
                used = _used(node, spin, ns, calls=1 if ns == "/" else 2)
                enclaves = {(n, space): e for n, space, e in
                            node.get_node_names_and_namespaces_with_enclaves()}
                sup = _supervisor(node)
        finally:
            stop_bringup(b)
        allowed = node_interfaces(ns, run.commands_topic, run.mode)
        for name in watched:
            _exactly(used[name], allowed[name], f"{ns} {name}")
        if ns != "/":
            for name in NODES:
                assert enclaves[(name, ns)] == enclave_path(name, ns), enclaves
            assert enclaves[(sup, "/")] == enclave_path("twomr_bringup", ns), enclaves


@pytest.mark.dds
def test_check_driver_and_the_managed_controller_use_exactly_their_policy(tmp_path):
    """check-driver against a real-time plant (odometry), and against nothing with
    joint_states (it subscribes before it looks for a driver); the managed controller
    once configured: each exactly what the policy of its params file grants its enclave
    (without a driver check-driver makes no publisher yet: its subscriptions then)."""
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState
    joints = write_params(tmp_path / "joints.yaml",
                          {"controller_node": {"measurement": "joint_states"}})
    d = next_domain()
    plant = start_node("plant_node", d, tmp_path, PAPER_CONFIG)
    try:
        with ros_node(d) as (node, spin):
            for params, until in ((PAPER_CONFIG, "publish"), (joints, "subscribe")):
                argv = [str(BIN / "twomr"), "check-driver", "--params", str(params)]
                if params is joints:
                    argv += ["--discovery-timeout", "20"]
                c = subprocess.Popen(argv, env=ros_env(d), stdout=subprocess.DEVNULL,
                                     stderr=subprocess.PIPE, text=True)
                want = "/wheel_voltages" if until == "publish" else "/joint_states"
                try:
                    def seen():
                        try:
                            return want in _endpoints(node, "twomr_check_driver", "/")[until]
                        except Exception:
                            return False
                    assert spin(40.0, until=seen), "check-driver did not appear"
                    spin(1.0)
                    got = _endpoints(node, "twomr_check_driver", "/")
                finally:
                    c.send_signal(2)
                    c.wait(30)
                mode = _run([params]).mode
                allowed = node_interfaces("/", mode=mode)["twomr_check_driver"]
                where = f"check-driver ({describe_mode(mode)})"
                if until == "publish":
                    _exactly(got, allowed, where)
                else:
                    _within(got, allowed, where)
                    assert got["subscribe"] == set(allowed["subscribe"]), got
    finally:
        plant.stop()

    d = next_domain()
    ctrl = start_node("managed_controller_node", d, tmp_path, PAPER_CONFIG)
    try:
        with ros_node(d) as (node, spin):
            change = node.create_client(ChangeState, "controller_node/change_state")
            assert change.wait_for_service(timeout_sec=20.0), ctrl.log()
            fut = change.call_async(ChangeState.Request(
                transition=Transition(id=Transition.TRANSITION_CONFIGURE)))
            assert spin(20.0, until=fut.done) and fut.result().success, ctrl.log()
            assert spin(20.0, until=lambda: "/controller_node/u" in _endpoints(
                node, "controller_node", "/")["publish"])
            spin(1.0)
            got = _endpoints(node, "controller_node", "/")
    finally:
        ctrl.stop()
    allowed = node_interfaces("/", mode=_run().mode)
    m, c = allowed["managed_controller_node"], allowed["controller_node"]
    _exactly(got, m, "managed_controller_node")
    for kind in KINDS:                    # the lifecycle's own part, and the controller's
        assert set(m[kind]) - set(c[kind]) <= got[kind]
        assert set(c[kind]) <= set(m[kind])


def _openssl(*args):
    return subprocess.run(["openssl", *args], capture_output=True, text=True, timeout=60)


def test_the_keystore_is_sros2s_layout_signed_by_its_ca(tmp_path):
    """twomr security keystore: the files sros2 makes, each certificate chained to the CA,
    both signed documents verified by openssl against the permissions CA, the permissions
    the policy's names as DDS topics for the certificate's subject, keys private."""
    pytest.importorskip("cryptography")
    import shutil
    if shutil.which("openssl") is None:
        pytest.skip("openssl is not installed")
    ks = tmp_path / "ks"
    r = subprocess.run([str(BIN / "twomr"), "security", "keystore", "--out", str(ks),
                        "--namespace", "/robot1"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    for f in ("public/ca.cert.pem", "private/ca.key.pem", "enclaves/governance.p7s"):
        assert (ks / f).is_file(), f
    assert (ks / "private" / "ca.key.pem").stat().st_mode & 0o077 == 0
    run = _run(namespace="/robot1")       # the keystore's mode: real time, not recording
    table = node_interfaces("/robot1", mode=run.mode)
    assert (ks / "policy.xml").read_text() == run.policy()
    for node in (p.enclave for p in PRINCIPALS):
        enclave = enclave_path(node, "/robot1")
        d = ks / "enclaves" / enclave.strip("/")
        assert (d / "key.pem").stat().st_mode & 0o077 == 0
        v = _openssl("verify", "-CAfile", str(d / "identity_ca.cert.pem"), str(d / "cert.pem"))
        assert v.returncode == 0 and v.stdout.strip().endswith("OK"), v.stdout + v.stderr
        subject = _openssl("x509", "-in", str(d / "cert.pem"), "-noout", "-subject", "-nameopt",
                           "RFC2253").stdout.strip().removeprefix("subject=")
        assert subject == f"CN={enclave}"
        for doc in ("governance", "permissions"):
            out = tmp_path / f"{node}.{doc}.xml"
            s = _openssl("smime", "-verify", "-text", "-in", str(d / f"{doc}.p7s"), "-CAfile",
                         str(d / "permissions_ca.cert.pem"), "-out", str(out))
            assert s.returncode == 0 and "Verification successful" in s.stderr, s.stderr
        assert out.read_text().replace("\r", "") == (d / "permissions.xml").read_text()
        grant = ET.parse(str(d / "permissions.xml")).getroot().find("permissions/grant")
        assert grant.get("name") == enclave and grant.findtext("subject_name") == subject
        assert grant.findtext("default") == "DENY"
        pub = {t.text for t in grant.iterfind("allow_rule/publish/topics/topic")}
        sub = {t.text for t in grant.iterfind("allow_rule/subscribe/topics/topic")}
        assert (sorted(pub), sorted(sub)) == dds_topics(table[node])   # exactly its mode's
        assert ("rt/robot1/wheel_voltages" in pub) == (node in COMMANDERS)
        assert all(n.startswith(("rt/", "rq/", "rr/")) for n in pub | sub)
    gov = ET.parse(str(ks / "enclaves" / "governance.xml")).getroot()
    assert gov.findtext("domain_access_rules/domain_rule/"
                        "allow_unauthenticated_participants") == "false"
    # a second keystore into the same place is refused, nothing touched
    again = subprocess.run([str(BIN / "twomr"), "security", "keystore", "--out", str(ks)],
                           capture_output=True, text=True, timeout=120)
    assert again.returncode == 2 and (d / "cert.pem").is_file()


@pytest.mark.dds
def test_bringup_secure_refuses_where_the_middleware_cannot_enforce_it(tmp_path):
    """This machine's PyPI Fast DDS has no security: bringup --secure and check-driver
    --secure exit 2 in one line and start nothing; a keystore without the enclaves is
    refused first, naming the file."""
    pytest.importorskip("cryptography")
    d = next_domain()
    ks = tmp_path / "ks"
    subprocess.run([str(BIN / "twomr"), "security", "keystore", "--out", str(ks)],
                   check=True, capture_output=True, timeout=120)
    r = subprocess.run([str(BIN / "twomr"), "bringup", "--secure", str(ks), "--duration", "1"],
                       env=ros_env(d), capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "security" in r.stderr and "nothing was started" in r.stderr
    r = subprocess.run([str(BIN / "twomr"), "bringup", "--secure", str(ks), "--namespace", "/r1"],
                       env=ros_env(d), capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "enclaves/twomr/r1/plant_node" in r.stderr, r.stderr
    r = subprocess.run([str(BIN / "twomr"), "check-driver", "--secure", str(ks)],
                       env=ros_env(d), capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "nothing was started" in r.stderr


@pytest.mark.dds
def test_the_environment_route_into_security_is_refused_the_same_way(tmp_path):
    """The ``use:`` line of ``twomr security keystore`` (ROS_SECURITY_ENABLE=true and the
    keystore in the environment) on this middleware without security: bring-up and
    check-driver exit 2 with one line and start nothing; a node started by hand so
    exits 2 with its one line, no traceback."""
    pytest.importorskip("cryptography")
    from twomr_sim.system.keystore import env_security_problem, middleware_security
    ks = tmp_path / "ks"
    subprocess.run([str(BIN / "twomr"), "security", "keystore", "--out", str(ks)],
                   check=True, capture_output=True, timeout=120)
    if middleware_security(ks, "/twomr/plant_node")[0]:
        pytest.skip("this middleware has DDS security: nothing to refuse")
    env = dict(ros_env(next_domain()), ROS_SECURITY_ENABLE="true",
               ROS_SECURITY_KEYSTORE=str(ks), ROS_SECURITY_STRATEGY="Enforce")
    assert "has none" in env_security_problem(env)
    assert env_security_problem(dict(env, ROS_SECURITY_ENABLE="false")) is None
    bag = tmp_path / "bag"
    for argv in (["bringup", "--lockstep", "--duration", "1", "--record", str(bag)],
                 ["check-driver"]):
        r = subprocess.run([str(BIN / "twomr"), *argv], env=env, capture_output=True,
                           text=True, timeout=120)
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
        assert "nothing was started" in r.stderr and "Traceback" not in r.stderr
    assert not bag.exists()
    r = subprocess.run([str(BIN / "plant_node"), "--ros-args", "--enclave",
                        "/twomr/plant_node"], env=env, capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    ours = [ln for ln in r.stderr.splitlines() if ln.startswith("plant_node:")]
    assert len(ours) == 1 and "the node did not start" in ours[0], r.stderr
