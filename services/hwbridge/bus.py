"""Opening the CAN bus: socketcan (or any python-can interface) on the robot, a loopback software bus in tests.

python-can's `udp_multicast` is the software bus that links processes on this
machine (no vcan here), with two changes made by `LoopbackMulticastBus`:

- confined to this host: multicast TTL 0 and loopback as the outgoing interface and
  the group membership, so frames never leave on a real network (the stock bus uses
  TTL 1 on the default-route interface, which reaches the whole LAN segment);
- own frames dropped: the multicast socket loops every frame back to its sender, which
  a real CAN controller does not do. A canopen master that hears its own NMT command
  or SYNC believes a node said it. Each bus tags what it sends with a random id in the
  frame's `channel` field (carried by python-can's encoding) and drops frames with its
  own tag.
"""

from __future__ import annotations

import socket
import struct
import uuid
from typing import Any

import can
from can.interfaces.udp_multicast import UdpMulticastBus

IP_MULTICAST_ALL = getattr(socket, "IP_MULTICAST_ALL", 49)  # Linux <netinet/in.h>
RECEIVE_BUFFER = 4 * 1024 * 1024  # bytes; a burst of 22 frames per SYNC from 8 processes must not overflow


class LoopbackMulticastBus(UdpMulticastBus):
    """`udp_multicast` on an IPv4 group, kept on loopback, without the echo of its own frames."""

    def __init__(self, channel: str, port: int = 43113, **kwargs: Any) -> None:
        super().__init__(channel=channel, port=port, hop_limit=0, fd=False, **kwargs)
        sock: socket.socket = self._multicast._socket
        if sock.family != socket.AF_INET:
            raise can.CanInitializationError(f"{channel}: the loopback software bus needs an IPv4 multicast group")
        loopback = socket.inet_aton("127.0.0.1")
        group = socket.inet_aton(channel)
        sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, loopback)
        sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
        sock.setsockopt(socket.IPPROTO_IP, socket.IP_DROP_MEMBERSHIP, group + struct.pack("@I", socket.INADDR_ANY))
        sock.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, group + loopback)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER)
        # Linux delivers every joined group's datagrams to a socket bound to the port unless told
        # otherwise: two software buses (two test runs) on other groups must not hear each other.
        sock.setsockopt(socket.IPPROTO_IP, IP_MULTICAST_ALL, 0)
        self._tag = uuid.uuid4().hex[:12]
        self.channel_info = f"udp_multicast {channel}:{port} on loopback"

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        tagged = can.Message(
            arbitration_id=msg.arbitration_id,
            is_extended_id=msg.is_extended_id,
            is_remote_frame=msg.is_remote_frame,
            dlc=msg.dlc,
            data=msg.data,
            channel=self._tag,
        )
        super().send(tagged, timeout)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        msg, filtered = super()._recv_internal(timeout)
        if msg is not None and msg.channel == self._tag:
            return None, False
        return msg, filtered


def open_bus(interface: str, channel: str, bitrate: int | None = None) -> can.BusABC:
    """The bus named in the compose file; `udp_multicast` means the loopback software bus."""
    if interface == "udp_multicast":
        return LoopbackMulticastBus(channel)
    kwargs: dict[str, Any] = {"interface": interface, "channel": channel}
    if bitrate is not None:
        kwargs["bitrate"] = bitrate
    return can.Bus(**kwargs)
