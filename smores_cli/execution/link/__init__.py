"""The hardware link: modules over UDP (``docs/protocol.md``).

``protocol``
    The datagram codec (binary, CRC-32, optional HMAC-SHA256, replay rejection).
``udp_fleet``
    The fleet interface over UDP, fed by the motion-capture stream.
``emulator``
    Virtual modules and a motion-capture stream (``smores emulate``).
``execute``
    ``smores execute``: a routed plan on a fleet file's modules.
"""

__all__ = []
