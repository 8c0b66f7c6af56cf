"""The project's error tree: bad arguments are ValueError; the rest names who broke what.

Kept small on purpose (python-can's CanError, h11's Local/RemoteProtocolError): callers catch
``SwarmlinkError`` for anything of ours, or the standard base the subclass also derives from.
"""


class SwarmlinkError(Exception):
    """Base of every error swarmlink raises on purpose."""


class ContourError(SwarmlinkError, ValueError):
    """A deployment area or obstacle that is not a simple closed contour with area."""


class ParameterError(SwarmlinkError, ValueError):
    """A controller or simulator parameter outside its allowed range; names the parameter."""


class ScenarioError(SwarmlinkError, ValueError):
    """A scenario file that does not match the schema; names the file, the key and what was expected."""


class ProtocolError(SwarmlinkError):
    """Bytes from a peer that do not decode (a bad MAVLink packet, a garbled CAN frame)."""


class LinkLostError(SwarmlinkError, ConnectionError):
    """A transport a process cannot work without went away (its bus server died, say)."""


class OutputError(SwarmlinkError, OSError):
    """A run folder that cannot be used (a file, not empty, not writable); names the path."""
