"""The `main()` every TSR node executable shares: init, build the node, spin, stop cleanly."""
from __future__ import annotations

import sys
from typing import Callable


def spin_node(make_node: Callable, program: str, refused: tuple[type[Exception], ...] = (ValueError,),
              argv=None, on_stop: Callable | None = None) -> int:
    """Run one node on a SingleThreadedExecutor until SIGINT/SIGTERM; exit code 2 if the node
    refuses its parameters (the reason goes to stderr)."""
    import os

    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")  # before rclpy loads the RMW
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    rclpy.init(args=sys.argv if argv is None else argv)
    try:
        node = make_node()
    except refused as exc:
        print(f"{program}: refused parameters: {exc}", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if on_stop is not None:
            on_stop(node)
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0
