"""Daemon configuration: one TOML file, env overrides, CLI flags over both (pydantic at the edge).

Precedence: defaults < TOML file < environment (PIONEER_BRIDGE_<SECTION>_<FIELD>, or
PIONEER_BRIDGE_<FIELD> when the field name is unique) < CLI flags. All durations are in
*simulated* seconds: with ``loop.time_scale = K`` the daemon runs K times faster than wall time.
"""

from __future__ import annotations

import json
import os
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any, Literal, get_args, get_origin

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from protocol import ROBOT_PARAMS

from .access import AccessConfig

ENV_PREFIX = "PIONEER_BRIDGE_"
Baud = Literal[9600, 19200, 38400, 57600, 115200]


# URL schemes served by the lab (in-process emulator, fault injection; sim_firmware/urlhandler):
# bridge/link.py registers that package with pyserial by name only when such a URL is used
LAB_SCHEMES = ("sim", "faulty")
LAB_HANDLERS = "sim_firmware.urlhandler"


def url_schemes() -> list[str]:
    """The URL schemes pyserial's ``serial_for_url`` has a handler module for, and the lab's."""
    import pkgutil

    import serial.urlhandler

    mods = pkgutil.iter_modules(serial.urlhandler.__path__)
    own = [m.name[len("protocol_") :] for m in mods if m.name.startswith("protocol_")]
    return sorted({*own, *LAB_SCHEMES})


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class RobotSection(_Section):
    name: str = Field(
        default="pioneer1", pattern=r"^[A-Za-z0-9_-]+$", description="robot name (key)"
    )
    port: str = Field(
        default="/dev/pioneer", min_length=1, description="device, pty or socket:// URL"
    )
    baud: Baud = Field(default=9600, description="connect baud rate")
    switch_baud: Literal[0, 9600, 19200, 38400, 57600, 115200] = Field(
        default=38400,
        description="switch to this rate after connect if CONFIGpac AUTOBAUD==2 (0=never)",
    )
    enable_motors: bool = True
    sonar: bool = True
    model: str = Field(
        default="auto",
        description="geometry: auto (from the sync reply; unknown robots are refused) or "
        + " | ".join(sorted(ROBOT_PARAMS)),
    )

    @field_validator("port")
    @classmethod
    def _port(cls, v: str) -> str:
        """A URL whose scheme pyserial has no handler for can never open: refuse it now
        (a device path that does not exist yet is fine: the daemon waits for it)."""
        if "://" in v:
            scheme = v.split("://", 1)[0].lower()
            known = url_schemes()
            if scheme not in known:
                raise ValueError(
                    f"no handler for the URL scheme {scheme}:// (pyserial opens a device path or "
                    + ", ".join(f"{k}://" for k in known)
                    + ")"
                )
        return v

    @field_validator("model")
    @classmethod
    def _model(cls, v: str) -> str:
        v = v.strip().lower()
        if v != "auto" and v not in ROBOT_PARAMS:
            raise ValueError(f"must be 'auto' or one of {', '.join(sorted(ROBOT_PARAMS))}")
        return v


class LinkSection(_Section):
    sip_timeout: float = Field(
        default=1.0, ge=0.2, le=10.0, description="no SIP for this long = lost"
    )
    refresh: float = Field(
        default=0.5, ge=0.05, le=1.5, description="re-send active motion this often"
    )
    reconnect_min: float = Field(
        default=0.2, ge=0.01, le=10.0, description="first reconnect backoff"
    )
    reconnect_max: float = Field(default=5.0, ge=0.1, le=60.0, description="max reconnect backoff")
    handshake_timeout: float = Field(
        default=1.0, ge=0.1, le=10.0, description="per sync-step timeout"
    )


class LoopSection(_Section):
    rate: float = Field(default=10.0, ge=1.0, le=50.0, description="control loop rate in Hz")
    time_scale: float = Field(default=1.0, ge=0.1, le=50.0, description="simulated s per wall s")
    sip_trigger: bool = Field(
        default=True,
        description="run the cycle as soon as a SIP arrives (lowest sensor-to-command latency; "
        "the fixed schedule is the fallback for a late SIP); false: fixed schedule only",
    )


