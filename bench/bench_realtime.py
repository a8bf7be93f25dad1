"""Benchmark: the three nodes in real time, plant at 200 Hz and at 1 kHz.

``twomr bringup`` (real time, not lockstep) runs the paper U-turn for
``--seconds``; this process listens to ``/odom``, the controller's ``~/u``
(published with each wheel-voltage message) and ``/diagnostics`` and reports,
over the window after start-up: the achieved step rate, the plant's period
jitter (p99 of ``|stamp interval - period|``, the stamps being the wall-clock
times of the plant's ticks), the intervals longer than 1.5 periods, the
plant's own deadline-miss count (a tick more than half a period late, from its
/diagnostics), the controller's answer time (odometry received here to its
``~/u`` received here) and the CPU share of each node.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

BENCH = Path(__file__).resolve().parent
ROOT = BENCH.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(BENCH))
BIN = Path(sys.executable).parent
import waiting  # noqa: E402  (bench/, on the path above)

TICK = os.sysconf("SC_CLK_TCK")


def _children(pid: int) -> dict:
    """``{name: pid}`` of the node processes bring-up started (from /proc)."""
    out = {}
    for task in Path(f"/proc/{pid}/task").iterdir():
        for child in (task / "children").read_text().split():
            cmd = Path(f"/proc/{child}/cmdline").read_bytes().split(b"\0")
            for name in ("plant_node", "controller_node", "trajectory_node"):
                if any(part.endswith(name.encode()) for part in cmd):
                    out[name] = int(child)
    return out


def _cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICK      # utime + stime


#: (label, plant step_period [s], extra bring-up -p overrides, extra environment)
CASES = [("200 Hz", 0.005, [], {}),
         ("1 kHz", 0.001, [], {}),
         ("1 kHz, no state topics, TWOMR_JIT=1", 0.001,
          ["controller_node.publish_state:=false"], {"TWOMR_JIT": "1"})]


def run_case(step_period: float, seconds: float, settle: float = 3.0, extra=(),
             env=None) -> dict:
    """One real-time bring-up with the plant at ``step_period`` [s]; the figures."""
    from diagnostic_msgs.msg import DiagnosticArray
    from nav_msgs.msg import Odometry
    from rclpy.executors import SingleThreadedExecutor
    from geometry_msgs.msg import Vector3Stamped

    from twomr_sim.ros.session import private_node
    total = settle + seconds + 1.0
    bringup = subprocess.Popen(
        [str(BIN / "twomr"), "bringup", "--params", str(ROOT / "config" / "paper_uturn.yaml"),
         "--duration", f"{total + 2.0:g}",
         "-p", f"trajectory_node.duration:={total + 2.0:.1f}",
         "-p", f"plant_node.step_period:={step_period}",
         *(a for p in extra for a in ("-p", p))],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
        env=dict(os.environ, **(env or {})))
    odom, volts, misses = [], [], [0]
    clock = time.perf_counter
    try:
        with private_node("bench_realtime_listener") as (ctx, node):
            ex = SingleThreadedExecutor(context=ctx)
            ex.add_node(node)

            def on_odom(m):
                odom.append((clock(), m.header.stamp.sec + m.header.stamp.nanosec * 1e-9))

            def on_diag(m):
                for st in m.status:
                    if "plant_node" in st.name:
                        for kv in st.values:
                            if kv.key == "deadline_misses":
                                misses[0] = int(kv.value)

            node.create_subscription(Odometry, "/odom", on_odom, 50)
            # the controller's ~/u (published with each voltage message): a reader of
            # /wheel_voltages itself would be a second plant, which bring-up refuses
            node.create_subscription(Vector3Stamped, "/controller_node/u",
                                     lambda m: volts.append(clock()), 50)
            node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 10)
            end = time.monotonic() + 60.0
            while not odom and time.monotonic() < end and bringup.poll() is None:
                ex.spin_once(timeout_sec=0.05)
            start = time.monotonic()
            while time.monotonic() - start < settle:
                ex.spin_once(timeout_sec=0.05)
            if bringup.poll() is not None:
                raise RuntimeError("twomr bringup ended early: " + bringup.stderr.read()[-2000:])
            pids = _children(bringup.pid)
            cpu0 = {k: _cpu_s(p) for k, p in pids.items()}
            misses0, w0, i0 = misses[0], clock(), len(odom)
            while clock() - w0 < seconds:
                ex.spin_once(timeout_sec=0.05)
            w1, i1 = clock(), len(odom)
            cpu = {k: (_cpu_s(p) - cpu0[k]) / (w1 - w0) for k, p in pids.items()}
            for _ in range(30):                        # the last diagnostics (1 s period)
                ex.spin_once(timeout_sec=0.05)
    finally:
        waiting.stop([bringup])
    window = odom[i0:i1]
    if len(window) < 10:
        raise RuntimeError("no odometry in the window: " + bringup.stderr.read()[-2000:])
    stamps = [s for _, s in window]
    intervals = [b - a for a, b in zip(stamps, stamps[1:])]
    jitter = sorted(abs(d - step_period) for d in intervals)
    rx_lo, rx_hi = window[0][0], window[-1][0]
    answers = []
    j = 0
    rx = [r for r, _ in odom]
    for v in volts:
        if not rx_lo <= v <= rx_hi:
            continue
        while j + 1 < len(rx) and rx[j + 1] <= v:
            j += 1
        answers.append(v - rx[j])
    answers.sort()
    return {"step_period": step_period, "seconds": w1 - w0,
            "rate": (len(window) - 1) / (stamps[-1] - stamps[0]),
            "jitter_p99_s": jitter[int(0.99 * (len(jitter) - 1))],
            "jitter_max_s": jitter[-1],
            "long_intervals": sum(d > 1.5 * step_period for d in intervals),
            "plant_deadline_misses": misses[0] - misses0,
            "answer_p50_s": answers[len(answers) // 2] if answers else float("nan"),
            "answer_p99_s": answers[int(0.99 * (len(answers) - 1))] if answers else float("nan"),
            "steps": len(window), "cpu": cpu}


def measure(seconds: float = 60.0, first_only: bool = False) -> dict:
    """Every case of :data:`CASES` (or the first); return a bench/run_all.py section."""
    import importlib.util
    cases = [c for c in CASES[:1 if first_only else None]
             if "TWOMR_JIT" not in c[3] or importlib.util.find_spec("numba")]
    rows = []
    for label, period, extra, env in cases:
        rows.append(dict(run_case(period, seconds, extra=extra, env=env), label=label))
    table = [["case", "rate [1/s]", "period jitter p99 / max [ms]",
              "intervals > 1.5 T", "plant deadline misses", "controller answer p50 / p99 [ms]",
              "CPU plant / controller / trajectory [%]"]]
    for r in rows:
        cpu = r["cpu"]
        answer = ("n/a (no ~/u)" if r["answer_p50_s"] != r["answer_p50_s"] else
                  f"{r['answer_p50_s'] * 1e3:.2f} / {r['answer_p99_s'] * 1e3:.2f}")
        table.append([r["label"],
                      f"{r['rate']:.1f}",
                      f"{r['jitter_p99_s'] * 1e3:.2f} / {r['jitter_max_s'] * 1e3:.2f}",
                      f"{r['long_intervals']} of {r['steps']}", str(r["plant_deadline_misses"]),
                      answer,
                      " / ".join(f"{100 * cpu.get(k, float('nan')):.0f}"
                                 for k in ("plant_node", "controller_node", "trajectory_node"))])
    goals = []
    for r in rows:
        hz = 1 / r["step_period"]
        goals.append({"goal": f"{r['label']}: rate within 1 % of nominal",
                      "value": f"{r['rate']:.1f} /s", "met": abs(r["rate"] - hz) <= 0.01 * hz})
        share = r["plant_deadline_misses"] / r["steps"]
        goals.append({"goal": f"{r['label']}: deadline misses <= 0.1 % of ticks",
                      "value": f"{r['plant_deadline_misses']} ({100 * share:.2f} %)",
                      "met": share <= 0.001})
    notes = [f"twomr bringup in real time (paper U-turn, controller in event mode: one answer "
             f"per odometry), {rows[0]['seconds']:.0f} s after 3 s of settling; "
             "no project goal is set here: the goals above are this bench's own"]
    return {"title": "Real-time mode: plant and controller at 200 Hz and 1 kHz",
            "table": table, "goals": goals, "notes": notes, "raw": rows}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="measured window [s]")
    args = ap.parse_args(argv)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    os.environ.setdefault("ROS_DOMAIN_ID", "80")
    from sections import print_section
    print_section(measure(args.seconds))
    return 0


if __name__ == "__main__":
    sys.exit(main())
