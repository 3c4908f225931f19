"""Write docs/foxglove/tsr_layout.json, the Foxglove layout for TSR bags and live runs (docs/foxglove.md).

The file is in the format the Foxglove app exports and imports ("Layouts" > "Import from file..."): panel
configs by id (`Type!name`) in `configById`, and the arrangement as a mosaic tree of `first` / `second` /
`direction` / `splitPercentage` in `layout`. Topic names come from tsr_msgs_py.topics, so the layout names
only topics we publish (tests/test_foxglove.py checks the file against this script).

    python docs/foxglove/make_layout.py           # (re)write the file
    python docs/foxglove/make_layout.py --check   # exit 1 if the file differs from what this writes
"""
import json
import sys
from pathlib import Path

from tsr_msgs_py import topics as T
from tsr_msgs_py.views import FRAME_ID

OUT = Path(__file__).with_name("tsr_layout.json")
PLAN, FLOWN, TRUTH, APPLIED = "#9e9e9e", "#1f77b4", "#2ca02c", "#d62728"  # one colour per source, all plots


def series(value, label, color, stamp=True, **extra):
    s = {"value": value, "enabled": True, "label": label, "color": color}
    if stamp:
        # the log time: simulated time live (foxglove_bridge), the wall receive time in tsr-sil's bags. The
        # header stamp (always simulated) would lie outside a bag's wall-time range and show nothing.
        s["timestampMethod"] = "receiveTime"
    s.update(extra)
    return s


def time_plot(title, paths, y_label):
    return {"title": title, "paths": paths, "xAxisVal": "timestamp", "showLegend": True, "legendDisplay": "top",
            "isSynced": True, "yAxisLabel": y_label, "xAxisLabel": "log time [s]"}


def plan_vs_flown(title, joint, y_label):
    """Expression plot: joint `joint` of the state against the tether length, the whole plan (latest
    trajectory) and the flown path (every state)."""
    plan = series(f"{T.TRAJECTORY}.points[:].positions[{joint}]", "plan", PLAN, stamp=False,
                  xValuePath=f"{T.TRAJECTORY}.points[:].positions[0]", timeRange="latest", lineSize=2)
    flown = series(f"{T.STATE}.position[{joint}]", "flown (measured)", FLOWN, stamp=False,
                   xValuePath=f"{T.STATE}.position[0]", timeRange="all")
    truth = series(f"{T.TRUTH_STATE}.position[{joint}]", "flown (truth)", TRUTH, stamp=False,
                   xValuePath=f"{T.TRUTH_STATE}.position[0]", timeRange="all")
    return {"title": title, "paths": [plan, flown, truth], "xAxisVal": "custom",
            "xAxisPath": {"value": f"{T.STATE}.position[0]", "enabled": True}, "timeRange": "all",
            "showLegend": True, "legendDisplay": "top", "xAxisLabel": "tether length l [m]", "yAxisLabel": y_label}


