"""The `main()` every TSR node executable shares: init, build the node, spin, stop cleanly.

Start-up never ends in a traceback (docs/nodes.md):
  exit 2    a refused parameter (range, type, choice), an unreadable or malformed params file or -p rule:
            one line on stderr, `<program>: refused parameters: <reason naming the parameter or file>`
  exit 0    stopped by SIGINT / SIGTERM, at any time: also while the node starts or its module is imported
Undeclared parameter names (from --params-file or -p) are ignored, as ROS does, with a warning naming them.
The installed executables start in tsr_node_start (stdlib only), which takes the stop signals before this
package and the slow node module (CasADi) are imported, then calls launch().
"""
from __future__ import annotations

import os
import re
import signal
import sys
import threading
import time
from typing import Callable

EXIT_REFUSED = 2
EXIT_STOPPED = 0  # a stop signal is a requested stop, also during start-up
_STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
STOP_GRACE_S = 2.0  # start-up: time the main thread has to unwind on a stop signal before the process exits
# phase: starting | spinning | stopping, or "main" (launch: the module's main() has the signals now)
_stop = {"phase": "starting", "received": []}


def _on_stop_signal(signum, _frame) -> None:
    _stop["received"].append(signum)
    if _stop["phase"] != "stopping":
        raise KeyboardInterrupt  # unwinds the start-up or the spin: exit 0, no traceback


def _watch_wakeups(read_fd: int) -> None:
    """Python runs signal handlers in the main thread only: if a DDS thread takes the signal while the main
    thread waits in a system call, nothing happens. Python's wakeup fd still gets the signal number, and a
    stop during start-up then ends the process quietly after STOP_GRACE_S."""
    while True:
        try:
            data = os.read(read_fd, 64)
        except OSError:
            data = b""
        if not data:  # _restore closed the write end
            os.close(read_fd)
            return
        if _stop["phase"] == "starting" and any(b in _STOP_SIGNALS for b in data):
            time.sleep(STOP_GRACE_S)
            if _stop["phase"] == "starting":
                os._exit(EXIT_STOPPED)


def _take_stop_signals() -> dict:
    """Route SIGINT / SIGTERM to _on_stop_signal and watch the wakeup fd (main thread only); returns what
    _restore puts back."""
    if threading.current_thread() is not threading.main_thread():
        return {}
    read_fd, write_fd = os.pipe()
    os.set_blocking(write_fd, False)
    previous = {"handlers": {s: signal.signal(s, _on_stop_signal) for s in _STOP_SIGNALS},
                "wakeup_fd": signal.set_wakeup_fd(write_fd), "write_fd": write_fd}
    threading.Thread(target=_watch_wakeups, args=(read_fd,), name="stop-signal-watch", daemon=True).start()
    return previous


def _restore(previous: dict) -> None:
    if not previous:
        return
    for s, handler in previous["handlers"].items():
        signal.signal(s, handler)
    signal.set_wakeup_fd(previous["wakeup_fd"])
    os.close(previous["write_fd"])


def refuse(program: str, reason: str) -> int:
    print(f"{program}: refused parameters: {reason}", file=sys.stderr, flush=True)
    return EXIT_REFUSED


def _ros_arguments(args) -> list[tuple[str, str | None]]:
    """(flag, value) of the --params-file and -p / --param options inside --ros-args sections."""
    found, in_ros, i = [], False, 1
    while i < len(args):
        a = args[i]
        if a == "--ros-args":
            in_ros = True
        elif a == "--":
            in_ros = False
        elif in_ros and a in ("--params-file", "-p", "--param"):
            found.append((a, args[i + 1] if i + 1 < len(args) else None))
            i += 1
        i += 1
    return found


def arguments_problem(args) -> str | None:
    """Why a params file or a -p rule cannot be used (unreadable, malformed), or None."""
    import yaml

    for flag, value in _ros_arguments(args):
        if value is None:
            return f"{flag} needs a value"
        if flag != "--params-file":
            name, sep, text = value.partition(":=")
            if not sep or not name:
                return f"-p {value}: expected name:=value"
            try:
                yaml.safe_load(text)
            except yaml.YAMLError as exc:
                return f"{name}: value {text!r} is not valid YAML ({_yaml_reason(exc)})"
            continue
        try:
            with open(value, encoding="utf-8") as f:
                data = yaml.safe_load(f)
        except OSError as exc:
            return f"cannot read params file {value}: {exc.strerror or exc}"
        except (yaml.YAMLError, UnicodeDecodeError) as exc:
            return f"params file {value} is not valid YAML: {_yaml_reason(exc)}"
        if data is not None and not isinstance(data, dict):
            return f"params file {value}: expected a mapping 'node name: {{ros__parameters: {{...}}}}'"
    return None


def _yaml_reason(exc) -> str:
    mark, problem = getattr(exc, "problem_mark", None), getattr(exc, "problem", None)
    if mark is None or not problem:
        return _one_line(exc)
    return f"line {mark.line + 1}, column {mark.column + 1}: {problem}"


