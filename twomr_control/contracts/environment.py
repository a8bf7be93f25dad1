"""What the ROS 2 middleware needs from the environment, checked before it starts.

Pure module (standard library).  Without these checks rclpy and Fast DDS
answer with a traceback or a screen of RTPS errors; here each is one line
that says what to set.
"""

from __future__ import annotations

import os

#: Largest ROS_DOMAIN_ID whose DDS ports fit under 65535 with the default port base
#: (Fast DDS: port = 7400 + 250 * domain + offset) [-].
MAX_DOMAIN_ID = 232
#: Domain ids that fit on every OS without clashing with ephemeral ports [-].
SAFE_DOMAIN_IDS = 101


def ros_env_problem(env=None) -> str | None:
    """Say what is wrong with ``env`` (default ``os.environ``) for rclpy, or None.

    Checks ``ROS_DOMAIN_ID`` (an integer 0 to :data:`MAX_DOMAIN_ID`) and that
    ROS 2 has a log folder (``ROS_LOG_DIR``, ``ROS_HOME`` or ``HOME``).
    """
    env = os.environ if env is None else env
    domain = env.get("ROS_DOMAIN_ID", "").strip()
    if domain:
        if not domain.isdigit() or int(domain) > MAX_DOMAIN_ID:
            return (f"ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']!r}: expected an integer from 0 to "
                    f"{MAX_DOMAIN_ID} (0 to {SAFE_DOMAIN_IDS} on every OS); set another one, "
                    "or unset it for 0")
    if not any(env.get(k) for k in ("ROS_LOG_DIR", "ROS_HOME", "HOME")):
        return ("no folder for the ROS 2 logs: HOME is not set (ROS 2 writes to "
                "$ROS_LOG_DIR, else $ROS_HOME/log, else ~/.ros/log): set HOME or ROS_LOG_DIR")
    return None


#: What the PyPI Fast DDS (built without DDS security) says when a node is given an enclave.
NO_SECURITY = "doesn't have the security libraries"


def no_security_advice(outcome: str) -> str:
    """Say that this middleware has no DDS security, and what to do.

    ``outcome``: what was (not) started, the line's end.
    """
    return ("this middleware has none (Fast DDS: \"This Fast DDS version doesn't have the "
            "security libraries\"): unset ROS_SECURITY_ENABLE to run unsecured on a network "
            f"you trust, or run on a ROS install whose middleware has security; {outcome}")


__all__ = ["MAX_DOMAIN_ID", "NO_SECURITY", "SAFE_DOMAIN_IDS", "no_security_advice",
           "ros_env_problem"]
