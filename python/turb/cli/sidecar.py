"""The sidecar ``turb_video.json`` of a frame folder written with ``--wind``: the settings
that fix its frames (a resume must use the same ones), the layers, and the runs so far."""

from __future__ import annotations

import json
import os

from ..io.atomic import write_json
from .flow import flow_metadata, jsonable

#: sidecar of a frame folder written with --wind (settings, layers, runs)
SIDECAR = "turb_video.json"


def sidecar_settings(params, seed, method, tolerance, warp, blur, fmt, half, compression, shape, flow) -> dict:
    """The settings that fix the frames of a folder: a resume must use the same ones."""
    return jsonable({"params": params.as_dict(), "seed": int(seed), "method": method, "tolerance": float(tolerance),
                      "warp": warp, "blur": blur, "format": fmt, "half": bool(half), "compression": compression,
                      "size": f"{shape[1]}x{shape[0]}", "wind": flow["wind"], "fps": flow["fps"],
                      "layers": flow["layers"], "boiling": flow["boiling"]})


def check_sidecar(out_dir: str, settings: dict, start: int) -> dict | None:
    """Before any device work: a resumed run (``start`` > 0) into a folder whose sidecar
    records other settings would splice two different videos; that is an error naming
    the settings that differ. Returns the existing sidecar (or None)."""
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
    return None


def write_sidecar(out_dir: str, settings: dict, sim, start: int, frames: int, old: dict | None, version: str) -> str:
    """Write ``out_dir/turb_video.json`` atomically: settings, the layers, the runs so far."""
    runs = list(old.get("runs", [])) if old else []
    runs.append({"first_frame": int(start), "frames": int(frames)})
    doc = {"turb_version": version, "settings": settings, "flow": flow_metadata(sim), "runs": runs,
           "files": "frame_NNNNNN.<format>, frame t at time t / fps seconds"}
    path = os.path.join(out_dir, SIDECAR)
    # fsynced: a resume checks its settings against this file
    return write_json(path, doc, fsync=True, indent=1)
