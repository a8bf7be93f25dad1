"""The test session's own safety net: processes a test leaves without a parent."""

import subprocess
import time

from ros_helpers import orphans_of_this_session, stop_processes


def test_an_orphaned_process_is_found_and_stopped_by_escalation():
    # a shell that starts a child ignoring SIGINT and SIGTERM, and exits at once
    subprocess.run(["sh", "-c", "sh -c 'trap \"\" INT TERM; exec sleep 60' >/dev/null 2>&1 &"],
                   check=True)
    end = time.monotonic() + 5.0
    found = {}
    while not found and time.monotonic() < end:
        # the sleep itself: after the exec, so the ignored signals are in force
        found = {p: a for p, a in orphans_of_this_session().items()
                 if a.startswith("sleep 60")}
        time.sleep(0.05)
    assert found, "the orphaned shell was not found"
    assert stop_processes(list(found), grace=0.5) == list(found)   # it needed SIGKILL
    assert not any("sleep 60" in a for a in orphans_of_this_session().values())


def test_a_child_of_the_session_is_not_an_orphan():
    p = subprocess.Popen(["sleep", "30"])
    try:
        time.sleep(0.1)
        assert p.pid not in orphans_of_this_session()
    finally:
        p.kill()
        p.wait()
