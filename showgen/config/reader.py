"""show.yaml's text and YAML, read once with the line of every key.

``Node`` walks the parsed data with checks (numbers in bounds, choices, texts) whose errors
name the dotted key and its line.
"""

from __future__ import annotations

import math
import os
import stat
from pathlib import Path
from typing import Any

import yaml

from ..errors import ConfigError

MAX_SHOW_BYTES = 4_000_000  # a show.yaml is a few kB; a long geofence polygon is still < 1 MB
MAX_YAML_NODES = 200_000  # values in show.yaml, aliases expanded
MAX_YAML_DEPTH = 50
MAX_INTEGER = 10**15  # larger than any count, port, seed or length show.yaml holds
MAX_TEXT = 1000  # a name, an image path


class Node:
    """A YAML value with its dotted key path and line, read with checks that name both."""

    def __init__(self, value: Any, path: str, line: int | None, lines: dict[str, int], file: str):
        self.value = value
        self.path = path
        self.line = line
        self._lines = lines
        self._file = file

    def fail(self, what: str, path: str | None = None) -> ConfigError:
        p = path or self.path
        line = self._lines.get(p, self.line)
        where = f"{self._file}:{line}" if line else self._file
        return ConfigError(f"{where}: {p}: {what}")

    def child(self, key: str) -> Node:
        path = f"{self.path}.{key}" if self.path else key
        value = self.value.get(key) if isinstance(self.value, dict) else None
        return Node(value, path, self._lines.get(path, self.line), self._lines, self._file)

    def item(self, i: int) -> Node:
        """The i-th element of this list, with its own line."""
        path = f"{self.path}[{i}]"
        return Node(self.value[i], path, self._lines.get(path), self._lines, self._file)

    def section(self, key: str, allowed: set[str], required: bool = False) -> Node:
        node = self.child(key)
        if node.value is None:
            if required:
                raise self.fail(f"is missing; add a '{key}:' section", node.path)
            node.value = {}
        if not isinstance(node.value, dict):
            raise node.fail(f"must be a mapping of keys ({', '.join(sorted(allowed))})")
        node.check_keys(allowed)
        return node

    def check_keys(self, allowed: set[str]) -> None:
        for key in self.value:
            if key not in allowed:
                path = f"{self.path}.{key}" if self.path else str(key)
                raise self.fail(f"unknown key; allowed here: {', '.join(sorted(allowed))}", path)

    def number(
        self,
        key: str,
        default: float | None = None,
        *,
        gt: float | None = None,
        ge: float | None = None,
        le: float | None = None,
        lt: float | None = None,
        integer: bool = False,
        required: bool = False,
    ) -> float:
        """The number at ``key`` (``default`` when absent, unless ``required``), finite,
        within the bounds given (``gt``, ``ge``, ``le``, ``lt``) and whole with ``integer``
        (then an int); a ConfigError naming the key, its line and the bounds otherwise."""
        node = self.child(key)
        v = node.value
        if v is None:
            if required or default is None:
                raise self.fail("is missing; give a number", node.path)
            return default
        kind = "a whole number" if integer else "a number"
        bounds = []
        if gt is not None:
            bounds.append(f"> {gt:g}")
        if ge is not None:
            bounds.append(f">= {ge:g}")
        if lt is not None:
            bounds.append(f"< {lt:g}")
        if le is not None:
            bounds.append(f"<= {le:g}")
        want = kind + (" " + " and ".join(bounds) if bounds else "")
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise node.fail(f"must be {want}, got {shown(v)}")
        if isinstance(v, int) and abs(v) > MAX_INTEGER:
            # a float() of a 400-digit integer overflows; no show.yaml value is this large
            raise node.fail(f"must be {want}, got a {len(str(abs(v)))}-digit number")
        if not math.isfinite(v):
            raise node.fail(f"must be {want}, got {v!r}")
        if integer and not float(v).is_integer():
            raise node.fail(f"must be {want}, got {v!r}")
        if (
            (gt is not None and not v > gt)
            or (ge is not None and not v >= ge)
            or (lt is not None and not v < lt)
            or (le is not None and not v <= le)
        ):
            raise node.fail(f"must be {want}, got {v!r}")
        return int(v) if integer else float(v)

    def integer(self, key: str, default: int | None = None, **bounds: float) -> int:
        return int(self.number(key, default, integer=True, **bounds))

    def choice(self, key: str, allowed: tuple[str, ...], default: str | None = None) -> str:
        node = self.child(key)
        v = node.value
        if v is None:
            if default is None:
                raise self.fail(f"is missing; one of: {', '.join(allowed)}", node.path)
            return default
        if v is False and "off" in allowed:  # YAML 1.1 reads a bare `off` as False
            return "off"
        if not isinstance(v, str) or v not in allowed:
            raise node.fail(f"must be one of: {', '.join(allowed)}; got {shown(v)}")
        return v

    def string(self, key: str, default: str | None = None) -> str:
        node = self.child(key)
        v = node.value
        if v is None:
            if default is None:
                raise self.fail("is missing; give a text value", node.path)
            return default
        if not isinstance(v, str) or not v.strip():
            raise node.fail(f"must be a non-empty text, got {shown(v)}")
        if len(v) > MAX_TEXT or any(ord(ch) < 32 or ord(ch) == 127 for ch in v):
            raise node.fail(
                f"must be a text of at most {MAX_TEXT} printable characters (no control "
                f"characters), got {shown(v)}"
            )
        return v

    def boolean(self, key: str, default: bool) -> bool:
        node = self.child(key)
        if node.value is None:
            return default
        if not isinstance(node.value, bool):
            raise node.fail(f"must be true or false, got {shown(node.value)}")
        return node.value


