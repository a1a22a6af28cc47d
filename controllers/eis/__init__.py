"""Electronic image stabilization on the MCPU (controllers/eis/eis.py) and its mid-ranging with the mechanics."""
from controllers.eis.eis import (CropGeometry, Eis, EisCrop, EisSettings, MidRanging, MidRangingSettings,
                                 twist_rad)

__all__ = ["CropGeometry", "Eis", "EisCrop", "EisSettings", "MidRanging", "MidRangingSettings", "twist_rad"]
