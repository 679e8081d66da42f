"""Cameras: one small interface, four backends (chosen by ``SHEETGAUGE_CAMERA_BACKEND``).

* ``sim``: the simulated station camera (:mod:`sheetgauge.devices.sim_camera`);
* ``opencv``: :class:`cv2.VideoCapture` (UVC webcams and industrial USB cameras with a
  V4L2 driver, or anything else OpenCV opens: a video file, an image sequence, a URL);
* ``folder``: the next image dropped into a folder;
* ``genicam``: GenICam/GenTL cameras through ``harvesters`` and a producer ``.cti``.

Every camera returns 2-D grey frames (``uint8`` or ``uint16``; colour is converted with
OpenCV's BT.601 weights), and every wait is bounded: a backend call that does not return
within ``timeout_s`` raises ``camera_timeout`` and the backend is reopened on the next
grab (a stuck driver call is left to finish in its own thread).
"""

from __future__ import annotations

import os
import queue
import threading
import time
from pathlib import Path

import cv2
import numpy as np

from .errors import DeviceError
from .lineproto import DeviceState

__all__ = ["Camera", "OpenCVCamera", "FolderCamera", "GenICamCamera", "to_grey", "IMAGE_SUFFIXES"]

IMAGE_SUFFIXES = (".png", ".tif", ".tiff", ".bmp", ".jpg", ".jpeg")


def to_grey(frame: np.ndarray) -> np.ndarray:
    """A camera frame -> 2-D grey, keeping 8 or 16 bits."""
    a = np.asarray(frame)
    if a.ndim == 3 and a.shape[2] == 1:
        a = a[:, :, 0]
    if a.ndim == 3:
        code = cv2.COLOR_BGRA2GRAY if a.shape[2] == 4 else cv2.COLOR_BGR2GRAY
        a = cv2.cvtColor(a, code)
    if a.ndim != 2:
        raise ValueError(f"frame of shape {a.shape} is not an image")
    if a.dtype not in (np.uint8, np.uint16):
        if np.issubdtype(a.dtype, np.floating):
            a = np.clip(np.rint(a), 0, 65535)
        a = a.astype(np.uint16 if a.max(initial=0) > 255 else np.uint8)
    return np.ascontiguousarray(a)


