"""Message definitions for MCAP schemas, built from the installed ``.msg`` files (ROS-free).

rclpy's generated classes carry no definition text, so, like rosbag2's MCAP storage plugin
(``message_definition_cache.cpp``), we read ``<share>/<pkg>/msg/<Type>.msg`` and append every
dependency, depth first and each once, after a separator line of 80 ``=`` and ``MSG: pkg/Type``::

    std_msgs/Header header
    string[] name
    ...
    ================================================================================
    MSG: std_msgs/Header
    builtin_interfaces/Time stamp
    ...

The ``share`` directory of a package is found through the ament index when ROS knows it (a ROS
install, a colcon workspace), else under ``<sys.prefix>/share`` (the pip-installed Jazzy wheels
of this venv), else next to the package's Python module.
"""
from __future__ import annotations

import json
import os
import re
import sys
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

SEPARATOR = "=" * 80
_TYPENAME = re.compile(r"^([a-zA-Z][a-zA-Z0-9_]*)/(?:(msg|srv)/)?([a-zA-Z][a-zA-Z0-9_]*)$")
# a field's type at the start of a line: "pkg/Type[] name", "Type name", "float64[3] x"
_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
PRIMITIVES = frozenset(
    {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
     "int32", "uint32", "int64", "uint64", "string", "wstring"}
)


class DefinitionNotFoundError(LookupError):
    """No ``.msg`` file for a type: the message names the type and where we looked."""


@dataclass(frozen=True)
class MessageDefinition:
    """A schema for a ros2 MCAP channel."""

    name: str  #: ``pkg/msg/Type``
    encoding: str  #: ``ros2msg``
    text: str  #: the full definition text with dependencies
    type_hash: str  #: ``RIHS01_...`` from the package's ``.json`` type description, or ""


def split_type(name: str) -> tuple[str, str, str]:
    """``pkg/msg/Type`` or ``pkg/Type`` -> ``(pkg, "msg", Type)``."""
    m = _TYPENAME.match(name)
    if m is None:
        raise DefinitionNotFoundError(f"message type {name!r} is not of the form pkg/msg/Type")
    return m.group(1), m.group(2) or "msg", m.group(3)


def _share_candidates(package: str) -> list[Path]:
    out: list[Path] = []
    try:
        from ament_index_python.packages import get_package_share_directory

        out.append(Path(get_package_share_directory(package)))
    except Exception:  # noqa: BLE001 - not on an ament index: try the other places
        pass
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix:
            out.append(Path(prefix) / "share" / package)
    out.append(Path(sys.prefix) / "share" / package)
    try:
        import importlib.util

        spec = importlib.util.find_spec(package)
        if spec is not None and spec.origin:
            # <prefix>/lib/pythonX.Y/site-packages/<pkg>/__init__.py -> <prefix>/share/<pkg>
            out.append(Path(spec.origin).resolve().parents[4] / "share" / package)
    except (ImportError, ValueError, IndexError):
        pass
    return out


@lru_cache(maxsize=256)
def find_interface_file(name: str, suffix: str = ".msg") -> Path:
    """The installed interface file of ``pkg/msg/Type`` (``.msg`` or ``.json``)."""
    package, kind, typ = split_type(name)
    tried = []
    for share in _share_candidates(package):
        p = share / kind / f"{typ}{suffix}"
        if p.is_file():
            return p
        tried.append(str(p.parent))
    raise DefinitionNotFoundError(
        f"no {typ}{suffix} for {name!r}; looked in {', '.join(dict.fromkeys(tried)) or 'nowhere'}"
    )


def dependencies(text: str, package: str) -> list[str]:
    """Non-primitive field types of a ``.msg`` text as ``pkg/Type``, sorted (rosbag2 order)."""
    deps: set[str] = set()
    for m in _FIELD_TYPE.finditer(text):
        typ = m.group(1)
        if typ in PRIMITIVES:
            continue
        if typ == "Header":  # ROS 1 shorthand some .msg files still use
            typ = "std_msgs/Header"
        deps.add(typ if "/" in typ else f"{package}/{typ}")
    return sorted(deps)


def full_text(name: str) -> str:
    """The concatenated definition of ``name`` with all its dependencies (see module doc)."""
    package, _, _ = split_type(name)
    seen: set[str] = set()

    def append(type_name: str, pkg: str, depth: int) -> str:
        if depth > 50:
            raise DefinitionNotFoundError(f"{name}: dependency depth over 50 at {type_name}")
        text = find_interface_file(type_name).read_text()
        result = text
        for dep in dependencies(text, pkg):
            dpkg, _, dtyp = split_type(dep)
            key = f"{dpkg}/{dtyp}"
            if key in seen:
                continue
            seen.add(key)
            result += f"\n{SEPARATOR}\nMSG: {key}\n" + append(key, dpkg, depth + 1)
        return result

    return append(name, package, 0)


def type_hash(name: str) -> str:
    """The RIHS01 type hash of ``name`` from its ``.json`` type description ("" if none)."""
    try:
        doc = json.loads(find_interface_file(name, ".json").read_text())
    except (DefinitionNotFoundError, OSError, ValueError):
        return ""
    package, kind, typ = split_type(name)
    want = f"{package}/{kind}/{typ}"
    for entry in doc.get("type_hashes", []):
        if entry.get("type_name") == want:
            return str(entry.get("hash_string", ""))
    return ""


@lru_cache(maxsize=256)
def message_definition(name: str) -> MessageDefinition:
    """The schema of ``pkg/msg/Type`` (normalised to that form) for a ros2 MCAP channel."""
    package, kind, typ = split_type(name)
    canonical = f"{package}/{kind}/{typ}"
    return MessageDefinition(canonical, "ros2msg", full_text(canonical), type_hash(canonical))


def split_definition(text: str, name: str) -> list[tuple[str, str]]:
    """Split a concatenated ``ros2msg`` definition into ``[(pkg/msg/Type, text), ...]``."""
    parts = re.split(r"\n?={80}\n", text)
    out = [(name, parts[0])]
    for part in parts[1:]:
        head, _, body = part.partition("\n")
        if not head.startswith("MSG: "):
            continue
        pkg, kind, typ = split_type(head[5:].strip())
        out.append((f"{pkg}/{kind}/{typ}", body))
    return out
