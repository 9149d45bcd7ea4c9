"""The random-blur tests' scenes beyond the presets (test_blur_random.py, docs/blur.md)."""

import turb


def short_path():
    """D/r0 = 5 at 20 m, theta0 = 12.7 px: layered screens shared by the patches, the patch layout."""
    b = turb.Params(cn2=1e-12, distance=20.0, focal_length=0.3, f_number=5.6, pixel_pitch=4e-6, height=4)
    return b.replace(cn2=1e-12 * (5.0 / b.d_over_r0) ** (5 / 3))


def long_focal():
    """f = 1 m, f/8, 5 um pixels, 1 km, Cn^2 = 1e-14: D/r0 3.07, f theta_D = 25 px."""
    return turb.Params(cn2=1e-14, distance=1000.0, focal_length=1.0, f_number=8.0, wavelength=550e-9,
                       pixel_pitch=5e-6, height=4)