class Camera:
    """The interface every backend implements.

    Subclasses implement ``_open``, ``_grab``, ``_close`` and optionally ``_configure``;
    this class bounds every call in time, records the last error and reports state.
    """

    name = "camera"
    backend = "?"

    def __init__(self, *, timeout_s: float = 5.0, exposure: float | None = None, gain: float | None = None):
        self.timeout_s = float(timeout_s)
        self._wanted = (exposure, gain)  # applied after every (re)open
        self.last_error: DeviceError | None = None
        self.last_ok_at: float | None = None
        self.is_open = False
        self.frames = 0
        self.info: dict = {}
        self._lock = threading.Lock()
        self._stuck = False

    # -- helpers ------------------------------------------------------------------
    def _error(self, action: str, detail: str, what: str = "unavailable", status: int = 503) -> DeviceError:
        err = DeviceError(self.name, action, detail, code=f"camera_{what}", http_status=status)
        self.last_error = err
        return err

    def _bounded(self, fn, action: str, timeout_s: float | None = None):
        """Run ``fn()`` in a helper thread and wait at most ``timeout_s`` for it."""
        limit = self.timeout_s if timeout_s is None else timeout_s
        box: queue.Queue = queue.Queue(maxsize=1)

        def run():
            try:
                box.put((True, fn()))
            except BaseException as exc:  # handed to the caller below
                box.put((False, exc))

        threading.Thread(target=run, name=f"camera-{action}", daemon=True).start()
        try:
            ok, value = box.get(timeout=limit)
        except queue.Empty:
            self._stuck = True
            self.is_open = False
            raise self._error(action, f"the {self.backend} camera did not respond within {limit:g} s",
                              "timeout", 504) from None
        if not ok:
            if isinstance(value, DeviceError):
                self.last_error = value
                raise value
            raise self._error(action, f"{type(value).__name__}: {value}", "error", 502) from value
        return value

    # -- the interface ------------------------------------------------------------
    def _open_and_apply(self) -> None:
        self._bounded(self._open, "open")
        self.is_open = True
        self._stuck = False
        if any(v is not None for v in self._wanted):
            self.info["settings"] = self._bounded(lambda: self._configure(*self._wanted), "configure")

    def open(self) -> None:
        with self._lock:
            if not self.is_open:
                self._open_and_apply()

    def close(self) -> None:
        with self._lock:
            if self.is_open:
                try:
                    self._bounded(self._close, "close", timeout_s=min(self.timeout_s, 2.0))
                except DeviceError:
                    pass
            self.is_open = False

    def configure(self, *, exposure: float | None = None, gain: float | None = None) -> dict:
        """Set exposure / gain where the backend supports them (units: the backend's;
        see each backend). Returns what was applied; unsupported knobs are listed as
        ``None``."""
        self.open()
        with self._lock:
            self._wanted = (exposure, gain)
            applied = self._bounded(lambda: self._configure(exposure, gain), "configure")
        self.info["settings"] = applied
        return applied

    def grab(self) -> np.ndarray:
        """One fresh grey frame."""
        if not self._lock.acquire(timeout=self.timeout_s):
            raise self._error("grab", f"another grab held the camera for more than {self.timeout_s:g} s",
                              "busy", 503)
        try:
            if not self.is_open:
                self._open_and_apply()
            frame = self._bounded(self._grab, "grab")
            try:
                frame = to_grey(frame)
            except ValueError as exc:
                raise self._error("grab", str(exc), "error", 502) from None
            self.frames += 1
            self.last_error = None
            self.last_ok_at = time.time()
            return frame
        finally:
            self._lock.release()

    def state(self) -> DeviceState:
        if self._lock.locked():
            st = "busy"
        elif self.last_error is not None:
            st = "error"
        elif self.is_open:
            st = "connected"
        else:
            st = "disconnected"
        return DeviceState(
            name=self.name, kind="camera", backend=self.backend, url=self.describe(), state=st,
            last_error=self.last_error.to_dict() if self.last_error else None,
            last_ok_at=self.last_ok_at, info={"frames": self.frames, **self.info},
        )

    status = state

    def describe(self) -> str:
        return self.backend

    # -- backend hooks ------------------------------------------------------------
    def _open(self) -> None:
        pass

    def _close(self) -> None:
        pass

    def _configure(self, exposure, gain) -> dict:
        return {"exposure": None, "gain": None}

    def _grab(self) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError


class OpenCVCamera(Camera):
    """``cv2.VideoCapture``: a device index (``"0"``), a device path (``/dev/video0``), a
    video file, an image sequence (``frames/img_%03d.png``) or a stream URL.

    ``exposure`` and ``gain`` are passed to ``CAP_PROP_EXPOSURE`` / ``CAP_PROP_GAIN`` in the
    driver's own units (V4L2 UVC: exposure in 100 µs steps, auto exposure switched off
    first). ``flush_frames`` frames are read and dropped before the one returned, because
    UVC drivers queue a few frames: without it the "laser on" frame may have been exposed
    before the laser came on.
    """

    backend = "opencv"

    def __init__(self, device: str | int = 0, *, width: int | None = None, height: int | None = None,
                 flush_frames: int = 2, api: int = cv2.CAP_ANY, **kw):
        super().__init__(**kw)
        self.device = device
        self.width, self.height = width, height
        self.flush_frames = int(flush_frames)
        self.api = api
        self._cap: cv2.VideoCapture | None = None

    def describe(self) -> str:
        return f"opencv:{self.device}"

    def _source(self):
        d = self.device
        if isinstance(d, str) and d.strip().lstrip("-").isdigit():
            return int(d)
        return d

    def _open(self) -> None:
        cap = cv2.VideoCapture(self._source(), self.api)
        if not cap.isOpened():
            cap.release()
            raise self._error("open", f"OpenCV cannot open video device {self.device!r} "
                              "(not connected, in use by another program, or no permission on /dev/video*)")
        if self.width:
            cap.set(cv2.CAP_PROP_FRAME_WIDTH, float(self.width))
        if self.height:
            cap.set(cv2.CAP_PROP_FRAME_HEIGHT, float(self.height))
        cap.set(cv2.CAP_PROP_BUFFERSIZE, 1.0)
        self._cap = cap
        self.info.update({
            "width": int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), "height": int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)),
            "api": cap.getBackendName() if hasattr(cap, "getBackendName") else None,
        })

    def _close(self) -> None:
        if self._cap is not None:
            self._cap.release()
        self._cap = None

    def _configure(self, exposure, gain) -> dict:
        cap = self._cap
        out = {"exposure": None, "gain": None}
        if exposure is not None:
            cap.set(cv2.CAP_PROP_AUTO_EXPOSURE, 1.0)  # V4L2: 1 = manual
            if cap.set(cv2.CAP_PROP_EXPOSURE, float(exposure)):
                out["exposure"] = cap.get(cv2.CAP_PROP_EXPOSURE)
        if gain is not None and cap.set(cv2.CAP_PROP_GAIN, float(gain)):
            out["gain"] = cap.get(cv2.CAP_PROP_GAIN)
        return out

    def _grab(self) -> np.ndarray:
        cap = self._cap
        for _ in range(self.flush_frames):
            if not cap.grab():
                break
        ok, frame = cap.read()
        if not ok or frame is None:
            self._close()
            self.is_open = False
            raise self._error("grab", f"OpenCV returned no frame from {self.device!r} "
                              "(unplugged, or the end of a file/sequence)")
        return frame


