"""The least-privilege SROS2 policy of the package's nodes, written from the interface table.

Pure module (standard library only).  sros2's policy format (``policy``
version 0.2.0: one ``enclave`` per principal (the three nodes, the managed
controller, bring-up's supervisor and recorder, check-driver), one ``profile`` in it, with
``topics publish/subscribe`` and ``services reply/request`` lists of fully
qualified ROS names) is what ``ros2 security create_permission`` and
``twomr security`` turn into DDS permissions (topics as ``rt/...``, services as
``rq/...Request`` / ``rr/...Reply``).  Every name comes from
:func:`twomr_control.contracts.interfaces.node_interfaces`, the single list of what each
node creates; nothing is listed here by hand (security.md).
"""

from __future__ import annotations

from xml.sax.saxutils import escape, quoteattr

from .interfaces import PRINCIPALS, node_interfaces
from .modes import EVERY_MODE, describe_mode

__all__ = ["DOMAINS", "POLICY_VERSION", "dds_topics", "enclave_path", "governance_xml",
           "permissions_xml", "policy_xml"]

#: The sros2 policy schema version written.
POLICY_VERSION = "0.2.0"

#: DDS domain ids the governance and permissions cover (ROS 2's valid range) [-].
DOMAINS = (0, 232)
#: The topic every rmw publishes and reads for the ROS graph (no ROS name of its own).
GRAPH_TOPIC = "ros_discovery_info"

#: (XML element, attribute) for each kind of node_interfaces.
_KINDS = (("topics", "publish"), ("topics", "subscribe"), ("services", "reply"),
          ("services", "request"))


def enclave_path(enclave: str, namespace: str = "/") -> str:
    """Return the path of ``enclave`` in ``namespace``: ``/twomr[/ns]/enclave``.

    ``enclave`` is a :data:`~twomr_control.contracts.interfaces.PRINCIPALS` enclave name.
    """
    ns = namespace.strip("/")
    return "/twomr/" + (f"{ns}/" if ns else "") + enclave


def policy_xml(namespace: str = "/", commands_topic: str = "wheel_voltages",
               mode=EVERY_MODE, written_for: str = "") -> str:
    """Return the policy file of every principal in ``namespace`` (sros2's XML).

    ``commands_topic`` is the voltages' topic (controller_node's and
    plant_node's parameter of that name), ``mode`` the run's
    (:func:`~twomr_control.contracts.modes.graph_mode`; default: the union
    of every mode); each principal may publish, subscribe, offer and call
    exactly what :func:`~twomr_control.contracts.interfaces.node_interfaces`
    lists for it in that mode.  ``written_for`` (the params files, say) goes
    into the header comment beside the mode.
    """
    ns = "/" + namespace.strip("/")
    table = node_interfaces(ns, commands_topic, mode)
    said = describe_mode(mode) + (f"; params {written_for}" if written_for else "")
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             "<!-- twomr's least-privilege SROS2 policy, written by twomr security policy from "
             "twomr_control/contracts/interfaces.py (twomr_msgs_docs/security.md) -->",
             f"<!-- written for: {escape(said)} -->",
             f"<policy version={quoteattr(POLICY_VERSION)}>", "  <enclaves>"]
    for p in PRINCIPALS:
        lines += [f"    <enclave path={quoteattr(enclave_path(p.enclave, ns))}>",
                  "      <profiles>",
                  f"        <profile ns={quoteattr(ns)} node={quoteattr(p.node)}>"]
        for element, kind in _KINDS:
            names = sorted(table[p.enclave][kind])
            if not names:
                continue
            item = element[:-1]
            lines.append(f'          <{element} {kind}="ALLOW">')
            lines += [f"            <{item}>{escape(n)}</{item}>" for n in names]
            lines.append(f"          </{element}>")
        lines += ["        </profile>", "      </profiles>", "    </enclave>"]
    lines += ["  </enclaves>", "</policy>"]
    return "\n".join(lines) + "\n"


