from pathlib import Path

import numpy as np
import pytest

DATA = Path(__file__).parent / "data"


def sd_distance(x, x_ref, covariance) -> float:
    """Largest |x − x_ref| over the standard deviations sqrt(diag(covariance)): how far an
    estimate is from a reference in units of its own uncertainty."""
    sd = np.sqrt(np.diag(np.asarray(covariance)))
    return float(np.max(np.abs(np.asarray(x) - np.asarray(x_ref)) / sd))


def camera_from_world_vector(camera_from_world) -> np.ndarray:
    """(rvec, t) of a camera_from_world (4, 4), the first six refined parameters."""
    from calib.transforms import rvec_from_matrix

    T = np.asarray(camera_from_world)
    return np.concatenate([rvec_from_matrix(T[:3, :3]), T[:3, 3]])


@pytest.fixture
def data_dir() -> Path:
    return DATA


def willson_log(name: str) -> dict:
    """Parse the blocks of one of Willson's .LOG files.

    Returns a dict mapping the block title ("generation", "basic", "full") to
    {"f", "kappa1", "T" (3,), "R_deg" (Rx, Ry, Rz), "sx", "C" (2,)}.
    """
    import re

    text = (DATA / name).read_text()
    blocks = text.split("-" * 40)
    out = {}
    for block in blocks:
        if "f =" not in block:
            continue
        key = "generation" if "generation" in block else "full" if "full optimization" in block else "basic"
        num = r"([-+0-9.eE]+)"

        def get(pat, block=block):
            return [float(v) for v in re.search(pat, block).groups()]

        out[key] = {
            "f": get(rf"f = {num}")[0],
            "kappa1": get(rf"kappa1 = {num}")[0],
            "T": np.array(get(rf"Tx = {num},\s+Ty = {num},\s+Tz = {num}")),
            "R_deg": np.array(get(rf"Rx = {num},\s+Ry = {num},\s+Rz = {num}")),
            "sx": get(rf"sx = {num}")[0],
            "C": np.array(get(rf"Cx = {num},\s+Cy = {num}")),
        }
    return out


# A simulated eye-in-hand cell written as the files of ``calib handeye`` / ``calib check``: a camera
# file, one robot poses file and one points file per station (12 for the calibration, 5 new ones on
# the untouched cell, the same 5 with the camera bumped by 5 mm on the flange). It lives here, not in
# tests/check/conftest.py: a second module named ``conftest`` would shadow this one for the tests
# that import from it.
N_CAL, N_NEW = 12, 5
NOISE_PX = 0.3
BUMP_MM = np.array([3.0, -4.0, 0.0])  # 5 mm


def write_cell(folder: Path, seed: int = 3, eye_in_hand: bool = True) -> dict:
    """Write the cell's files into ``folder``; returns the paths and the cell."""
    import dataclasses

    import yaml

    from calib.io import save_points
    from calib.transforms import quaternion_from_transform
    from calib_synth.cell import CELL_CAMERA, make_cell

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
