"""An SROS2 keystore for the policy's enclaves, in sros2's layout, written with ``cryptography``.

What ``ros2 security create_keystore`` and ``create_enclave`` make, for the
policy's enclaves (:mod:`twomr_control.contracts.security_policy`)::

    public/ca.cert.pem, identity_ca.cert.pem, permissions_ca.cert.pem
    private/ca.key.pem, identity_ca.key.pem, permissions_ca.key.pem     (0600)
    enclaves/governance.xml, governance.p7s
    policy.xml (the policy the permissions come from, with its mode: twomr's own)
    enclaves/<enclave>/cert.pem, key.pem (0600), identity_ca.cert.pem,
        permissions_ca.cert.pem, governance.p7s, permissions.xml, permissions.p7s

One self-signed P-256 CA is both the identity and the permissions CA (as
sros2 makes it); each enclave has a P-256 key and a certificate with subject
``CN=<enclave>`` signed by it; the governance and each permissions document
are signed by the CA as detached S/MIME (what Fast DDS reads).  The
``cryptography`` package is imported only here (requirements/optional.txt).
"""

from __future__ import annotations

import datetime
import os
import subprocess
import sys
from pathlib import Path
from typing import NamedTuple

from twomr_control.contracts.environment import NO_SECURITY, no_security_advice
from twomr_control.contracts.interfaces import NODES, PRINCIPALS, node_interfaces
from twomr_control.contracts.modes import EVERY_MODE
from twomr_control.contracts.security_policy import enclave_path, governance_xml, permissions_xml

__all__ = ["BRINGUP_ENCLAVES", "POLICY_FILE", "Security", "VALID_DAYS", "available",
           "check_keystore", "env_security_problem", "middleware_security", "policy_mismatch",
           "security_env", "write_keystore"]

#: Validity of the CA, the certificates and the grants [days].
VALID_DAYS = 3650


def available() -> bool:
    """Tell whether ``cryptography`` can be imported (twomr security keystore needs it)."""
    try:
        import cryptography.x509  # noqa: F401
    except ImportError:
        return False
    return True


def _name(cn: str):
    from cryptography import x509
    from cryptography.x509.oid import NameOID
    return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, cn)])


def _certificate(subject: str, key, issuer: str, issuer_key, start, end, ca: bool):
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes
    b = (x509.CertificateBuilder().subject_name(_name(subject)).issuer_name(_name(issuer))
         .public_key(key.public_key()).serial_number(x509.random_serial_number())
         .not_valid_before(start).not_valid_after(end)
         .add_extension(x509.BasicConstraints(ca=ca, path_length=None if not ca else 0),
                        critical=True))
    return b.sign(issuer_key, hashes.SHA256())


def _pem_key(key) -> bytes:
    from cryptography.hazmat.primitives import serialization
    return key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                             serialization.NoEncryption())


def _pem_cert(cert) -> bytes:
    from cryptography.hazmat.primitives import serialization
    return cert.public_bytes(serialization.Encoding.PEM)


def _smime(text: str, cert, key) -> bytes:
    """``text`` signed by ``cert``/``key`` as detached S/MIME (openssl smime -sign -text)."""
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.serialization import pkcs7
    return (pkcs7.PKCS7SignatureBuilder().set_data(text.encode())
            .add_signer(cert, key, hashes.SHA256())
            .sign(serialization.Encoding.SMIME, [pkcs7.PKCS7Options.Text,
                                                 pkcs7.PKCS7Options.DetachedSignature]))


def _write(path: Path, data: bytes, private: bool = False) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600 if private else 0o644)
    with os.fdopen(fd, "wb") as fh:
        fh.write(data)


