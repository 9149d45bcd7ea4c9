"""The dataset config's depth checks (simulator_options.depth, dataset/depth.py), registered in
config.VALIDATORS: what depth scenes do not render first, the per-image depth files after
the images' own check. Both run before any file is written."""

from .config import VALIDATORS, _err
from .depth import depth_file_of, read_depth_file
from .sampling import _load_source


def check_combination(cfg, ctx):
    """Config check (config.VALIDATORS, first): what depth scenes do not render, refused by name."""
    opts = cfg["simulator_options"]
    if opts.get("depth") is None:
        return []
    if cfg.get("clip") is not None:
        raise _err("clip", "clips with simulator_options.depth: frozen flow with depth is not built "
                           "(docs/depth.md)")
    for k in ("wind", "exposure"):
        if opts.get(k) is not None and opts.get(k) != 0:
            raise _err(f"simulator_options.{k}", "with simulator_options.depth: frozen flow and exposure "
                                                 "with depth are not built (docs/depth.md)")
    if opts.get("blur") not in (None, "none", "auto", "mean"):
        raise _err("simulator_options.blur", f"{opts['blur']!r} with simulator_options.depth: a depth scene "
                                             'renders the mean blur of each range or none (docs/depth.md, '
                                             '"Blur with depth"); use "mean", "auto" or "none"')
    if cfg["method"] not in ("exact", "two_scale"):
        raise _err("method", f"{cfg['method']!r} with simulator_options.depth: depth needs \"exact\"")
    if opts.get("geometry") == "paper":
        raise _err("simulator_options.geometry", '"paper" with simulator_options.depth: the two-range physics '
                                                 'is the spherical geometry')
    return []


def check_files(cfg, ctx):
    """Config check (config.VALIDATORS, after the images'): with ``"files"``, every source
    image's depth map exists, decodes, has the image's height and width and holds ranges."""
    v = cfg["simulator_options"].get("depth")
    if v is None or v["model"] != "files":
        return []
    for i, src in zip(ctx["origin"], cfg["images"]):
        key = f"images[{i}]"
        try:
            path = depth_file_of(src)
            d, _ = read_depth_file(path, v["scale"])
        except (OSError, ValueError, TypeError, RuntimeError) as e:
            raise _err(f"simulator_options.depth ({key})", str(e)) from None
        shape = _load_source(src, cfg).shape[:2]
        if d.shape != shape:
            raise _err(f"simulator_options.depth ({key})",
                       f"depth map {path!r} is {d.shape[1]}x{d.shape[0]} pixels, its image {src!r} "
                       f"{shape[1]}x{shape[0]}: give one range per pixel of the image")
    return []


VALIDATORS.insert(0, check_combination)
VALIDATORS.append(check_files)