class FolderCamera(Camera):
    """Frames are image files dropped into ``folder`` (configured by the operator of the
    station, never taken from a request).

    ``mode="new"``: each grab returns the oldest file (by modification time, then name)
    not returned before, waiting up to ``timeout_s`` for one to appear. ``mode="cycle"``:
    the files in name order, round and round (a demo station). Hidden files, symbolic
    links and anything that does not resolve inside the folder are ignored.
    """

    backend = "folder"

    def __init__(self, folder: str | os.PathLike, *, mode: str = "new", poll_s: float = 0.05,
                 max_pixels: int = 50_000_000, **kw):
        super().__init__(**kw)
        if mode not in ("new", "cycle"):
            raise ValueError(f"folder camera mode must be 'new' or 'cycle', got {mode!r}")
        self.folder = Path(folder)
        self.mode = mode
        self.poll_s = float(poll_s)
        self.max_pixels = int(max_pixels)
        self._seen: set[tuple[str, int]] = set()
        self._cycle_index = 0
        self.last_file: str | None = None

    def describe(self) -> str:
        return f"folder:{self.folder}"

    def _open(self) -> None:
        if not self.folder.is_dir():
            raise self._error("open", f"image folder {str(self.folder)!r} does not exist")

    def _candidates(self) -> list[os.DirEntry]:
        root = self.folder.resolve()
        out = []
        with os.scandir(root) as it:
            for e in it:
                if e.name.startswith(".") or e.is_symlink() or not e.is_file(follow_symlinks=False):
                    continue
                if not e.name.lower().endswith(IMAGE_SUFFIXES):
                    continue
                if Path(e.path).resolve().parent != root:
                    continue
                out.append(e)
        return out

    def _read(self, path: str) -> np.ndarray:
        img = cv2.imread(path, cv2.IMREAD_UNCHANGED)
        if img is None:
            raise self._error("grab", f"{os.path.basename(path)!r} in the image folder is not a readable image",
                              "error", 502)
        if img.shape[0] * img.shape[1] > self.max_pixels:
            raise self._error("grab", f"{os.path.basename(path)!r} has more than {self.max_pixels} pixels",
                              "error", 502)
        self.last_file = os.path.basename(path)
        return img

    def _grab(self) -> np.ndarray:
        deadline = time.monotonic() + max(0.0, self.timeout_s - 0.2)
        while True:
            entries = self._candidates()
            if self.mode == "cycle":
                if entries:
                    entries.sort(key=lambda e: e.name)
                    e = entries[self._cycle_index % len(entries)]
                    self._cycle_index += 1
                    return self._read(e.path)
            else:
                fresh = [(e.stat().st_mtime_ns, e.name, e.path) for e in entries]
                fresh = [f for f in fresh if (f[1], f[0]) not in self._seen]
                if fresh:
                    fresh.sort()
                    mtime, name, path = fresh[0]
                    self._seen.add((name, mtime))
                    return self._read(path)
            if time.monotonic() >= deadline:
                what = "no image" if self.mode == "cycle" else "no new image"
                raise self._error("grab", f"{what} in folder {str(self.folder)!r} within {self.timeout_s:g} s",
                                  "timeout", 504)
            time.sleep(self.poll_s)


