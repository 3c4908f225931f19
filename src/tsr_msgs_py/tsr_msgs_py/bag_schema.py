"""Schema side of a rosbag2-compatible MCAP bag: message definitions, type hashes, QoS as rosbag2 writes them.

- `message_definition(type)`: the ros2msg schema text rosbag2 stores: the installed `.msg` file text
  followed, for each dependency once (depth first), by a line of 80 '=', "MSG: pkg/Type" and that text
  (rosbag2's LocalMessageDefinitionSource does the same; comments are kept verbatim);
- `type_hash(type)`: the RIHS01 hash from the installed type description (`share/<pkg>/msg/<T>.json`);
- `qos_profiles(...)`: offered QoS as rosbag2's YAML dicts.
No rclpy node is needed here.
"""
from __future__ import annotations

import re
import sys
from pathlib import Path
from typing import Mapping

import yaml
from mcap import __version__ as _MCAP_VERSION

ROSBAG2_VERSION = 9
ROS_DISTRO = "jazzy"
PROFILE = "ros2"
LIBRARY = f"tsr_msgs_py.bag 0.1; mcap-python {_MCAP_VERSION}"
SCHEMA_ENCODING = "ros2msg"
MESSAGE_ENCODING = "cdr"
DEFAULT_CHUNK_SIZE = 1024 * 1024
_SEPARATOR = "=" * 80
# RMW_DURATION_INFINITE as rmw reports it for "no deadline / lifespan / lease".
_INFINITE = {"sec": 9223372036, "nsec": 854775807}
_PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
               "int32", "uint32", "int64", "uint64", "string", "wstring"}


class BagError(RuntimeError):
    """A bag cannot be written or read; the message says which file and why."""


# --- message definitions -----------------------------------------------------------------------
def _split_type(type_name: str) -> tuple[str, str]:
    """'pkg/msg/Type' or 'pkg/Type' -> ('pkg', 'Type')."""
    m = re.fullmatch(r"([A-Za-z][A-Za-z0-9_]*)/(?:msg/)?([A-Za-z][A-Za-z0-9_]*)", type_name)
    if not m:
        raise BagError(f"message type {type_name!r} is not of the form pkg/msg/Type")
    return m.group(1), m.group(2)


def _share_dirs(pkg: str) -> list[Path]:
    dirs = []
    try:
        from ament_index_python.packages import get_package_share_directory

        dirs.append(Path(get_package_share_directory(pkg)))
    except Exception:  # not on AMENT_PREFIX_PATH: fall back to this interpreter's prefix
        pass
    dirs.append(Path(sys.prefix) / "share" / pkg)
    return dirs


def _interface_file(type_name: str, suffix: str) -> Path | None:
    pkg, name = _split_type(type_name)
    for d in _share_dirs(pkg):
        p = d / "msg" / f"{name}{suffix}"
        if p.is_file():
            return p
    return None


def _msg_dependencies(text: str, pkg: str) -> list[str]:
    """Non-primitive field types of a .msg text as sorted 'pkg/Type' names."""
    deps = set()
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        ftype = line.split()[0]
        base = re.sub(r"\[[^\]]*\]$", "", ftype)  # arrays
        base = re.sub(r"<=\d+$", "", base)  # bounded strings
        if base in _PRIMITIVES or "=" in line.split()[0]:
            continue
        if "/" in base:
            dp, dn = _split_type(base)
        elif base == "Header":
            dp, dn = "std_msgs", "Header"
        else:
            dp, dn = pkg, base
        deps.add(f"{dp}/{dn}")
    return sorted(deps)


_DEFINITIONS: dict[str, str] = {}


def message_definition(type_name: str) -> str:
    """Full ros2msg definition text of `type_name` with its dependencies, as rosbag2 stores it."""
    if type_name in _DEFINITIONS:
        return _DEFINITIONS[type_name]
    seen: set[str] = set()

    def text_of(tn: str) -> str:
        path = _interface_file(tn, ".msg")
        if path is None:
            pkg, _ = _split_type(tn)
            raise BagError(f"no .msg file for {tn} (looked in {[str(d / 'msg') for d in _share_dirs(pkg)]})")
        return path.read_text()

    def append(tn: str, depth: int) -> str:
        if depth > 50:
            raise BagError(f"message definition of {type_name}: dependency depth > 50")
        text = text_of(tn)
        pkg, _ = _split_type(tn)
        out = text
        for dep in _msg_dependencies(text, pkg):
            if dep not in seen:
                seen.add(dep)
                out += f"\n{_SEPARATOR}\nMSG: {dep}\n" + append(dep, depth + 1)
        return out

    _DEFINITIONS[type_name] = append(type_name, 0)
    return _DEFINITIONS[type_name]


def type_hash(type_name: str) -> str:
    """RIHS01 type hash from the installed type description (.json), or '' if not available."""
    path = _interface_file(type_name, ".json")
    if path is None:
        return ""
    import json

    pkg, name = _split_type(type_name)
    try:
        for entry in json.loads(path.read_text()).get("type_hashes", []):
            if entry.get("type_name") == f"{pkg}/msg/{name}":
                return str(entry.get("hash_string", ""))
    except (OSError, ValueError):
        pass
    return ""


def normalize_type(type_name: str) -> str:
    pkg, name = _split_type(type_name)
    return f"{pkg}/msg/{name}"


# --- QoS ---------------------------------------------------------------------------------------
def _enum_str(value) -> str:
    name = getattr(value, "name", None)
    return str(name if name is not None else value).lower()


def _duration_dict(d) -> dict:
    ns = getattr(d, "nanoseconds", None)
    if ns is None:
        ns = int(d) if d is not None else 0
    if ns <= 0:  # unspecified: what rmw reports for an offered profile
        return dict(_INFINITE)
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def qos_to_dict(qos) -> dict:
    """An rclpy QoSProfile (or a dict already in rosbag2's form) as rosbag2's YAML QoS dict."""
    if isinstance(qos, Mapping):
        return dict(qos)
    return {
        "history": _enum_str(qos.history),
        "depth": int(qos.depth),
        "reliability": _enum_str(qos.reliability),
        "durability": _enum_str(qos.durability),
        "deadline": _duration_dict(qos.deadline),
        "lifespan": _duration_dict(qos.lifespan),
        "liveliness": _enum_str(qos.liveliness),
        "liveliness_lease_duration": _duration_dict(qos.liveliness_lease_duration),
        "avoid_ros_namespace_conventions": bool(qos.avoid_ros_namespace_conventions),
    }


def qos_profiles(qos) -> list[dict]:
    """None, a profile, a list of profiles, or a YAML string -> list of rosbag2 QoS dicts."""
    if qos is None or qos == "":
        return []
    if isinstance(qos, str):
        loaded = yaml.safe_load(qos)
        return list(loaded or [])
    if isinstance(qos, (list, tuple)):
        return [qos_to_dict(q) for q in qos]
    return [qos_to_dict(qos)]


def _dump_yaml(obj) -> str:
    return yaml.safe_dump(obj, default_flow_style=False, sort_keys=False)


__all__ = ["BagError", "message_definition", "type_hash", "normalize_type", "qos_to_dict", "qos_profiles",
           "ROSBAG2_VERSION", "ROS_DISTRO", "PROFILE", "LIBRARY", "SCHEMA_ENCODING", "MESSAGE_ENCODING",
           "DEFAULT_CHUNK_SIZE"]
