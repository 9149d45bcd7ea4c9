"""Files in and out: images (:mod:`turb.io.images`: EXR through libturb, PNG/TIFF/JPEG through
Pillow), OpenEXR (:mod:`turb.io.exr`) and video containers (:mod:`turb.io.video`, PyAV)."""