class LimitsSection(_Section):
    max_v: float = Field(default=0.5, ge=0.0, le=2.2, description="max |v| m/s")
    max_w: float = Field(default=1.5, ge=0.0, le=8.0, description="max |w| rad/s")
    accel: float = Field(default=0.5, gt=0.0, le=5.0, description="max |dv/dt| m/s^2")
    rot_accel: float = Field(default=3.0, gt=0.0, le=20.0, description="max |dw/dt| rad/s^2")


class TeleopSection(_Section):
    deadman: float = Field(
        default=0.5, gt=0.0, le=5.0, description="stop teleop after this silence (s)"
    )


def _loc(target: str, default: bool | None, description: str) -> Any:
    """A localisation switch: the NavSection field sets ``HeadingFixConfig.<target>`` of the
    daemon's navigator (``localization_fields``); adding one is one field line."""
    return Field(
        default=default, description=description, json_schema_extra={"heading_fix": target}
    )


class NavSection(_Section):
    tolerance: float = Field(default=0.25, gt=0.0, le=5.0, description="default goal tolerance (m)")
    goal_timeout: float = Field(
        default=180.0, gt=0.0, le=3600.0, description="unreachable after (s)"
    )
    geofence: float = Field(
        default=100.0, gt=0.0, le=10000.0, description="reject goals farther from (0, 0) (m)"
    )
    odometry_error: float = Field(
        default=0.0,
        ge=0.0,
        le=0.2,
        description="opt-in (paper Sec. V): acceptance radius = max(tolerance, this x path "
        "travelled); 0 = the tolerance",
    )
    k_sigma: float = Field(
        default=3.0,
        ge=0.0,
        le=10.0,
        description="reached only if distance + k_sigma x position sd of the estimate fits in "
        "the radius; else reached_uncertain",
    )
    approach: float = Field(
        default=0.2,
        gt=0.0,
        le=1.0,
        description="a goal ends once the estimate is this fraction of the tolerance away",
    )
    contact_timeout: float = Field(
        default=2.0, ge=0.0, le=60.0, description="bumper/stall contact ends a goal after (s)"
    )
    on_link_loss: Literal["end", "resume"] = Field(
        default="resume",
        description="a goal when the link drops: end (link_lost) or pause and resume on reconnect",
    )
    resume_within: float = Field(
        default=30.0, gt=0.0, le=3600.0, description="paused goal ends (link_lost) after (s)"
    )
    resume_max_jump: float = Field(
        default=2.0,
        gt=0.0,
        le=100.0,
        description="odometry jump across a reconnect that means it was reset (m)",
    )
    sonar_model: Literal["cone", "ray", "polaroid"] = Field(
        default="cone",
        description="the ring's echo physics (docs/sonar-models.md): cone = the bundled emulator, "
        "ray = MobileSim/AMRISim, polaroid = a real Pioneer ring",
    )
    mode: Literal["paper", "planned"] = Field(
        default="paper",
        description="navigator (docs/planning.md): paper = the reactive fused controllers, "
        "planned = sonar occupancy grid + A* waypoints over them",
    )
    map: Path | None = Field(
        default=None,
        description="a given map (MobileRobots .map, or a project world .json): planning and "
        "MCL on it, start pose at its home, goals by Cairn name (docs/mapfile.md); implies "
        "mode = planned",
    )
    # localisation corrections (control/localization.py, HeadingFixConfig); each can be turned
    # off, one line each
    heading_fix: bool = _loc("enabled", True, "localisation: heading fixed on sonar walls")
    wall_fit: bool | None = _loc(
        "wall_fit", None, "localisation: wall angle fitted on all discs (unset: per sonar_model)"
    )
    side_fit: bool | None = _loc(
        "side_fit",
        None,
        "localisation: wall angle from side discs along runs (unset: per sonar_model)",
    )
    drift_cal: bool = _loc("drift_cal", True, "localisation: heading drift per m estimated")
    building_evidence: bool = _loc(
        "building_evidence",
        True,
        "localisation: references and fixes only while the walls run mostly along a few "
        "directions (not among an obstacle field's faces)",
    )
    scale_fix: bool = _loc("scale_fix", True, "localisation: wheel scale estimated on walls")
    rotation_factor: float | None = Field(
        default=None,
        ge=0.9,
        le=1.1,
        description="odometric / true rotation, measured by `pioneer-bridge calibrate` (a spin "
        "in place; docs/localization.md); unset: uncalibrated",
        json_schema_extra={"heading_fix": "rotation_factor"},
    )
    drift_rate: float | None = Field(
        default=None,
        ge=-0.1,
        le=0.1,
        description="heading drift of straight travel, rad per m (the learned odometry file "
        "keeps the daemon's own estimate; docs/localization.md); unset: uncalibrated",
        json_schema_extra={"heading_fix": "drift_rate"},
    )
    distance_factor: float | None = Field(
        default=None,
        ge=0.9,
        le=1.1,
        description="odometric / true distance (wheel scale); unset: uncalibrated",
        json_schema_extra={"heading_fix": "distance_factor"},
    )
    learn_odometry: bool = Field(
        default=True,
        description="keep the odometry errors the pose estimate learns (rotation, drift, wheel "
        "scale) in <state dir>/odometry.json after every goal, and start from them "
        "(bridge/odometry_state.py)",
    )

    @model_validator(mode="before")
    @classmethod
    def _map_implies_planned(cls, data: Any) -> Any:
        """A map is used by the planned navigator: ``map`` without ``mode`` means planned."""
        if isinstance(data, dict) and data.get("map") and "mode" not in data:
            return {**data, "mode": "planned"}
        return data

    @model_validator(mode="after")
    def _map_needs_planned(self) -> NavSection:
        if self.map is not None and self.mode != "planned":
            raise ValueError("nav.map needs mode = 'planned' (the paper's navigator has no map)")
        return self


