"""Files in and out: images (:mod:`turb.io.images`: EXR through libturb, PNG/TIFF/JPEG through
Pillow), OpenEXR (:mod:`turb.io.exr`), video containers (:mod:`turb.io.video`, PyAV), and the
one atomic writer every file of the package goes through (:mod:`turb.io.atomic`)."""
