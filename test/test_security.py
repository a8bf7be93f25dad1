"""The least-privilege SROS2 policy: written from the interface table, checked on the graph."""

from __future__ import annotations

import subprocess
import xml.etree.ElementTree as ET

import pytest

from twomr_control.interfaces import NODES, node_interfaces
from twomr_control.security_policy import enclave_path, policy_xml

from conftest import PAPER_CONFIG
from ros_helpers import BIN, next_domain, ros_env, ros_node, stop_bringup

ROOT = PAPER_CONFIG.parents[1]
KINDS = ("publish", "subscribe", "reply")
VERB = {"publish": "publishes", "subscribe": "subscribes to", "reply": "offers"}


def _allowed(text: str) -> dict:
    """``{node: {kind: set of names}}`` of a policy file, read as sros2 reads it."""
    out = {}
    for enclave in ET.fromstring(text).iter("enclave"):
        for profile in enclave.iter("profile"):
            node = profile.get("node")
            d = out.setdefault(node, {k: set() for k in KINDS + ("request",)})
            for group in profile:
                kind = next(iter(group.attrib))
                assert group.attrib[kind] == "ALLOW"
                d[kind] |= {e.text for e in group}
    return out


def test_the_shipped_policy_is_the_generated_one():
    shipped = (ROOT / "config" / "sros2_policy.xml").read_text()
    assert shipped == policy_xml(), "run: twomr security policy --out config/sros2_policy.xml"
    allowed = _allowed(shipped)
    assert set(allowed) == set(NODES)
    # who may command the wheels: the controller alone
    for node, d in allowed.items():
        assert ("/wheel_voltages" in d["publish"]) == (node == "controller_node")
    assert allowed["trajectory_node"]["publish"] == {"/cmd_vel", "/rosout", "/parameter_events"}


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


def _used(node, spin, namespace: str) -> dict:
    """What the three nodes have on the graph: ``{node: {kind: set of names}}``."""
    ns = "/" + namespace.strip("/") if namespace.strip("/") else "/"

    def read():
        out = {}
        for name in NODES:
            try:
                out[name] = {
                    "publish": {n for n, _ in
                                node.get_publisher_names_and_types_by_node(name, ns)},
                    "subscribe": {n for n, _ in
                                  node.get_subscriber_names_and_types_by_node(name, ns)},
                    "reply": {n for n, _ in node.get_service_names_and_types_by_node(name, ns)}}
            except Exception:             # (the node is not discovered yet)
                return None
        return out

    assert spin(30.0, until=lambda: (read() or {}).get("controller_node", {}).get("publish")), \
        "the nodes did not appear on the graph"
    spin(2.0)                             # every endpoint discovered
    return read()


def _strip(names, namespace: str) -> set:
    ns = namespace.rstrip("/")
    return {n[len(ns):] if ns and n.startswith(ns + "/") else n for n in names}


@pytest.mark.dds
def test_every_node_uses_exactly_what_the_policy_allows(tmp_path):
    """Two bring-ups: lockstep at the root, and real time in /robot1 with a ros2_control
    shaped measurement (joint_states, the controller's /tf and odometry, reset service,
    set-pose topic) and the URDF.  Each node's publishers, subscriptions and services
    are within the policy in each run, and the two runs together use all of it."""
    runs = (("/", ["--lockstep"]),
            ("/robot1", ["--namespace", "/robot1",
                         "-p", "controller_node.measurement:=joint_states",
                         "-p", "controller_node.publish_tf:=true",
                         "-p", "plant_node.publish_tf:=false",
                         "-p", "plant_node.publish_robot_description:=true"]))
    union = {n: {k: set() for k in KINDS} for n in NODES}
    for ns, args in runs:
        d = next_domain()
        b = subprocess.Popen([str(BIN / "twomr"), "bringup", "--params", str(PAPER_CONFIG),
                              *args], env=ros_env(d), stdout=subprocess.DEVNULL,
                             stderr=subprocess.PIPE, text=True)
        try:
            with ros_node(d) as (node, spin):
                used = _used(node, spin, ns)
        finally:
            stop_bringup(b)
        allowed = node_interfaces(ns)
        for name in NODES:
            for kind in KINDS:
                extra = used[name][kind] - set(allowed[name][kind])
                assert not extra, f"{ns} {name} {VERB[kind]} {sorted(extra)}: not in the policy"
                union[name][kind] |= _strip(used[name][kind], ns)
    root = node_interfaces("/")
    for name in NODES:
        for kind in KINDS:
            unused = set(root[name][kind]) - union[name][kind]
            assert not unused, f"{name} is allowed {sorted(unused)} ({kind}) but never used it"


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
    table = node_interfaces("/robot1")
    for node in NODES:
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
        assert {"rt" + n for n in table[node]["publish"]} <= pub
        assert {"rt" + n for n in table[node]["subscribe"]} <= sub
        assert ("rt/robot1/wheel_voltages" in pub) == (node == "controller_node")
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
    """This machine's PyPI Fast DDS has no security: --secure exits 2 in one line and
    starts nothing; a keystore without the enclaves is refused first, naming the file."""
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
