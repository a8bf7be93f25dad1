"""The least-privilege SROS2 policy of the three nodes, written from the interface table.

Pure module (standard library only).  sros2's policy format (``policy``
version 0.2.0: one ``enclave`` per node, one ``profile`` per node in it, with
``topics publish/subscribe`` and ``services reply/request`` lists of fully
qualified ROS names) is what ``ros2 security create_permission`` and
``twomr security`` turn into DDS permissions (topics as ``rt/...``, services as
``rq/...Request`` / ``rr/...Reply``).  Every name comes from
:func:`twomr_control.interfaces.node_interfaces`, the single list of what each
node creates; nothing is listed here by hand (security.md).
"""

from __future__ import annotations

from xml.sax.saxutils import escape, quoteattr

from .interfaces import NODES, node_interfaces

__all__ = ["POLICY_VERSION", "enclave_path", "policy_xml"]

#: The sros2 policy schema version written.
POLICY_VERSION = "0.2.0"

#: (XML element, attribute) for each kind of node_interfaces.
_KINDS = (("topics", "publish"), ("topics", "subscribe"), ("services", "reply"),
          ("services", "request"))


def enclave_path(node: str, namespace: str = "/") -> str:
    """Return the enclave of ``node`` in ``namespace``: ``/twomr[/ns]/node``."""
    ns = namespace.strip("/")
    return "/twomr/" + (f"{ns}/" if ns else "") + node


def policy_xml(namespace: str = "/", commands_topic: str = "wheel_voltages") -> str:
    """Return the policy file of the three nodes in ``namespace`` (sros2's XML).

    ``commands_topic`` is the voltages' topic (controller_node's and
    plant_node's parameter of that name); each node may publish, subscribe,
    offer and call exactly what :func:`~twomr_control.interfaces.node_interfaces`
    lists for it.
    """
    ns = "/" + namespace.strip("/")
    table = node_interfaces(ns, commands_topic)
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             "<!-- twomr's least-privilege SROS2 policy, written by twomr security policy from "
             "twomr_control/interfaces.py (twomr_msgs_docs/security.md) -->",
             f"<policy version={quoteattr(POLICY_VERSION)}>", "  <enclaves>"]
    for node in NODES:
        lines += [f"    <enclave path={quoteattr(enclave_path(node, ns))}>", "      <profiles>",
                  f"        <profile ns={quoteattr(ns)} node={quoteattr(node)}>"]
        for element, kind in _KINDS:
            names = sorted(table[node][kind])
            if not names:
                continue
            item = element[:-1]
            lines.append(f'          <{element} {kind}="ALLOW">')
            lines += [f"            <{item}>{escape(n)}</{item}>" for n in names]
            lines.append(f"          </{element}>")
        lines += ["        </profile>", "      </profiles>", "    </enclave>"]
    lines += ["  </enclaves>", "</policy>"]
    return "\n".join(lines) + "\n"
