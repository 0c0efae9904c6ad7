"""The serial link's states, one enum the backend moves through and anyone can read.

::

    IDLE ──open()──► HANDSHAKE ──manifest agrees, ACK, first SENSORS──► UP
                                                                     │  ▲
                                    no SENSORS for stale_after_periods  │  SENSORS again
                                                                     ▼  │
                        DOWN ◄──port lost, or stale for STALE_RESET_S── STALE
                         │ ▲
            reconnect,   │ │ handshake failed: back off, try again
            handshake ───┘ └──► (HANDSHAKE inside the reconnect) ──► UP

    any state ──close()──► CLOSED

The ``link`` signal and the run summary say only what drivers care about:
:attr:`LinkState.reported` folds the six into ``up``, ``stale`` and ``down``.

>>> LinkState.HANDSHAKE.reported
<LinkState.DOWN: 'down'>
>>> LinkState.STALE == "stale", LinkState.UP.drives
(True, True)
"""

from __future__ import annotations

import enum

__all__ = ["LinkState"]


class LinkState(enum.StrEnum):
    """Where the serial backend's link is; a member equals its string (``"up"``).

    Each member's ``__doc__`` says what the state means.
    """

    IDLE = "idle", "Made but never opened: no port is open."
    HANDSHAKE = (
        "handshake",
        "The port is open and open() waits for the manifest, the ACK and the first SENSORS.",
    )
    UP = "up", "SENSORS arrive within the stale limit; MOTOR frames carry the loop's commands."
    STALE = "stale", "No SENSORS for stale_after_periods: every command is replaced by a stop."
    DOWN = "down", "The port failed, vanished or stayed stale too long: reconnecting with backoff."
    CLOSED = "closed", "close() ran (or open() failed): a stop went out and the port is closed."

    def __new__(cls, value: str, doc: str) -> LinkState:
        member = str.__new__(cls, value)
        member._value_ = value
        member.__doc__ = doc
        return member

    @property
    def reported(self) -> LinkState:
        """What the ``link`` signal says: :attr:`UP`, :attr:`STALE`, else :attr:`DOWN`."""
        return self if self in (LinkState.UP, LinkState.STALE) else LinkState.DOWN

    @property
    def drives(self) -> bool:
        """True when the control loop's commands reach the motors (only :attr:`UP`)."""
        return self is LinkState.UP

    @property
    def connected(self) -> bool:
        """True when a handshake finished on the open port (:attr:`UP` or :attr:`STALE`)."""
        return self in (LinkState.UP, LinkState.STALE)