def dds_topics(table: dict) -> tuple:
    """Return ``(publish, subscribe)``: one node's DDS topic names from its ``table``.

    ``table`` is one node's entry of
    :func:`~twomr_control.contracts.interfaces.node_interfaces`.  ROS topics become
    ``rt<name>``; a service the node offers is a subscription to
    ``rq<name>Request`` and a publication of ``rr<name>Reply`` (a service it
    calls, the reverse); every node also publishes and reads the rmw's graph
    topic ``rt/ros_discovery_info``.
    """
    pub = {"rt" + n for n in table["publish"]} | {"rr" + n + "Reply" for n in table["reply"]}
    pub |= {"rq" + n + "Request" for n in table["request"]}
    sub = {"rt" + n for n in table["subscribe"]}
    sub |= {"rq" + n + "Request" for n in table["reply"]}
    sub |= {"rr" + n + "Reply" for n in table["request"]}
    graph = "rt/" + GRAPH_TOPIC
    return sorted(pub | {graph}), sorted(sub | {graph})


def _domains(indent: str) -> list:
    return [f"{indent}<domains>", f"{indent}  <id_range><min>{DOMAINS[0]}</min>"
            f"<max>{DOMAINS[1]}</max></id_range>", f"{indent}</domains>"]


def governance_xml() -> str:
    """Return the governance document (OMG DDS Security): authenticated, encrypted, enforced.

    Unauthenticated participants are refused, joining is access-controlled,
    discovery and liveliness are encrypted, and every topic's reads and
    writes are checked against the permissions and its data encrypted.
    """
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             '<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" '
             'xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/'
             'omg_shared_ca_governance.xsd">', "  <domain_access_rules>", "    <domain_rule>",
             *_domains("      "),
             "      <allow_unauthenticated_participants>false"
             "</allow_unauthenticated_participants>",
             "      <enable_join_access_control>true</enable_join_access_control>",
             "      <discovery_protection_kind>ENCRYPT</discovery_protection_kind>",
             "      <liveliness_protection_kind>ENCRYPT</liveliness_protection_kind>",
             "      <rtps_protection_kind>SIGN</rtps_protection_kind>",
             "      <topic_access_rules>", "        <topic_rule>",
             "          <topic_expression>*</topic_expression>",
             "          <enable_discovery_protection>true</enable_discovery_protection>",
             "          <enable_liveliness_protection>true</enable_liveliness_protection>",
             "          <enable_read_access_control>true</enable_read_access_control>",
             "          <enable_write_access_control>true</enable_write_access_control>",
             "          <metadata_protection_kind>ENCRYPT</metadata_protection_kind>",
             "          <data_protection_kind>ENCRYPT</data_protection_kind>",
             "        </topic_rule>", "      </topic_access_rules>", "    </domain_rule>",
             "  </domain_access_rules>", "</dds>"]
    return "\n".join(lines) + "\n"


def permissions_xml(enclave: str, subject: str, table: dict, not_before: str,
                    not_after: str) -> str:
    """Return one enclave's permissions document (OMG DDS Security), default DENY.

    ``subject`` is its certificate's subject (``CN=<enclave>``), ``table``
    the node's entry of :func:`~twomr_control.contracts.interfaces.node_interfaces`,
    ``not_before`` / ``not_after`` the grant's validity (``YYYY-MM-DDTHH:MM:SS``).
    """
    pub, sub = dds_topics(table)
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             '<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" '
             'xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/'
             'omg_shared_ca_permissions.xsd">', "  <permissions>",
             f"    <grant name={quoteattr(enclave)}>",
             f"      <subject_name>{escape(subject)}</subject_name>",
             f"      <validity><not_before>{not_before}</not_before>"
             f"<not_after>{not_after}</not_after></validity>", "      <allow_rule>",
             *_domains("        ")]
    for element, names in (("publish", pub), ("subscribe", sub)):
        lines += [f"        <{element}>", "          <topics>",
                  *[f"            <topic>{escape(n)}</topic>" for n in names],
                  "          </topics>", f"        </{element}>"]
    lines += ["      </allow_rule>", "      <default>DENY</default>", "    </grant>",
              "  </permissions>", "</dds>"]
    return "\n".join(lines) + "\n"