def localization_fields(nav: NavSection) -> dict[str, Any]:
    """``HeadingFixConfig`` keyword arguments from the localisation switches of ``nav``."""
    out: dict[str, Any] = {}
    for name, info in NavSection.model_fields.items():
        extra = info.json_schema_extra
        if isinstance(extra, dict) and "heading_fix" in extra:
            out[str(extra["heading_fix"])] = getattr(nav, name)
    return out


class ZenohSection(_Section):
    key_prefix: str | None = Field(default=None, description="default pioneer/<robot.name>")
    mode: Literal["peer", "client"] = "peer"
    listen: list[str] = Field(default_factory=lambda: ["tcp/127.0.0.1:7447"])
    connect: list[str] = Field(default_factory=list)
    multicast_scouting: bool = False
    max_payload: int = Field(
        default=65536,
        ge=1024,
        le=1 << 24,
        description="commands/queries with a bigger payload are rejected unread (bytes)",
    )

    @field_validator("key_prefix")
    @classmethod
    def _prefix(cls, v: str | None) -> str | None:
        if v is not None and (not v or v.startswith("/") or v.endswith("/") or "*" in v):
            raise ValueError("key prefix must be a non-empty key without wildcards or edge '/'")
        return v

    @field_validator("listen", "connect")
    @classmethod
    def _endpoints(cls, v: list[str]) -> list[str]:
        for ep in v:
            if "/" not in ep:
                raise ValueError(
                    f"endpoint {ep!r} must look like proto/address, e.g. tcp/host:7447"
                )
        return v


class StateSection(_Section):
    dir: Path | None = Field(
        default=None,
        description="state file directory: the e-stop and the learned odometry (unset: "
        "$STATE_DIRECTORY from systemd StateDirectory=, else not persisted; "
        "bridge/estop_state.py, bridge/odometry_state.py)",
    )


class LogSection(_Section):
    level: Literal["DEBUG", "INFO", "WARNING", "ERROR"] = "INFO"


