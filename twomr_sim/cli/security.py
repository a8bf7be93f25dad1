"""``twomr security policy|keystore``: the least-privilege SROS2 policy and keystore.

Also :func:`check_secure`, which ``twomr bringup --secure`` and ``twomr
check-driver --secure`` call before they start anything.
"""

from __future__ import annotations

from typing import NamedTuple

from twomr_control.contracts.modes import describe_mode
from twomr_control.contracts.security_policy import enclave_path, policy_xml

from . import common, outputs

NAME = "security"
HELP = "write the package's least-privilege SROS2 policy, or a keystore for it"
DESCRIPTION = (
    "policy: write the SROS2 policy (sros2's policy XML, version 0.2.0) that lets each of "
    "plant_node, trajectory_node, controller_node, managed_controller_node, twomr "
    "bringup's supervisor and recorder (twomr_bringup) and twomr check-driver "
    "(twomr_check_driver) publish, subscribe, serve and call exactly "
    "the topics and services it uses in the run it is written for: the params files' "
    "settings (measurement, publish_tf, commands_topic, ...), --namespace, and the "
    "bring-up's --lockstep and --record, written from the interface table "
    "(twomr_control/contracts/interfaces.py); the file's header and the command's last "
    "line say that mode. "
    "Feed it to `ros2 security create_permission` on a ROS install with security "
    "(twomr_msgs_docs/security.md). Prints to stdout unless --out is given. "
    "keystore: write a keystore in sros2's layout into the new folder --out (what ros2 "
    "security create_keystore and create_enclave make): one P-256 CA for identities and "
    "permissions, one certificate and key per enclave (/twomr[/NS]/NAME), the "
    "governance and each enclave's permissions (from the same policy) signed as detached "
    "S/MIME, and the policy itself (policy.xml: twomr bringup --secure refuses a run of "
    "another mode); needs the cryptography package (requirements/optional.txt).")


def add_arguments(parser) -> None:
    """Declare ``twomr security``'s options."""
    parser.add_argument("action", choices=("policy", "keystore"),
                        help="what to write: policy (the permissions' source) or keystore "
                        "(a folder: --out)")
    common.add_params(parser, what="params file (its commands_topic names the voltages)")
    common.add_overrides(parser, example="controller_node.commands_topic:=/wheels/commands")
    common.add_namespace(parser, "the robot's namespace, e.g. /robot1 (default: none)")
    parser.add_argument("--lockstep", action="store_true",
                        help="for twomr bringup --lockstep (the plant publishes /clock, the "
                        "controller and trajectory read it); default: real time")
    parser.add_argument("--record", action="store_true",
                        help="for twomr bringup --record (its recorder reads every topic and "
                        "un-pauses the nodes through their set_parameters); default: not "
                        "recording")
    parser.add_argument("--out", type=common.non_empty, metavar="PATH",
                        help="policy: write it to this new file instead of stdout; keystore: "
                        "the new folder (required); refused if it exists unless --force")
    parser.add_argument("--force", action="store_true", help="replace an existing --out")


class Written(NamedTuple):
    """What a policy is written for: the run's mode and how it is said."""

    namespace: str
    commands_topic: str
    mode: frozenset
    params: str          #: the params files, as the header names them

    def policy(self) -> str:
        """Return the policy XML (:func:`policy_xml`) of this run."""
        return policy_xml(self.namespace, self.commands_topic, self.mode, self.params)

    def said(self) -> str:
        """Say the mode in a line's end: ``lockstep, recording, measurement odom``."""
        return describe_mode(self.mode)


def written_for(files, overrides, namespace, lockstep: bool, record: bool) -> Written:
    """Validate the params as the bring-up would run them; return what to write the policy for."""
    from ..system.plan import plan, run_mode
    ns = namespace or "/"
    p = plan(files, lockstep, extra=overrides, namespace=ns.rstrip("/") if ns != "/" else "")
    topic = p.scenario.controller["commands_topic"]
    if p.scenario.plant["commands_topic"] != topic:
        raise common.UsageError(
            f"controller_node.commands_topic {topic!r} and plant_node.commands_topic "
            f"{p.scenario.plant['commands_topic']!r} differ: the voltages would not reach the "
            "plant; set both to the same topic")
    return Written(ns, topic, run_mode(p, record), common.params_label(files or ()))


def run(args) -> int:
    """Check the params (and the output), then write the policy."""
    files = common.params_of(args)
    w = written_for(files, common.overrides_of(args), args.namespace, args.lockstep,
                    args.record)
    if args.action == "keystore":
        return _keystore(args, files, w)
    out = common.text_out(args, files or ())
    if out is None:
        common.write_text_out(None, w.policy(), args.force)
    else:
        common.staged_file(out, w.policy(), replace=args.force)
        print(f"wrote {out}: the policy for {w.said()}")
    return 0


def _keystore(args, files, w: Written) -> int:
    """Check the output and the library, then write the keystore through a staging folder."""
    from ..system import keystore
    if not args.out:
        raise common.UsageError("keystore needs --out FOLDER (a new folder for the keystore)")
    out = outputs.check_out(args.out, args.force, inputs=files or ())
    if not keystore.available():
        raise common.UsageError("keystore needs the cryptography package: .venv/bin/python -m "
                                "pip install cryptography (requirements/optional.txt), or use "
                                "ros2 security on a ROS install (security.md)")
    with outputs.staged_folder(out, replace=args.force) as tmp:
        names = keystore.write_keystore(tmp, w.namespace, w.commands_topic, w.mode,
                                        policy=w.policy())
        (tmp / "private").chmod(0o700)
    print(f"wrote {out}: enclaves {', '.join(names)}; for {w.said()}")
    print(f"use: ROS_SECURITY_KEYSTORE={out} ROS_SECURITY_ENABLE=true "
          "ROS_SECURITY_STRATEGY=Enforce, and --ros-args --enclave ENCLAVE per node")
    return 0


def check_secure(keystore: str, namespace: str, enclaves, run: Written | None = None):
    """Return the :class:`~twomr_sim.system.keystore.Security` of ``--secure KEYSTORE``.

    Refuses (:class:`~twomr_sim.cli.common.UsageError`, exit 2) unless the
    keystore has every one of ``enclaves`` (the principals a command runs in:
    interfaces.PRINCIPALS), its permissions for them are those of ``run``
    (what the command will start: :func:`written_for`) and the middleware
    enforces DDS security.
    """
    from ..system.keystore import (Security, check_keystore, middleware_security,
                                   policy_mismatch)
    common.existing_path(keystore, "folder")
    missing = check_keystore(keystore, namespace or "/", enclaves)
    if missing:
        raise common.UsageError(f"--secure {keystore}: no {missing[0]} ({len(missing)} files "
                                "missing): write the keystore with twomr security keystore "
                                "--out DIR" + (f" --namespace {namespace}" if namespace else ""))
    said = policy_mismatch(keystore, run.policy(), enclaves) if run is not None else None
    if said:
        raise common.UsageError(
            f"--secure {keystore}: {said}: write one for this run with twomr security "
            "keystore --out DIR and the same --params, -p, --namespace"
            + (", --lockstep" if "lockstep" in run.mode else "")
            + (", --record" if "record" in run.mode else ""))
    works, said = middleware_security(keystore, enclave_path(enclaves[0], namespace or "/"))
    if not works:
        raise common.UsageError(
            f"--secure: the middleware cannot enforce DDS security here ({said.strip()}); "
            "nothing was started. This needs a ROS install whose Fast DDS has security "
            "(twomr_msgs_docs/security.md)")
    return Security(keystore, namespace or "/")
