"""How far a rig calibration holds: the placement-clustered covariance, the jackknife over
placements, and the held-out prediction ("a board seen by one camera is placed in the others to
within X px rms").

- **Clustered covariance** (the sandwich, clustered by placement): the pixels of one placement
  share its pose and whatever the detector did to that image, so the placements, not the
  pixels, are the independent units. With ``g_k`` the gradient of placement k's squared
  residuals by the shared parameters after its own pose is eliminated
  (``g_k = J_a,kᵀ r_k − W_k V_k⁻¹ J_b,kᵀ r_k``) and S the Schur complement::

      Σ_cl = K / (K − 1) · S⁻¹ (Σ_k g_k g_kᵀ) S⁻¹

- **Jackknife over placements**: the fit again without placement k, for every k whose
  removal leaves the cameras connected, from the full solution;
  ``Σ_jk = (n − 1) / n · Σ_k (a_(k) − ā)(a_(k) − ā)ᵀ``.
- **Held-out prediction**: in the fit without placement k, each camera c that saw k places
  the board alone (its view solved by the single-view solver with the refit's intrinsics),
  and every other camera d that saw k is predicted from it through the refit rig:
  ``project_d(camera_d_from_rig · rig_from_camera_c · camera_c_from_board)`` minus d's observed
  pixels. The headline is the rms over every predicted point.
"""

from __future__ import annotations

import numpy as np

from ..errors import CalibrationError
from ..extrinsics import solve_pose
from ..transforms import invert_transform, rvec_from_matrix
from .model import Observation, RigModel, refine_rig
from .start import check_connected

__all__ = ["clustered_covariance", "leave_one_out", "jackknife_covariance"]


def clustered_covariance(blocks, ga_k: np.ndarray) -> np.ndarray:
    """Σ_cl (P, P) of the shared parameters (module docstring), px² units folded in."""
    U, W, V, _, gb = blocks
    K = len(V)
    Vinv = np.linalg.inv(V)
    Y = np.einsum("kpi,kij->kpj", W, Vinv)
    S = U - np.einsum("kpi,kqi->pq", Y, W)
    g = ga_k - np.einsum("kpi,ki->kp", Y, gb)
    S_inv = np.linalg.inv(S)
    return K / max(K - 1, 1) * S_inv @ (g.T @ g) @ S_inv


def jackknife_covariance(estimates: np.ndarray) -> np.ndarray:
    """Σ_jk (P, P) of the leave-one-out estimates (n, P)."""
    n = len(estimates)
    d = estimates - estimates.mean(axis=0)
    return (n - 1) / n * d.T @ d


def _subset(model: RigModel, drop: int) -> tuple[RigModel, list]:
    """The model without placement ``drop`` (placements renumbered), and the kept placements."""
    kept = [k for k in range(model.n_placements) if k != drop]
    index = {k: i for i, k in enumerate(kept)}
    obs = [Observation(o.camera, index[o.placement], o.p_board_mm, o.uv_px, o.name)
           for o in model.observations if o.placement != drop]
    sub = RigModel(model.cameras, obs, len(kept), model.reference, any(model.names))
    return sub, kept


def _predictions(model: RigModel, a: np.ndarray, k: int) -> list:
    """Held-out residuals (N, 2) px of placement k, each camera placing it for each other
    (module docstring), as (from camera, to camera, residuals)."""
    seen = [i for i, o in enumerate(model.observations) if o.placement == k]
    out = []
    for i in seen:
        o = model.observations[i]
        try:
            pose = solve_pose(o.p_board_mm, o.uv_px, model.camera(a, o.camera), fix_focal=True)
        except CalibrationError:
            continue
        rig_from_board = invert_transform(model.camera_pose(a, o.camera)) @ pose.camera_from_world
        b = np.zeros((model.n_placements, 6))
        b[k] = np.concatenate([rvec_from_matrix(rig_from_board[:3, :3]), rig_from_board[:3, 3]])
        residuals = model.residuals(a, b)
        for j in seen:
            if j != i:
                out.append((o.camera, model.observations[j].camera, residuals[j].reshape(-1, 2)))
    return out


def leave_one_out(model: RigModel, a: np.ndarray, b: np.ndarray) -> dict:
    """The refits without each placement: the jackknife covariance and the held-out prediction.

    Returns
    -------
    dict
        ``estimates`` (n, P) of the refits, ``left_out`` (their placement indices),
        ``covariance_jackknife`` (P, P), ``predictions`` (placement, from camera, to camera,
        rms px, points), ``rms_px`` (over every predicted point) and ``skipped`` (placements whose
        removal disconnects the cameras).
    """
    estimates, left_out, predictions, skipped, squares, count = [], [], [], [], 0.0, 0
    names = [str(c) for c in range(len(model.cameras))]
    for k in range(model.n_placements):
        sub, kept = _subset(model, k)
        try:
            check_connected(sub.observations, names)
        except CalibrationError:
            skipped.append(k)
            continue
        a_k, _, _, _ = refine_rig(sub, a, b[kept])
        estimates.append(a_k)
        left_out.append(k)
        # the full model's layout of a is the subset's: the same cameras and intrinsics
        for c, d, r in _predictions(model, a_k, k):
            e2 = (r * r).sum(axis=1)
            squares, count = squares + float(e2.sum()), count + len(e2)
            predictions.append({"placement": k, "from": c, "to": d, "rms_px": float(np.sqrt(e2.mean())),
                                "points": len(e2)})
    estimates = np.array(estimates).reshape(-1, model.n_shared)
    return {"estimates": estimates, "left_out": left_out, "skipped": skipped, "predictions": predictions,
            "covariance_jackknife": jackknife_covariance(estimates) if len(estimates) > 1 else None,
            "rms_px": float(np.sqrt(squares / count)) if count else None, "points": count}