def shown(v: Any) -> str:
    """A value as a message quotes it: repr, cut to one short line."""
    text = repr(v)
    text = text.replace("\n", "\\n")
    return text if len(text) <= 60 else text[:57] + "..."


def one_line(text: str) -> str:
    """A message (a parser's, a library's) folded onto one line."""
    return " ".join(str(text).split())


def read_yaml(text: str, file: str) -> tuple[Any, dict[str, int]]:
    """Parse show.yaml once: (data, dotted key path -> 1-based line).

    Refused with one line each: a syntax error (with its line), a key given twice in one
    mapping (both lines), a key that is not text, more than MAX_YAML_NODES values counted
    with every alias expanded (an alias bomb), nesting deeper than the parser's stack, and an
    integer too long to convert."""
    lines: dict[str, int] = {}
    loader = yaml.SafeLoader(text)
    try:
        try:
            root = loader.get_single_node()
        except yaml.YAMLError as exc:
            mark = getattr(exc, "problem_mark", None)
            where = f"{file}:{mark.line + 1}" if mark else file
            problem = getattr(exc, "problem", None) or str(exc)
            raise ConfigError(
                f"{where}: not valid YAML ({one_line(problem)}); fix the syntax there"
            ) from None
        except RecursionError:
            raise ConfigError(
                f"{file}: nested too deeply to be a show.yaml; write it as plain sections"
            ) from None
        if root is None:
            return None, lines
        visited = 0

        def walk(node: yaml.Node, path: str, depth: int) -> None:
            nonlocal visited
            visited += 1
            if visited > MAX_YAML_NODES or depth > MAX_YAML_DEPTH:
                raise ConfigError(
                    f"{file}: more than {MAX_YAML_NODES} values or {MAX_YAML_DEPTH} levels "
                    "(anchors and aliases counted expanded); a show.yaml is far smaller"
                )
            if isinstance(node, yaml.MappingNode):
                seen: dict[str, int] = {}
                for k, v in node.value:
                    line = k.start_mark.line + 1
                    if not isinstance(k, yaml.ScalarNode):
                        raise ConfigError(
                            f"{file}:{line}: {path or 'top level'}: a key must be text"
                        )
                    key = str(k.value)
                    p = f"{path}.{key}" if path else key
                    if key in seen and key != "<<":
                        raise ConfigError(
                            f"{file}:{line}: {p}: given twice (lines {seen[key]} and {line}); "
                            "keep one"
                        )
                    seen[key] = line
                    lines[p] = line
                    walk(v, p, depth + 1)
            elif isinstance(node, yaml.SequenceNode):
                for i, v in enumerate(node.value):
                    p = f"{path}[{i}]"
                    lines[p] = v.start_mark.line + 1
                    walk(v, p, depth + 1)

        walk(root, "", 0)
        try:
            data = loader.construct_document(root)
        except yaml.YAMLError as exc:
            mark = getattr(exc, "problem_mark", None)
            where = f"{file}:{mark.line + 1}" if mark else file
            problem = getattr(exc, "problem", None) or str(exc)
            raise ConfigError(
                f"{where}: not valid YAML ({one_line(problem)}); fix the value there"
            ) from None
        except (ValueError, OverflowError) as exc:  # an integer of > 4300 digits, a bad date
            raise ConfigError(
                f"{file}: a value cannot be read ({one_line(exc)[:120]}); give plain numbers "
                "of ordinary size"
            ) from None
    finally:
        loader.dispose()
    return data, lines


def read_text(path: Path, file: str) -> str:
    """show.yaml's text: a regular file, at most MAX_SHOW_BYTES, UTF-8; else one line."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except FileNotFoundError:
        raise ConfigError(f"{file}: no such file; give the path of a show.yaml") from None
    except (OSError, ValueError) as exc:
        raise ConfigError(
            f"{file}: cannot be opened ({_os_cause(exc)}); give a readable show.yaml"
        ) from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise ConfigError(f"{file}: is not a regular file; give the path of a show.yaml")
        if st.st_size > MAX_SHOW_BYTES:
            raise ConfigError(
                f"{file}: {st.st_size} bytes, more than a show.yaml holds "
                f"({MAX_SHOW_BYTES // 1_000_000} MB at most); give the show's YAML file"
            )
        with os.fdopen(os.dup(fd), "rb") as f:
            raw = f.read(MAX_SHOW_BYTES + 1)
    except OSError as exc:
        raise ConfigError(f"{file}: cannot be read ({_os_cause(exc)})") from None
    finally:
        os.close(fd)
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(
            f"{file}: cannot be read as text (not UTF-8 at byte {exc.start}); save show.yaml "
            "as UTF-8"
        ) from None


def _os_cause(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.strerror:
        return exc.strerror
    return one_line(exc)
