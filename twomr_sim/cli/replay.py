"""``twomr replay``: publish a bag's messages with their original timing."""

from __future__ import annotations

from ..bags.bag_source import BagDamaged, BagError
from . import common

NAME = "replay"
#: It starts rclpy: the environment is checked first (twomr_control.contracts.environment).
USES_ROS = True
HELP = "publish a bag's messages with their original timing"
DESCRIPTION = ("Publish the messages of a bag (mcap or sqlite3) on their topics with their "
               "recorded timing and types.  Ctrl-C stops it cleanly.")


def add_arguments(parser) -> None:
    """Declare ``twomr replay``'s options."""
    parser.add_argument("bag", metavar="BAG")
    common.add_salvage(parser)
    parser.add_argument("--rate", type=common.positive("", 1000.0), default=1.0,
                        help="speed factor (default: 1)")
    parser.add_argument("--loop", action="store_true", help="start again at the end")
    parser.add_argument("--topics", nargs="+", metavar="TOPIC", help="only these topics")
    common.add_namespace(parser, "only this robot's topics (and global ones such as /clock), "
                         "for a bag that holds several robots")
    parser.add_argument("--remap", action="append", metavar="OLD:=NEW",
                        help="publish topic OLD as NEW (repeatable)")
    parser.add_argument("--start", type=common.number(float, 0.0, common.MAX_DURATION,
                                                      unit="s"),
                        help="start this many seconds into the bag")
    parser.add_argument("--end", type=common.number(float, 0.0, common.MAX_DURATION,
                                                    low_open=True, unit="s"),
                        help="stop this many seconds into the bag")
    parser.add_argument("--clock", action="store_true",
                        help="publish /clock from the bag's time (for use_sim_time nodes)")
    parser.add_argument("--wait", type=common.number(float, 0.0, 600.0, unit="s"), default=2.0,
                        help="seconds to wait for subscribers before starting (default: 2)")


def run(args) -> int:
    """Check the window, then publish."""
    from ..ros.replay import replay_bag
    common.existing_path(args.bag, "bag")
    if args.start is not None and args.end is not None and not args.end > args.start:
        raise common.UsageError(f"--start {args.start:g} --end {args.end:g}: expected an "
                                "end after the start")
    try:
        sent, topics, signal_name, verified = replay_bag(
            args.bag, args.topics, args.remap or (), args.namespace, rate=args.rate,
            loop=args.loop, start=args.start, end=args.end, clock=args.clock, wait=args.wait)
    except BagDamaged:
        raise                             # exit 1: nothing of it was published
    except (BagError, ValueError) as exc:
        raise common.UsageError(str(exc)) from None
    except OverflowError as exc:       # a corrupted record's length or time
        raise common.UsageError(f"{args.bag}: corrupted ({exc})") from None
    print(f"replay: {sent} messages from {args.bag} on " + ", ".join(topics)
          + (f" (stopped by {signal_name})" if signal_name else ""))
    if args.salvage:
        print(f"replay: {verified}")
    return common.signal_status(signal_name)
