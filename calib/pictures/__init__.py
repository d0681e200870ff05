"""Pictures of fitted views, whatever solved them: the reprojection record (:mod:`.record`), the one
drawing kit (:mod:`.kit`) and the overlays drawn on the images (:mod:`.overlay`). The solvers' clients
build the records; this package imports no solver."""

from .overlay import GAIN, draw_overlay, write_overlays
from .record import Reprojection

__all__ = ["Reprojection", "GAIN", "draw_overlay", "write_overlays"]