def _one_line(exc) -> str:
    text = " ".join(str(exc).split())
    return re.sub(r", at /\S+:\d+", "", text)  # rcl's source locations


def _init_rclpy(rclpy, args) -> None:
    """rclpy.init, holding back what rcl writes to stderr meanwhile: on failure rcl has printed its own
    "[ERROR] ... Failed to parse global arguments" line, and the caller reports one line instead."""
    import tempfile

    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as held:
        os.dup2(held.fileno(), 2)
        try:
            rclpy.init(args=args)
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        held.seek(0)
        text = held.read()
    if text:
        os.write(2, text)


def unknown_parameters(node) -> list[str]:
    """Overrides (params file, -p) naming no parameter the node declared; ROS ignores those."""
    overrides = getattr(node, "_parameter_overrides", {})
    return sorted(n for n in overrides if not node.has_parameter(n) and not n.startswith("qos_overrides."))


def spin_node(make_node: Callable, program: str, refused: tuple[type[Exception], ...] = (ValueError,),
              argv=None, on_stop: Callable | None = None, events: bool = False) -> int:
    """Run one node on a SingleThreadedExecutor (events: rclpy's EventsExecutor, ~2x the lockstep rate across
    processes; not for coroutine callbacks or MessageInfo subscriptions) until SIGINT/SIGTERM (exit 0). Exit 2 with one line on
    stderr if the node refuses its parameters (`refused` exceptions, rclpy's parameter exceptions) or a
    params file; exit 0, quietly, also if a stop signal comes before the node spins."""
    args = sys.argv if argv is None else argv
    _stop["phase"], _stop["received"] = "starting", []
    previous = _take_stop_signals()
    rclpy = None
    try:
        os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")  # before rclpy loads the RMW
        problem = arguments_problem(args)
        if problem:
            return refuse(program, problem)
        import rclpy
        from rclpy.exceptions import ParameterException
        from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

        from .params import ParameterRefused, non_default_overrides

        try:
            _init_rclpy(rclpy, args)
        except RuntimeError as exc:  # RCLError: an argument rcl could not parse
            return refuse(program, _one_line(exc).removeprefix("failed to initialize rcl: "))
        non_default_overrides.clear()
        try:
            node = make_node()
        except (ParameterRefused, ParameterException, *refused) as exc:
            if _stop["received"]:
                return EXIT_STOPPED
            reason = _one_line(exc)
            if not any(name in reason for name in non_default_overrides):  # e.g. "limits: min 0.5 > max 0.1"
                reason += " (set: " + ", ".join(f"{k}={v!r}" for k, v in non_default_overrides.items()) + ")"
            return refuse(program, reason)
        except BaseException:
            if _stop["received"]:  # a stop signal shuts the context down: node creation fails any way
                return EXIT_STOPPED
            raise
        unknown = unknown_parameters(node)
        if unknown:
            node.get_logger().warning(f"ignoring parameters this node does not declare: {', '.join(unknown)}")
        if events:
            from rclpy.experimental import EventsExecutor
            executor = EventsExecutor()
        else:
            executor = SingleThreadedExecutor()
        executor.add_node(node)
        _stop["phase"] = "spinning"  # from here a stop signal ends the spin: exit 0
        try:
            if events:  # its spin() is C++ throughout: Python's signal handler runs between these returns
                while rclpy.ok():
                    executor.spin_once(timeout_sec=0.1)
            else:
                executor.spin()
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        except RuntimeError:  # RCLError: rclpy's handler shut the context down under the executor
            if not _stop["received"]:
                raise
        finally:
            _stop["phase"] = "stopping"
            if on_stop is not None:
                on_stop(node)
            executor.shutdown()
            node.destroy_node()
        return EXIT_STOPPED
    except KeyboardInterrupt:
        return EXIT_STOPPED
    finally:
        _stop["phase"] = "stopping"
        if rclpy is not None:
            try:
                rclpy.try_shutdown()
            except RuntimeError:  # RCLError: rclpy's own signal handler shut the context down meanwhile
                pass
        _restore(previous)


def launch(module: str, args: list[str] | None = None) -> int:
    """Run `module.main()` as the executable: SIGINT / SIGTERM while the module is imported exit 0
    quietly. args: the command line after the program name (default: sys.argv[1:])."""
    previous = _take_stop_signals()
    _stop["phase"] = "starting"
    try:
        if args is not None:
            sys.argv = [module, *args]
        problem = arguments_problem(sys.argv)  # also for executables that do not use spin_node
        if problem:
            return refuse(module.rpartition(".")[2], problem)
        import importlib

        main = importlib.import_module(module).main
        _stop["phase"] = "main"  # spin_node starts its own phases; other mains handle signals themselves
        return main()
    except KeyboardInterrupt:
        return EXIT_STOPPED
    except Exception:
        # a stop signal inside an extension's import surfaces as that package's ImportError (numpy: "Error
        # importing numpy ..."): still the requested stop, not a failure to report
        if _stop["received"] and _stop["phase"] == "starting":
            return EXIT_STOPPED
        raise
    finally:
        _restore(previous)