def layout():
    panels = {
        "Plot!plan_theta": plan_vs_flown("Plan vs flown: tether angle θ over l", 1, "θ [rad]"),
        "Plot!plan_phi": plan_vs_flown("Plan vs flown: attitude φ over l", 2, "φ [rad]"),
        "Plot!length": time_plot("Tether length", [
            series(f"{T.STATE}.position[0]", "l measured [m]", FLOWN),
            series(f"{T.TRUTH_STATE}.position[0]", "l truth [m]", TRUTH),
            series(f"{T.DEPLOYER_STATE}.position[0]", "paid out at P [m]", APPLIED)], "[m]"),
        "Plot!angles": time_plot("Angles", [
            series(f"{T.STATE}.position[1]", "θ measured", FLOWN),
            series(f"{T.STATE}.position[2]", "φ measured", "#ff7f0e"),
            series(f"{T.TRUTH_STATE}.position[1]", "θ truth", TRUTH),
            series(f"{T.TRUTH_STATE}.position[2]", "φ truth", "#8c564b")], "[rad]"),
        "Plot!tension": time_plot("Tether tension at the reel", [
            series(f"{T.DEPLOYER_STATE}.effort[0]", "tension at P [N]", FLOWN)], "[N]"),
        "Plot!thrusts": time_plot("Thrusts: commanded and applied", [
            series(f"{T.COMMAND}.effort[1]", "F_Bx command", FLOWN),
            series(f"{T.COMMAND}.effort[2]", "F_Bz command", "#ff7f0e"),
            series(f"{T.COMMAND}.effort[3]", "F_M command", "#9467bd"),
            series(f"{T.APPLIED_COMMAND}.effort[1]", "F_Bx applied", APPLIED, lineStyle="dashed"),
            series(f"{T.APPLIED_COMMAND}.effort[2]", "F_Bz applied", "#e377c2", lineStyle="dashed"),
            series(f"{T.APPLIED_COMMAND}.effort[3]", "F_M applied", "#17becf", lineStyle="dashed")], "[N]"),
        "Plot!deploy": time_plot("Deploy acceleration", [
            series(f"{T.COMMAND}.effort[0]", "l̈0 command", FLOWN),
            series(f"{T.APPLIED_COMMAND}.effort[0]", "l̈0 applied", APPLIED, lineStyle="dashed")], "[m/s²]"),
        "3D!orbital": {
            "followTf": FRAME_ID, "followMode": "follow-none",
            # the motion is in the orbital x-z plane (P at the origin, C ends near (1000, 0, -1000) m on the
            # chapter scenario): phi 90 deg, theta 0 puts the camera on -y looking along +y with z up (the
            # app's camera: spherical (distance, phi, -theta) turned by +90 deg about x), 1.8 km from the middle
            "cameraState": {"perspective": True, "distance": 1800.0, "phi": 90.0, "thetaOffset": 0.0,
                            "targetOffset": [500.0, 0.0, -500.0], "fovy": 45.0, "near": 1.0, "far": 100000.0},
            "topics": {T.TETHER_MARKER: {"visible": True},
                       T.ROBOT_POSE: {"visible": True, "type": "arrow", "arrowScale": [60.0, 12.0, 12.0],
                                      "color": APPLIED}},
            "scene": {"backgroundColor": "#101018"},
        },
        "DiagnosticSummary!tsr": {"topicToRender": T.DIAGNOSTICS, "minLevel": 0, "sortByLevel": True,
                                  "pinnedIds": [], "hardwareIdFilter": ""},
        "DiagnosticStatusPanel!plant": {"topicToRender": T.DIAGNOSTICS, "selectedHardwareId": "tsr",
                                        "selectedName": "tsr_plant"},
        "RawMessages!run": {"topicPath": T.PLANT_STATUS, "diffEnabled": False, "expansion": "all"},
        "RawMessages!plan": {"topicPath": T.PLANNER_STATUS, "diffEnabled": False, "expansion": "all"},
    }
    left = {"first": "3D!orbital",
            "second": {"first": {"first": "DiagnosticSummary!tsr", "second": "DiagnosticStatusPanel!plant",
                                 "direction": "row", "splitPercentage": 40},
                       "second": {"first": "RawMessages!run", "second": "RawMessages!plan", "direction": "row"},
                       "direction": "column", "splitPercentage": 60},
            "direction": "column", "splitPercentage": 55}
    plans = {"first": "Plot!plan_theta", "second": "Plot!plan_phi", "direction": "row"}
    states = {"first": "Plot!length", "second": "Plot!angles", "direction": "row"}
    inputs = {"first": "Plot!thrusts", "second": {"first": "Plot!deploy", "second": "Plot!tension",
                                                  "direction": "row"}, "direction": "row", "splitPercentage": 50}
    right = {"first": plans, "second": {"first": states, "second": inputs, "direction": "column"},
             "direction": "column", "splitPercentage": 34}
    return {"configById": panels, "globalVariables": {}, "userNodes": {}, "playbackConfig": {"speed": 1.0},
            "layout": {"first": left, "second": right, "direction": "row", "splitPercentage": 38}}


def text() -> str:
    return json.dumps(layout(), indent=2, ensure_ascii=False) + "\n"


def main(argv) -> int:
    if argv == ["--check"]:
        if not OUT.is_file() or OUT.read_text(encoding="utf-8") != text():
            print(f"{OUT} differs from what {Path(__file__).name} writes: run it to update", file=sys.stderr)
            return 1
        return 0
    if argv:
        print("usage: make_layout.py [--check]", file=sys.stderr)
        return 2
    OUT.write_text(text(), encoding="utf-8")
    print(f"wrote {OUT}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
