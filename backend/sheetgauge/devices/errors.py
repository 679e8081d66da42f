"""Device errors: every one names the device, what it was asked and what happened.

The API maps a :class:`DeviceError` to its ``http_status`` and ``code`` unchanged, so
the codes here are part of the REST contract (stable snake_case):

=====================  ======  ========================================================
code                   status  meaning
=====================  ======  ========================================================
``device_busy``        409     another capture is running on this station
``laser_no_answer``    504     the laser module did not answer within the timeout
``laser_bad_reply``    502     the laser answered something that is not the protocol
``laser_port_missing`` 503     the laser's serial port does not exist / cannot open
``laser_disconnected`` 503     the port went away during the exchange (cable pulled)
``laser_refused``      502     the laser answered ``ERR`` (interlock open, over-temp…)
``displacement_*``     …       the same for the displacement sensor
``camera_unavailable`` 503     the camera cannot be opened / is not there
``camera_timeout``     504     no frame within the timeout
``camera_error``       502     the camera returned an error or an unusable frame
``device_not_configured`` 503  the station has no such device configured
=====================  ======  ========================================================
"""

from __future__ import annotations

__all__ = ["DeviceError", "DeviceBusy"]


class DeviceError(RuntimeError):
    """A device could not do what it was asked.

    Parameters
    ----------
    device : name of the device (``"laser"``, ``"camera"``, ``"displacement"``).
    action : what it was asked (``"on"``, ``"grab"``, ``"open /dev/ttyUSB0"``…).
    detail : what happened, in words a person can act on.
    code : stable snake_case error code (see the module docstring).
    http_status : the status the API answers with.
    """

    def __init__(self, device: str, action: str, detail: str, *, code: str, http_status: int = 503):
        self.device = device
        self.action = action
        self.detail = detail
        self.code = code
        self.http_status = http_status
        super().__init__(f"{device}: {action}: {detail}")

    def to_dict(self) -> dict:
        return {"device": self.device, "action": self.action, "detail": self.detail, "code": self.code}


class DeviceBusy(DeviceError):
    """Another capture holds the station."""

    def __init__(self, station: str, detail: str = "another capture is in progress; try again when it is done"):
        super().__init__(f"station {station}", "capture", detail, code="device_busy", http_status=409)
