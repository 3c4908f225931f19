"""Entry of the TSR node executables: the lib/<package>/<exe> wrappers and the bin/ console scripts.

Only the standard library is loaded before SIGINT / SIGTERM are taken: importing a node module (and the
tsr_msgs_py package itself) takes 0.5-1 s, and a stop signal meanwhile must end it quietly (exit 0),
not with a KeyboardInterrupt traceback. The rest is tsr_msgs_py.node_main.launch (see docs/nodes.md).
"""
import signal
import sys

EXIT_STOPPED = 0  # a stop signal is a requested stop, also during start-up


_STOPPED: list[int] = []  # stop signals received during the start-up


def _interrupt(signum, frame):
    _STOPPED.append(signum)
    raise KeyboardInterrupt


def run(module: str, args=None) -> int:
    """module.main() as the executable; args: the command line after the program name."""
    try:
        for s in (signal.SIGINT, signal.SIGTERM):
            signal.signal(s, _interrupt)
        from tsr_msgs_py.node_main import launch

        return launch(module, args)
    except KeyboardInterrupt:
        return EXIT_STOPPED
    except Exception:
        # a stop signal inside an extension's import comes out as that package's ImportError (numpy:
        # "Error importing numpy ..."): it is still the requested stop, not a failure to report
        if _STOPPED:
            return EXIT_STOPPED
        raise


def plant_node() -> int:
    return run("tsr_plant.plant_node")


def controller_node() -> int:
    return run("tsr_controller.controller_node")


def planner_node() -> int:
    return run("tsr_planner.planner_node")


def recorder_node() -> int:
    return run("tsr_msgs_py.recorder_node")


def foxglove_bridge() -> int:
    return run("tsr_msgs_py.foxglove_bridge")


if __name__ == "__main__":  # python -m tsr_node_start MODULE [ARGS...]
    if len(sys.argv) < 2:
        print("usage: python -m tsr_node_start MODULE [ARGS...]", file=sys.stderr)
        sys.exit(2)
    sys.exit(run(sys.argv[1], sys.argv[2:]))
