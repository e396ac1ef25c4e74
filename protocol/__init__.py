"""Sans-I/O implementation of the Pioneer / ARIA robot serial protocol.

Bytes in, typed packets and events out; no threads, sockets or clocks (time is passed in).
Section numbers in comments refer to the protocol reference docs/protocol.md.
"""

from . import commands_si
from .client import ClientConnection, ClientState
from .commands import (
    ArgType,
    Command,
    CommandPacket,
    decode_command,
    decode_sim_set_pose,
    encode_command,
    encode_sim_set_pose,
    int_arg,
    split_two_bytes,
    split_vel2,
    two_bytes_arg,
    vel2_arg,
)
from .config import CONFIG_ID, ConfigPacket
from .errors import ProtocolError
from .events import (
    ConfigReceived,
    Connected,
    EncoderReceived,
    Event,
    HandshakeFailed,
    OtherPacket,
    RobotWasOpen,
    SimStatReceived,
    SipReceived,
)
from .framing import MAX_COUNT, MAX_PAYLOAD, MIN_COUNT, Packet, checksum, frame
from .geometry import ROBOT_PARAMS, RobotParams, SonarPose, params_for
from .interpreter import RobotState, SipInterpreter, wrap_angle
from .laser import LASER_EXT_ID, LASER_ID, LASER_IDS, LaserPacket, LaserScan, LaserScanAssembler
from .packets import ENCODER_ID, SIMSTAT_ID, SYNC2_ID, EncoderPacket, SimStat, SyncReply
from .sip import SIP_IDS, SIP_MOVING, SIP_STOPPED, Sip, SonarReading
from .stream import DecoderStats, StreamDecoder

# The robot-side state machine is owned by another module author; it imports the names above,
# so it must come last.
from .server import ServerConnection, ServerState  # isort: skip

__all__ = [
    "CONFIG_ID",
    "ENCODER_ID",
    "LASER_EXT_ID",
    "LASER_ID",
    "LASER_IDS",
    "MAX_COUNT",
    "MAX_PAYLOAD",
    "MIN_COUNT",
    "ROBOT_PARAMS",
    "SIMSTAT_ID",
    "SIP_IDS",
    "SIP_MOVING",
    "SIP_STOPPED",
    "SYNC2_ID",
    "ArgType",
    "ClientConnection",
    "ClientState",
    "Command",
    "CommandPacket",
    "ConfigPacket",
    "ConfigReceived",
    "Connected",
    "DecoderStats",
    "EncoderPacket",
    "EncoderReceived",
    "Event",
    "HandshakeFailed",
    "LaserPacket",
    "LaserScan",
    "LaserScanAssembler",
    "OtherPacket",
    "Packet",
    "ProtocolError",
    "RobotParams",
    "RobotState",
    "RobotWasOpen",
    "ServerConnection",
    "ServerState",
    "SimStat",
    "SimStatReceived",
    "Sip",
    "SipInterpreter",
    "SipReceived",
    "SonarPose",
    "SonarReading",
    "StreamDecoder",
    "SyncReply",
    "checksum",
    "commands_si",
    "decode_command",
    "decode_sim_set_pose",
    "encode_command",
    "encode_sim_set_pose",
    "frame",
    "int_arg",
    "params_for",
    "split_two_bytes",
    "split_vel2",
    "two_bytes_arg",
    "vel2_arg",
    "wrap_angle",
]
