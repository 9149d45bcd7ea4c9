"""The sidecar ``turb_video.json`` of a frame folder written by ``turb video``: the settings
that fix its frames (a resume, or any later run into the folder, must use the same ones),
with ``--wind`` the layers, and the runs so far; and the lock that keeps two runs out of
one folder."""

from __future__ import annotations

import json
import os

from ..io.atomic import write_json
from .flow import flow_metadata, jsonable

#: sidecar of a frame folder written by turb video (settings, layers, runs)
SIDECAR = "turb_video.json"


def sidecar_settings(params, seed, method, tolerance, warp, blur, fmt, half, compression, shape, flow,
                     channels=None, sensor=None, wavelengths=None, geometry="spherical") -> dict:
    """The settings that fix the frames of a folder: a resume must use the same ones.
    ``flow`` None (independent frames) records wind, fps, layers and boiling as None;
    ``sensor`` (a dict of turb.Sensor fields) and ``wavelengths`` are recorded when given."""
    f = flow or {}
    return jsonable({"params": params.as_dict(), "seed": int(seed), "method": method, "tolerance": float(tolerance),
                      "warp": warp, "blur": blur, "format": fmt, "half": bool(half), "compression": compression,
                      "size": f"{shape[1]}x{shape[0]}", "channels": None if channels is None else list(channels),
                      "geometry": geometry,
                      "wind": f.get("wind"), "fps": f.get("fps"), "layers": f.get("layers"),
                      "boiling": f.get("boiling"),
                      **({"exposure": f["exposure"]} if f.get("exposure") else {}),
                      **({"sensor": sensor} if sensor is not None else {}),
                      **({"wavelengths": list(wavelengths)} if wavelengths is not None else {})})


class FolderLock:
    """An exclusive, non-blocking flock(2) on the output folder itself (no lock file
    is left behind): two runs into one folder would mix their frames. Released by
    ``close()`` or when the process ends, however it ends."""

    def __init__(self, out_dir: str):
        import fcntl
        self.fd = os.open(out_dir, os.O_RDONLY | os.O_DIRECTORY)
        try:
            fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(self.fd)
            self.fd = -1
            raise OSError(f"output folder {out_dir!r}: another turb video run is writing it; wait for it "
                          f"to end or write to another folder") from None

    def close(self) -> None:
        if self.fd >= 0:
            os.close(self.fd)  # closing the descriptor releases the lock
            self.fd = -1

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def check_sidecar(out_dir: str, settings: dict, start: int) -> dict | None:
    """Before any device work: a run into a folder whose sidecar records other settings
    would splice two different videos (a resume, ``start`` > 0) or leave the first
    run's other frames beside its own (``start`` = 0); both are errors naming the
    settings that differ. Returns the existing sidecar (or None)."""
    path = os.path.join(out_dir, SIDECAR)
    if not os.path.exists(path):
        return None
    try:
        with open(path, encoding="utf-8") as fh:
            old = json.load(fh)
    except (OSError, ValueError):
        old = None
    if start > 0:
        if not isinstance(old, dict) or not isinstance(old.get("settings"), dict):
            raise ValueError(f"--start {start}: {path} is unreadable, so the resumed frames cannot be checked "
                             f"against the first run's settings; remove it to resume anyway")
        differ = sorted(k for k in set(settings) | set(old["settings"])
                        if jsonable(settings.get(k)) != old["settings"].get(k))
        if differ:
            raise ValueError(f"--start {start}: the frames in {out_dir} were made with other settings "
                             f"(differing: {', '.join(differ)}; see {SIDECAR}); resume with the same options "
                             f"or write to another folder")
        return old
    if isinstance(old, dict) and isinstance(old.get("settings"), dict):
        differ = sorted(k for k in set(settings) | set(old["settings"])
                        if jsonable(settings.get(k)) != old["settings"].get(k))
        if differ:
            raise ValueError(f"output folder {out_dir} holds frames made with other settings (differing: "
                             f"{', '.join(differ)}; see {SIDECAR}); write to another folder, or remove it first")
        return old
    return None


def write_sidecar(out_dir: str, settings: dict, sim, start: int, frames: int, old: dict | None, version: str) -> str:
    """Write ``out_dir/turb_video.json`` atomically: settings, the layers, the runs so far."""
    runs = list(old.get("runs", [])) if old else []
    runs.append({"first_frame": int(start), "frames": int(frames)})
    flow = settings.get("wind") is not None
    doc = {"turb_version": version, "settings": settings, "flow": flow_metadata(sim) if flow else None,
           "runs": runs, "files": "frame_NNNNNN.<format>" + (", frame t at time t / fps seconds" if flow else
                                                             ", independent frames")}
    path = os.path.join(out_dir, SIDECAR)
    # fsynced: a resume checks its settings against this file
    return write_json(path, doc, fsync=True, indent=1)