def write_keystore(root: Path, namespace: str = "/", commands_topic: str = "wheel_voltages",
                   mode=EVERY_MODE, now=None, policy: str | None = None) -> list:
    """Write the keystore into the new, empty folder ``root``; return the enclaves' names.

    ``namespace``, ``commands_topic`` and ``mode`` (the run's graph mode,
    :func:`twomr_control.contracts.modes.graph_mode`) choose the
    permissions (as ``twomr security policy``); ``policy``, the policy XML they
    come from, is kept as :data:`POLICY_FILE` so a bring-up can tell a keystore
    of another mode (:func:`policy_mismatch`); ``now`` (a UTC datetime) is the
    start of every validity (default: now, a minute back).
    """
    from cryptography.hazmat.primitives.asymmetric import ec
    root = Path(root)
    start = (now or datetime.datetime.now(datetime.timezone.utc)) - datetime.timedelta(
        minutes=1)
    end = start + datetime.timedelta(days=VALID_DAYS)
    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca = _certificate("twomr keystore CA", ca_key, "twomr keystore CA", ca_key, start, end,
                      ca=True)
    for name in ("ca", "identity_ca", "permissions_ca"):
        _write(root / "public" / f"{name}.cert.pem", _pem_cert(ca))
        _write(root / "private" / f"{name}.key.pem", _pem_key(ca_key), private=True)
    gov = governance_xml()
    gov_signed = _smime(gov, ca, ca_key)
    _write(root / "enclaves" / "governance.xml", gov.encode())
    _write(root / "enclaves" / "governance.p7s", gov_signed)
    table = node_interfaces("/" + namespace.strip("/"), commands_topic, mode)
    if policy is not None:
        _write(root / POLICY_FILE, policy.encode())
    stamp = "%Y-%m-%dT%H:%M:%S"
    names = []
    for p in PRINCIPALS:
        enclave = enclave_path(p.enclave, namespace)
        d = root / "enclaves" / enclave.strip("/")
        key = ec.generate_private_key(ec.SECP256R1())
        cert = _certificate(enclave, key, "twomr keystore CA", ca_key, start, end, ca=False)
        perms = permissions_xml(enclave, f"CN={enclave}", table[p.enclave], start.strftime(stamp),
                                end.strftime(stamp))
        _write(d / "key.pem", _pem_key(key), private=True)
        _write(d / "cert.pem", _pem_cert(cert))
        for ca_name in ("identity_ca", "permissions_ca"):
            _write(d / f"{ca_name}.cert.pem", _pem_cert(ca))
        _write(d / "governance.p7s", gov_signed)
        _write(d / "permissions.xml", perms.encode())
        _write(d / "permissions.p7s", _smime(perms, ca, ca_key))
        names.append(enclave)
    return names


#: The enclaves twomr bringup runs its processes in: the three nodes, its own node.
BRINGUP_ENCLAVES = (*NODES, "twomr_bringup")


#: The policy a keystore's permissions were written from, at its root (twomr's own file:
#: sros2 keeps none).
POLICY_FILE = "policy.xml"


def policy_mismatch(root, policy: str, enclaves=BRINGUP_ENCLAVES) -> str | None:
    """Say how the keystore ``root`` was written for another run than ``policy``'s, or None.

    Compares the grants of ``enclaves`` (the principals the run puts in the
    keystore) in the kept :data:`POLICY_FILE` with those the run needs (the
    header line ``written for: ...`` names each one's mode); a keystore without
    one (written by hand, or by sros2) is not judged.
    """
    kept = Path(root, POLICY_FILE)
    if not kept.is_file():
        return None
    text = kept.read_text()
    if _grants(text, enclaves) == _grants(policy, enclaves):
        return None
    return (f"its permissions are for {_written_for(text)}, this run is "
            f"{_written_for(policy)}")


def _grants(policy: str, enclaves) -> dict:
    """``{enclave name: its XML}`` of the policy's ``enclaves`` (comments aside)."""
    import xml.etree.ElementTree as ET
    out = {}
    for e in ET.fromstring(policy).iter("enclave"):
        name = e.get("path", "").rsplit("/", 1)[-1]
        if name in enclaves:
            out[name] = ET.tostring(e)
    return out


def _written_for(policy: str) -> str:
    for ln in policy.splitlines():
        if "written for: " in ln:
            return ln.split("written for: ", 1)[1].split(";", 1)[0].rstrip(" ->")
    return "another mode"


#: The files each enclave of a keystore must hold.
ENCLAVE_FILES = ("cert.pem", "key.pem", "identity_ca.cert.pem", "permissions_ca.cert.pem",
                 "governance.p7s", "permissions.p7s")


