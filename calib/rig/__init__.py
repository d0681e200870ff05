"""Camera rigs: the extrinsics between N ≥ 2 cameras that see one target in many placements
(stereo heads, several fixed cameras around a station). The parameters and the projection of
every view (:mod:`.model`), the start by a spanning tree of shared placements (:mod:`.start`),
the joint maximum-likelihood fit with the Schur complement and the front door
:func:`calibrate_rig` (:mod:`.solver`), the clustered covariance, jackknife and held-out
prediction (:mod:`.validation`), the result with its stereo pair (:mod:`.result`), the views of
image globs matched by their ``*`` part (:mod:`.matching`) and the files (:mod:`.files`)."""

from .result import RigResult
from .solver import calibrate_rig

__all__ = ["calibrate_rig", "RigResult"]
