"""pymavlink's MAVLink 2 common dialect, imported the one safe way.

pymavlink picks MAVLink 1 or 2 from the ``MAVLINK20`` environment variable when it is
first imported, and its v1 encoders crash on MAVLink 2 extension fields. Everything in
the mock imports the dialect from here, so the variable is always set first.
"""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"

from pymavlink.dialects.v20 import common as mav

MAVLink = mav.MAVLink
MAVLinkMessage = mav.MAVLink_message
MAVError = mav.MAVError

__all__ = ["MAVError", "MAVLink", "MAVLinkMessage", "mav"]
