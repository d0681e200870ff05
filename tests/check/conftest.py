"""A simulated eye-in-hand cell written as the files of ``calib handeye`` / ``calib check``: a camera
file, one robot poses file and one points file per station (12 for the calibration, 5 new ones on
the untouched cell, the same 5 with the camera bumped by 5 mm on the flange)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import yaml

from calib.io import save_points
from calib.transforms import quaternion_from_transform
from calib_synth.cell import CELL_CAMERA, make_cell

N_CAL, N_NEW = 12, 5
NOISE_PX = 0.3
BUMP_MM = np.array([3.0, -4.0, 0.0])  # 5 mm


def write_cell(folder: Path, seed: int = 3, eye_in_hand: bool = True) -> dict:
    """Write the cell's files into ``folder``; returns the paths and the cell."""
    rng = np.random.default_rng(seed)
    cell = make_cell(rng, N_CAL + N_NEW, eye_in_hand=eye_in_hand)
    bumped_X = cell.X.copy()
    bumped_X[:3, 3] += BUMP_MM
    bumped = dataclasses.replace(cell, X=bumped_X)
    (folder / "camera.yaml").write_text(yaml.safe_dump(CELL_CAMERA.to_dict()))
    rows = ["image,x,y,z,qx,qy,qz,qw"]
    paths = {"cal": [], "new": [], "bumped": []}
    for k in range(N_CAL + N_NEW):
        groups = [("cal", cell)] if k < N_CAL else [("new", cell), ("bumped", bumped)]
        for group, c in groups:
            p, uv = c.pixels(k, NOISE_PX, rng)
            path = folder / group / f"s{k}.txt"
            path.parent.mkdir(exist_ok=True)
            save_points(path, p, uv)
            paths[group].append(path)
        T = cell.world_from_flange[k]
        rows.append(f"s{k}.txt," + ",".join(f"{v:.17g}" for v in (*T[:3, 3], *quaternion_from_transform(T))))
    (folder / "poses.csv").write_text("\n".join(rows) + "\n")
    return {"folder": folder, "camera": folder / "camera.yaml", "poses": folder / "poses.csv", "cell": cell, **paths}


@pytest.fixture(scope="session")
def cell_files(tmp_path_factory):
    return write_cell(tmp_path_factory.mktemp("cell"))