class BridgeConfig(_Section):
    robot: RobotSection = RobotSection()
    link: LinkSection = LinkSection()
    loop: LoopSection = LoopSection()
    limits: LimitsSection = LimitsSection()
    teleop: TeleopSection = TeleopSection()
    nav: NavSection = NavSection()
    zenoh: ZenohSection = ZenohSection()
    access: AccessConfig = AccessConfig()  # remote access: README, 'Remote access'
    state: StateSection = StateSection()  # the e-stop across restarts
    log: LogSection = LogSection()

    @property
    def key_prefix(self) -> str:
        return self.zenoh.key_prefix or f"pioneer/{self.robot.name}"


Overrides = Mapping[str, Mapping[str, Any]]
Sections = Annotated[dict[str, dict[str, Any]], "section -> field -> raw value"]


class ConfigError(ValueError):
    """Invalid configuration; the message names every bad field and its allowed values."""


def _section_fields() -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    for sec_name, sec_field in BridgeConfig.model_fields.items():
        model = sec_field.annotation
        assert isinstance(model, type) and issubclass(model, BaseModel)
        out[sec_name] = dict(model.model_fields)
    return out


def _allowed(loc: tuple[int | str, ...]) -> str:
    """Human text for the constraints of the field at ``loc`` ("" if unknown)."""
    if len(loc) < 2:
        return ""
    fields = _section_fields().get(str(loc[0]), {})
    info = fields.get(str(loc[1]))
    if info is None:
        return ""
    lo = hi = None
    lo_op, hi_op = ">=", "<="
    for m in info.metadata:
        for attr, op in (("ge", ">="), ("gt", ">")):
            if getattr(m, attr, None) is not None:
                lo, lo_op = getattr(m, attr), op
        for attr, op in (("le", "<="), ("lt", "<")):
            if getattr(m, attr, None) is not None:
                hi, hi_op = getattr(m, attr), op
    if lo is not None or hi is not None:
        parts = [
            f"{lo_op} {lo}" if lo is not None else "",
            f"{hi_op} {hi}" if hi is not None else "",
        ]
        return "allowed range: " + " and ".join(p for p in parts if p)
    return ""


def _format_errors(err: ValidationError, source: str) -> str:
    lines = [f"invalid configuration ({source}):"]
    for e in err.errors():
        loc = tuple(e["loc"])
        name = ".".join(str(p) for p in loc) or "<root>"
        msg = e["msg"]
        if e["type"] == "extra_forbidden":
            msg = "unknown field"
        allowed = _allowed(loc)
        lines.append(f"  {name}: {msg}" + (f" ({allowed})" if allowed else ""))
    return "\n".join(lines)


def _parse_env_value(raw: str, annotation: Any) -> Any:
    """Env strings: lists as JSON or comma-separated; integer Literals (baud rates) as ints
    (pydantic does not coerce "9600" to Literal[9600]); everything else left to pydantic."""
    if "list" in str(annotation):
        raw = raw.strip()
        if raw.startswith("["):
            return json.loads(raw)
        return [p.strip() for p in raw.split(",") if p.strip()]
    if get_origin(annotation) is Literal and raw.strip().lstrip("-").isdigit():
        return int(raw)
    return raw


def _unknown(rest: str) -> str:
    """'unknown field', with the closest real names (a misspelt variable)."""
    import difflib

    names = [f"{sec}_{f}" for sec, fs in _section_fields().items() for f in fs]
    names += [f for fs in _section_fields().values() for f in fs]
    close = difflib.get_close_matches(rest, names, n=2, cutoff=0.6)
    hint = " or ".join(ENV_PREFIX + c.upper() for c in close)
    return "unknown field" + (f"; did you mean {hint}?" if hint else "")


def env_overrides(environ: Mapping[str, str] | None = None) -> dict[str, dict[str, Any]]:
    """PIONEER_BRIDGE_<SECTION>_<FIELD> (always) or PIONEER_BRIDGE_<FIELD> (if unique)."""
    environ = os.environ if environ is None else environ
    fields = _section_fields()
    owners: dict[str, list[str]] = {}
    for sec, fs in fields.items():
        for f in fs:
            owners.setdefault(f, []).append(sec)
    out: dict[str, dict[str, Any]] = {}
    for key, raw in environ.items():
        if not key.startswith(ENV_PREFIX):
            continue
        rest = key[len(ENV_PREFIX) :].lower()
        target: tuple[str, str] | None = None
        for sec, fs in fields.items():
            if rest.startswith(sec + "_") and rest[len(sec) + 1 :] in fs:
                target = (sec, rest[len(sec) + 1 :])
                break
        if target is None and len(owners.get(rest, [])) == 1:
            target = (owners[rest][0], rest)
        if target is None:
            raise ConfigError(f"invalid configuration (environment): {key}: {_unknown(rest)}")
        sec, f = target
        out.setdefault(sec, {})[f] = _parse_env_value(raw, fields[sec][f].annotation)
    return out


