"""The paper's camera settings, defined once (Scherer et al. 2000, Sec. II).

Every module in ``vision`` takes these from here; nothing else types them.

FRAME_SIZE_PX : int
    256: the CCD frame is 256 x 256 px.
PX_PER_MM : float
    2.14: the 100 mm dish spans 214 px.
FRAME_INTERVAL_S : float
    0.02: 50 frames/s.
EXPOSURE_S : float
    0.01: 1/100 s exposure.
LATTICE_SPACING_PX : float
    20: the paper's scan lines are 20 px apart at PX_PER_MM (Fig. 3).
"""

FRAME_SIZE_PX = 256
PX_PER_MM = 2.14
FRAME_INTERVAL_S = 0.02
EXPOSURE_S = 0.01
LATTICE_SPACING_PX = 20.0
