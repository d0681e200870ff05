from pathlib import Path

import numpy as np
import pytest

DATA = Path(__file__).parent / "data"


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
        get = lambda pat: [float(v) for v in re.search(pat, block).groups()]
        out[key] = {
            "f": get(rf"f = {num}")[0],
            "kappa1": get(rf"kappa1 = {num}")[0],
            "T": np.array(get(rf"Tx = {num},\s+Ty = {num},\s+Tz = {num}")),
            "R_deg": np.array(get(rf"Rx = {num},\s+Ry = {num},\s+Rz = {num}")),
            "sx": get(rf"sx = {num}")[0],
            "C": np.array(get(rf"Cx = {num},\s+Cy = {num}")),
        }
    return out
