"""fleet.yaml read and checked (``read_fleet_file`` -> ``FleetFile``): how the ground station
reaches each network of the fleet, and which system ids it holds. (show.yaml's ``fleet:``
section, how many drones fly and on which firmware, is ``config.Fleet``.)

```yaml
version: 1
networks:
  - network: 0
    connection: "udpin:127.0.0.1:14550"   # we listen; vehicles send here
    sysids: [1, 2, 3]
```
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from ..errors import ConfigError

FLEET_VERSION = 1
_NETWORK_KEYS = {"network", "connection", "sysids"}


@dataclass(frozen=True)
class Connection:
    """``udpin``: we bind host:port and answer each vehicle where it was heard from;
    ``udpout``: we send to host:port (a vehicle or a router listening there)."""

    mode: str  # "udpin" | "udpout"
    host: str
    port: int

    def __str__(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"{self.mode}:{host}:{self.port}"


@dataclass(frozen=True)
class FleetNetwork:
    """One network of fleet.yaml: its index, how it is reached, the system ids on it."""

    network: int
    connection: Connection
    sysids: tuple[int, ...]


@dataclass(frozen=True)
class FleetFile:
    """fleet.yaml as read: where it was read from and its networks."""

    path: str
    networks: tuple[FleetNetwork, ...]

    def network(self, index: int) -> FleetNetwork | None:
        """The network numbered ``index``, None when fleet.yaml lists none."""
        for n in self.networks:
            if n.network == index:
                return n
        return None


def parse_connection(text: str, where: str = "connection") -> Connection:
    """'udpin:127.0.0.1:14550' (also 'udpin:[::1]:14550') -> Connection."""
    if not isinstance(text, str):
        raise ConfigError(f"{where}: expected a string like 'udpin:127.0.0.1:14550', got {text!r}")
    mode, sep, rest = text.partition(":")
    if not sep or mode not in ("udpin", "udpout"):
        raise ConfigError(
            f"{where}: {text!r} is not a UDP connection; write 'udpin:HOST:PORT' (we listen) "
            "or 'udpout:HOST:PORT' (we send there)"
        )
    host, sep, port_text = rest.rpartition(":")
    if host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    if not sep or not host:
        raise ConfigError(f"{where}: {text!r} lacks HOST:PORT; write e.g. '{mode}:127.0.0.1:14550'")
    try:
        port = int(port_text)
    except ValueError:
        port = -1
    if not 0 < port < 65536:
        raise ConfigError(f"{where}: {text!r} has port {port_text!r}; use 1..65535")
    return Connection(mode, host, port)


class _LineLoader(yaml.SafeLoader):
    """A SafeLoader whose mappings remember the line they started on (1-based)."""


def _construct_mapping(loader: _LineLoader, node: yaml.MappingNode) -> dict[str, Any]:
    mapping = loader.construct_mapping(node, deep=True)
    mapping["__line__"] = node.start_mark.line + 1
    return mapping


_LineLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def read_fleet_file(path: str | Path) -> FleetFile:
    """Read and check fleet.yaml; every error names the file, the line and the key."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(
            f"fleet file {path} not found; write one (see --help) or let "
            "`python -m sitl --fleet-out FILE` write it"
        ) from None
    except OSError as exc:
        raise ConfigError(f"fleet file {path} cannot be read: {exc}") from None
    try:
        doc = yaml.load(text, Loader=_LineLoader)  # noqa: S506 (a SafeLoader subclass)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = f" line {mark.line + 1}" if mark is not None else ""
        raise ConfigError(f"{path}{line}: not valid YAML: {exc}") from None
    if not isinstance(doc, dict):
        raise ConfigError(f"{path}: expected a mapping with 'version' and 'networks'")
    line = doc.get("__line__", 1)
    unknown = set(doc) - {"version", "networks", "__line__"}
    if unknown:
        raise ConfigError(
            f"{path} line {line}: unknown key(s) {sorted(unknown)}; allowed: version, networks"
        )
    version = doc.get("version")
    if version != FLEET_VERSION:
        raise ConfigError(
            f"{path} line {line}: version is {version!r}; this showgen reads fleet.yaml "
            f"version {FLEET_VERSION} (add 'version: {FLEET_VERSION}')"
        )
    raw_networks = doc.get("networks")
    if not isinstance(raw_networks, list) or not raw_networks:
        raise ConfigError(f"{path} line {line}: 'networks' must be a non-empty list")
    networks: list[FleetNetwork] = []
    seen_index: dict[int, int] = {}
    seen_conn: dict[Connection, int] = {}
    for i, raw in enumerate(raw_networks):
        if not isinstance(raw, dict):
            raise ConfigError(
                f"{path}: networks[{i}] must be a mapping with {sorted(_NETWORK_KEYS)}"
            )
        nline = raw.get("__line__", line)
        where = f"{path} line {nline}: networks[{i}]"
        extra = set(raw) - _NETWORK_KEYS - {"__line__"}
        if extra:
            raise ConfigError(
                f"{where}: unknown key(s) {sorted(extra)}; allowed: {sorted(_NETWORK_KEYS)}"
            )
        missing = _NETWORK_KEYS - set(raw)
        if missing:
            raise ConfigError(f"{where}: missing key(s) {sorted(missing)}")
        index = raw["network"]
        if isinstance(index, bool) or not isinstance(index, int) or index < 0:
            raise ConfigError(f"{where}.network: expected an integer >= 0, got {index!r}")
        if index in seen_index:
            raise ConfigError(f"{where}.network: network {index} is listed twice")
        seen_index[index] = nline
        conn = parse_connection(raw["connection"], f"{where}.connection")
        if conn in seen_conn:
            raise ConfigError(f"{where}.connection: {conn} is already network {seen_conn[conn]}'s")
        seen_conn[conn] = index
        sysids = raw["sysids"]
        if not isinstance(sysids, list) or not sysids:
            raise ConfigError(f"{where}.sysids: expected a non-empty list of system ids 1..250")
        for s in sysids:
            if isinstance(s, bool) or not isinstance(s, int) or not 1 <= s <= 250:
                raise ConfigError(f"{where}.sysids: {s!r} is not a system id 1..250")
        if len(set(sysids)) != len(sysids):
            raise ConfigError(f"{where}.sysids: a system id is listed twice")
        networks.append(FleetNetwork(index, conn, tuple(sysids)))
    return FleetFile(str(path), tuple(networks))
