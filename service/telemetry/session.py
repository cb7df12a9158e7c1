"""Zenoh session configuration from the daemon config (``telemetry.zenoh``) or from a CLI.

The safehrc keys (mode, listen, connect, multicast scouting) always override the optional Zenoh
JSON5 file, which carries what safehrc does not model: TLS certificates
(``transport/link/tls/*``), user/password authentication (``transport/auth/usrpwd/*``), access
control. Listen endpoints are set explicitly even when empty: Zenoh's own default for a peer is
to listen on every interface, which safehrc never wants implicitly.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from safehrc.config import DaemonConfig, ZenohConfig
from safehrc.errors import ConfigError


def build_zenoh_config(
    *,
    mode: str = "peer",
    listen: Sequence[str] = (),
    connect: Sequence[str] = (),
    multicast_scouting: bool = False,
    config_file: str | Path | None = None,
    source: str = "<command line>",
) -> Any:
    """A ``zenoh.Config``; a bad Zenoh file is a ConfigError naming it."""
    import zenoh

    if config_file is not None:
        try:
            conf = zenoh.Config.from_file(str(config_file))
        except zenoh.ZError as exc:
            raise ConfigError(
                str(config_file), "", "a valid Zenoh JSON5 config", _zenoh_error(exc)
            ) from None
    else:
        conf = zenoh.Config()
    settings: dict[str, Any] = {
        "mode": mode,
        "listen/endpoints": [] if mode == "client" else list(listen),
        "connect/endpoints": list(connect),
        "scouting/multicast/enabled": multicast_scouting,
    }
    for key, value in settings.items():
        try:
            conf.insert_json5(key, json.dumps(value))
        except zenoh.ZError as exc:
            raise ConfigError(source, f"zenoh {key}", "a value Zenoh accepts", str(exc)) from None
    return conf


def _zenoh_error(exc: Exception) -> str:
    """Zenoh's multi-line parser message as one line: position and what was expected."""
    lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
    where = next((line[3:].strip() for line in lines if line.startswith("-->")), "")
    what = next((line[1:].strip() for line in lines if line.startswith("=")), "")
    text = f"line:column {where}: {what}" if where and what else (lines[0] if lines else "")
    if 'msg: "' in text:  # serde: JSON error: Message { msg: "unknown field `x`, expected …
        text = text.split('msg: "', 1)[1].split(", expected", 1)[0].split('"', 1)[0]
    return text.split(" at /")[0]  # drop the Rust source location


def daemon_zenoh_config(config: DaemonConfig) -> Any:
    """The daemon's session config from ``telemetry.zenoh``."""
    z: ZenohConfig = config.telemetry.zenoh
    return build_zenoh_config(
        mode=z.mode,
        listen=z.listen,
        connect=z.connect,
        multicast_scouting=z.multicast_scouting,
        config_file=config.resolve(z.config_file) if z.config_file else None,
        source=config.source or "<config>",
    )


def robot_name(config: DaemonConfig) -> str:
    """The robot's name in keys and namespaces: the built-in model's, a URDF's file stem."""
    return config.robot if isinstance(config.robot, str) else Path(config.robot.urdf).stem


def key_prefix(config: DaemonConfig) -> str:
    """``telemetry.key_prefix``, default ``safehrc/<robot>`` (``robot_name``)."""
    if config.telemetry.key_prefix:
        return config.telemetry.key_prefix
    return f"safehrc/{robot_name(config)}"