class GenICamCamera(Camera):
    """A GenICam camera through ``harvesters`` (``pip install 'sheetgauge[genicam]'``) and
    the vendor's GenTL producer file ``cti_path``. ``device`` selects a camera by serial
    number (default: the first one found). ``exposure`` is ``ExposureTime`` in µs and
    ``gain`` is ``Gain`` in dB (SFNC names)."""

    backend = "genicam"

    def __init__(self, cti_path: str | None, *, device: str | None = None, **kw):
        super().__init__(**kw)
        self.cti_path = cti_path
        self.device = device
        self._h = None
        self._ia = None

    def describe(self) -> str:
        return f"genicam:{self.cti_path}" + (f"#{self.device}" if self.device else "")

    def _open(self) -> None:
        try:
            from harvesters.core import Harvester
        except ImportError:
            raise self._error("open", "the genicam backend needs the optional package 'harvesters': "
                              "pip install 'sheetgauge[genicam]'") from None
        if not self.cti_path:
            raise self._error("open", "no GenTL producer configured (SHEETGAUGE_GENICAM_CTI=/path/to/producer.cti)")
        if not os.path.isfile(self.cti_path):
            raise self._error("open", f"GenTL producer {self.cti_path!r} does not exist")
        h = Harvester()
        h.add_file(self.cti_path)
        h.update()
        if not h.device_info_list:
            h.reset()
            raise self._error("open", f"no GenICam camera found through {self.cti_path!r}")
        try:
            ia = h.create({"serial_number": self.device} if self.device else 0)
        except Exception as exc:
            h.reset()
            raise self._error("open", f"cannot open GenICam camera {self.device or '#0'}: {exc}") from exc
        ia.start()
        self._h, self._ia = h, ia

    def _close(self) -> None:
        if self._ia is not None:
            try:
                self._ia.stop()
            finally:
                self._ia.destroy()
        if self._h is not None:
            self._h.reset()
        self._h = self._ia = None

    def _configure(self, exposure, gain) -> dict:
        nm = self._ia.remote_device.node_map
        out = {"exposure": None, "gain": None}
        if exposure is not None and hasattr(nm, "ExposureTime"):
            if hasattr(nm, "ExposureAuto"):
                nm.ExposureAuto.value = "Off"
            nm.ExposureTime.value = float(exposure)
            out["exposure"] = float(nm.ExposureTime.value)
        if gain is not None and hasattr(nm, "Gain"):
            if hasattr(nm, "GainAuto"):
                nm.GainAuto.value = "Off"
            nm.Gain.value = float(gain)
            out["gain"] = float(nm.Gain.value)
        return out

    def _grab(self) -> np.ndarray:
        ia = self._ia
        # drop a frame already queued, so the one returned is exposed after this call
        try:
            with ia.fetch(timeout=0.001):
                pass
        except Exception:
            pass
        try:
            with ia.fetch(timeout=max(0.1, self.timeout_s - 0.5)) as buf:
                comp = buf.payload.components[0]
                frame = comp.data.reshape(comp.height, comp.width, -1).copy()
                fmt = str(getattr(comp, "data_format", ""))
        except Exception as exc:
            raise self._error("grab", f"GenICam fetch failed: {type(exc).__name__}: {exc}", "timeout", 504) from exc
        if fmt.startswith("Bayer"):
            frame = cv2.cvtColor(frame[:, :, 0], cv2.COLOR_BayerRG2GRAY)
        elif fmt.startswith("RGB") and frame.ndim == 3 and frame.shape[2] >= 3:
            frame = np.ascontiguousarray(frame[:, :, 2::-1])
        return frame