def _merge(base: dict[str, dict[str, Any]], over: Overrides) -> dict[str, dict[str, Any]]:
    merged = {k: dict(v) for k, v in base.items()}
    for sec, fs in over.items():
        merged.setdefault(sec, {}).update(fs)
    return merged


def read_toml(path: str | Path, model: type[BaseModel] | None = None) -> dict[str, Any]:
    """The TOML file's tables. With ``model`` (the config's pydantic class), a relative path
    in a file-path field is taken relative to the file's own directory, not the working
    directory: the unit runs the daemon from /, the config names its map, certificates and
    state beside itself (README, "Running on a robot")."""
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except OSError as e:
        raise ConfigError(f"cannot read config file {path}: {e.strerror}") from e
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"invalid TOML in {path}: {e}") from e
    if model is not None:
        _resolve_paths(data, model, Path(path).parent)
    return data


def _is_path(annotation: Any) -> bool:
    return annotation is Path or Path in get_args(annotation)


def _resolve_paths(data: dict[str, Any], model: type[BaseModel], base: Path) -> None:
    for sec, values in data.items():
        field = model.model_fields.get(sec)
        section = field.annotation if field is not None else None
        if not isinstance(values, dict) or not (
            isinstance(section, type) and issubclass(section, BaseModel)
        ):
            continue  # not a [table] of the model: validation reports it
        for name, value in values.items():
            f = section.model_fields.get(name)
            if f is not None and _is_path(f.annotation) and isinstance(value, str) and value:
                p = Path(value).expanduser()
                values[name] = str(p if p.is_absolute() else base / p)


def validate(data: Mapping[str, Any], source: str = "config") -> BridgeConfig:
    try:
        return BridgeConfig.model_validate(data)
    except ValidationError as e:
        raise ConfigError(_format_errors(e, source)) from None


def load_config(
    path: str | Path | None = None,
    *,
    environ: Mapping[str, str] | None = None,
    cli: Overrides | None = None,
) -> BridgeConfig:
    """Defaults < TOML file < environment < CLI overrides (each: section -> field -> value)."""
    data: dict[str, Any] = read_toml(path, BridgeConfig) if path is not None else {}
    source = str(path) if path is not None else "defaults"
    validate(data, source)  # report file errors against the file first
    for sec, v in data.items():
        if not isinstance(v, dict):
            raise ConfigError(f"invalid configuration ({source}):\n  {sec}: must be a [table]")
    env = env_overrides(environ)
    merged = _merge(data, env)
    if env:
        validate(merged, "environment")
    if cli:
        merged = _merge(merged, cli)
    return validate(merged, "command line" if cli else source)


def example_toml(cfg: BridgeConfig | None = None) -> str:
    """A commented TOML file holding every default, or the values of ``cfg`` (printed by
    `pioneer-bridge check-config`)."""
    lines = ["# pioneer-bridge configuration (all durations in seconds)"]
    cfg = cfg if cfg is not None else BridgeConfig()
    for sec, fields in _section_fields().items():
        lines.append(f"\n[{sec}]")
        values = getattr(cfg, sec)
        for name, info in fields.items():
            value = getattr(values, name)
            if value is None:
                lines.append(f"# {name} = ...  # {info.description or ''}".rstrip())
                continue
            text = json.dumps(value)
            doc = info.description or ""
            allowed = _allowed((sec, name))
            note = "; ".join(p for p in (doc, allowed) if p)
            lines.append(f"{name} = {text}" + (f"  # {note}" if note else ""))
    return "\n".join(lines) + "\n"