def check_keystore(root, namespace: str = "/", enclaves=BRINGUP_ENCLAVES) -> list:
    """Return what the keystore ``root`` lacks for ``enclaves`` ([] if nothing)."""
    root = Path(root)
    missing = []
    for name in enclaves:
        d = root / "enclaves" / enclave_path(name, namespace).strip("/")
        missing += [str(d / f) for f in ENCLAVE_FILES if not (d / f).is_file()]
    return missing


def security_env(root, env=None, enforce: bool = True) -> dict:
    """Return ``env`` (default: this process's) with SROS2 enforcing the keystore ``root``.

    ``enforce`` False names the keystore but leaves security off
    (``ROS_SECURITY_ENABLE=false``): nodes then run in their enclaves'
    names without DDS security, which is how the tests here check who runs
    in which enclave on a middleware that cannot enforce it.
    """
    env = dict(os.environ if env is None else env)
    env.update(ROS_SECURITY_KEYSTORE=str(Path(root).absolute()),
               ROS_SECURITY_ENABLE="true" if enforce else "false",
               ROS_SECURITY_STRATEGY="Enforce")
    return env


class Security(NamedTuple):
    """How a bring-up puts its processes into a keystore's enclaves."""

    keystore: str       # the keystore's root folder
    namespace: str      # the robot's namespace ("/" for none)
    enforce: bool = True

    def env(self, env=None) -> dict:
        """Return the environment of a process that runs in one of the enclaves."""
        return security_env(self.keystore, env, self.enforce)

    def enclave(self, name: str) -> str:
        """Return the enclave path of principal ``name`` (its ``--enclave`` argument)."""
        return enclave_path(name, self.namespace)


def env_security_problem(env=None, timeout: float = 30.0) -> str | None:
    """Say why the environment's route into DDS security cannot work here, or None.

    ``ROS_SECURITY_ENABLE=true`` with ``ROS_SECURITY_KEYSTORE`` (sros2's route,
    and the ``use:`` line ``twomr security keystore`` prints) asks every node
    for security. Where the middleware has none, rclpy would fail each node
    with a traceback; this tries one node in an enclave of that keystore first
    (a process of its own) and returns the one line to refuse with.
    """
    env = os.environ if env is None else env
    if env.get("ROS_SECURITY_ENABLE", "").strip().lower() != "true":
        return None
    root = env.get("ROS_SECURITY_KEYSTORE", "").strip()
    if not root:
        return ("ROS_SECURITY_ENABLE=true but ROS_SECURITY_KEYSTORE is not set: point it at "
                "a keystore (twomr security keystore --out DIR), or unset ROS_SECURITY_ENABLE")
    enclaves = sorted(p.parent for p in Path(root, "enclaves").rglob("cert.pem"))
    if not enclaves:
        return (f"ROS_SECURITY_KEYSTORE={root}: no enclave in it (expected "
                "enclaves/<enclave>/cert.pem): write one with twomr security keystore")
    enclave = "/" + str(enclaves[0].relative_to(Path(root, "enclaves")))
    works, said = _probe(dict(env), enclave, timeout)
    if works:
        return None
    if NO_SECURITY in said:
        return ("ROS_SECURITY_ENABLE=true asks for DDS security, but "
                + no_security_advice("nothing was started"))
    return f"ROS_SECURITY_ENABLE=true, but a node cannot join with this keystore: {said}"


def _probe(env: dict, enclave: str, timeout: float) -> tuple:
    """Start one node in ``enclave`` in a process of its own: ``(works, what it said)``.

    What it said: the middleware's line with an error in it, else its last one.
    """
    code = ("import rclpy\n"
            f"rclpy.init(args=['--ros-args', '--enclave', {enclave!r}])\n"
            "rclpy.create_node('twomr_security_probe').destroy_node()\n"
            "rclpy.shutdown()\n")
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                       text=True, timeout=timeout)
    lines = r.stderr.strip().splitlines() or [""]
    return r.returncode == 0, next((ln for ln in lines if "rror" in ln), lines[-1])


def middleware_security(root, enclave: str, timeout: float = 30.0) -> tuple:
    """Try one node in ``enclave`` of the keystore ``root``: ``(works, what it said)``.

    A node in a process of its own (the probe's failure cannot touch the
    caller's rclpy), with the keystore enforced; False with the middleware's
    own words when it refused (e.g. a Fast DDS built without security).
    """
    return _probe(security_env(root), enclave, timeout)
