"""The paper's numerical example (paper 1, section 5, Fig 6): its setup, its printed tables
(eqs 66-67, typed in for comparison only) and the comparison of the derived A, nominal
points and A⁺ with them; plus the report of ``calib slit example``."""

from __future__ import annotations

import itertools

import numpy as np

from ..errors import DegenerateConfigurationError
from ..transforms import make_transform, matrix_from_euler_zyx
from .pose3d import PARAMETERS, SlitSetup


def paper_example_setup(scale: float = 1.0) -> SlitSetup:
    """The setup of section 5 (Fig 6): four sensors on the corner lines of a box.

    Feature lines a1(2, ½, 0)–b1(2, 3/2, 0), a2(½, 2, 0)–b2(3/2, 2, 0), a3(½, 0, 0)–b3(3/2, 0, 0),
    a4(2, 0, −3/2)–b4(2, 0, −½); light planes Y = 1, X = 1, X = 1, Z = −1 (ref frame).

    Parameters
    ----------
    scale : float
        Multiplies every coordinate (the paper gives no unit; 1 reproduces eqs 66–67,
        whose angle columns scale with it).
    """
    lines = np.array([[[2, .5, 0], [2, 1.5, 0]], [[.5, 2, 0], [1.5, 2, 0]], [[.5, 0, 0], [1.5, 0, 0]],
                      [[2, 0, -1.5], [2, 0, -.5]]]) * scale
    planes = np.array([[0, 1, 0, -1], [1, 0, 0, -1], [1, 0, 0, -1], [0, 0, 1, 1]], float)
    planes[:, 3] *= scale
    return SlitSetup(planes, lines)


# The paper's printed tables (eqs 66, 67), typed in from the paper FOR COMPARISON ONLY:
# nothing in the derivation (jacobian, SlitSetup) uses them.
PAPER_EQ66_A = np.array([
    [1, 0, 0, 1, 0, 0], [0, 0, 0, 0, 0, 0], [0, -2, 1, 0, 0, 1],
    [0, 0, 0, 0, 0, 0], [1, 0, 0, 0, 1, 0], [0, -1, 2, 0, 0, 1],
    [0, 0, 0, 0, 0, 0], [1, 0, 0, 0, 1, 0], [0, -1, 0, 0, 0, 1],
    [0, 1, 0, 1, 0, 0], [2, 0, 1, 0, 1, 0], [0, 0, 0, 0, 0, 0]], float)
#: The right-hand column of eq 66: the nominal points X1, Y1, Z1, ..., Z4 (printed).
PAPER_EQ66_V = np.array([2, 1, 0, 1, 2, 0, 1, 0, 0, 2, 0, 1], float)
#: Eq 67, printed in two blocks of six columns (X1..Z2, then X3..Z4).
PAPER_EQ67_A_PINV = np.hstack([
    np.array([[-0.3636, 0, -0.3636, 0, -0.3182, -0.1364],
              [0.2727, 0, -0.7273, 0, -0.1364, 0.2273],
              [0.0909, 0, 0.0909, 0, -0.0455, 0.4091],
              [0.4545, 0, -0.5455, 0, -0.2273, 0.0455],
              [0.4545, 0, 0.4545, 0, 0.7727, 0.0455],
              [0.2727, 0, -0.7273, 0, -0.1364, 0.2273]]),
    np.array([[0, -0.3182, 0.500, 0.3636, 0.6364, 0],
              [0, -0.1364, 0.500, 0.2727, 0.2727, 0],
              [0, -0.0455, 0.500, -0.0909, 0.0909, 0],
              [0, -0.2273, 0.500, 0.5455, 0.4545, 0],
              [0, 0.7727, -0.500, -0.4545, -0.5455, 0],
              [0, -0.1364, 1.500, -0.2727, 0.2727, 0]])])


def row_labels(n_sensors: int) -> list:
    """``["X1", "Y1", "Z1", "X2", ...]``: the rows of A (eq 62)."""
    return [f"{c}{i + 1}" for i in range(n_sensors) for c in "XYZ"]


def compare_with_paper(setup: SlitSetup | None = None, decimals: int = 4) -> dict:
    """Compare the derived A, nominal points and A⁺ of section 5 with the printed eqs 66–67.

    Returns
    -------
    dict
        For each of ``"A"``, ``"v"`` (nominal points) and ``"A_pinv"``: ``{"entries",
        "confirmed", "contradicted": [{"row", "column", "printed", "derived", "why"}]}``;
        A⁺ entries are compared after rounding to ``decimals``. Plus ``"pinv_of_printed_A"``:
        how many printed A⁺ entries the pseudo-inverse of the *printed* A would reproduce.
    """
    setup = paper_example_setup() if setup is None else setup
    rows = row_labels(len(setup))
    out = {}
    contradicted = []
    for i, j in zip(*np.nonzero(np.abs(setup.A - PAPER_EQ66_A) > 1e-9)):
        T = make_transform(matrix_from_euler_zyx(*([1e-6 if j == m else 0.0 for m in range(3)])),
                           [1e-6 if j == m + 3 else 0.0 for m in range(3)])
        fd = (setup.predict(T) - setup.points_nominal).ravel()[i] / 1e-6
        contradicted.append({"row": rows[i], "column": PARAMETERS[j], "printed": float(PAPER_EQ66_A[i, j]),
                             "derived": float(setup.A[i, j]),
                             "why": f"a finite difference of the exact model (eqs 47-49) gives {fd:+.4f}"})
    out["A"] = {"entries": int(setup.A.size), "confirmed": int(setup.A.size - len(contradicted)),
                "contradicted": contradicted}
    v = setup.points_nominal.ravel()
    bad_v = [{"row": rows[i], "printed": float(PAPER_EQ66_V[i]), "derived": float(v[i]),
              "why": f"the point lies on its light plane ({'XYZ'[i % 3]} = {v[i]:g})"}
             for i in np.flatnonzero(np.abs(v - PAPER_EQ66_V) > 1e-9)]
    out["v"] = {"entries": int(v.size), "confirmed": int(v.size - len(bad_v)), "contradicted": bad_v}
    derived = np.round(setup.A_pinv, decimals)
    bad = []
    for i, j in zip(*np.nonzero(np.abs(derived - PAPER_EQ67_A_PINV) > 0.5 * 10.0 ** -decimals)):
        trial = setup.A_pinv.copy()
        trial[i, j] = PAPER_EQ67_A_PINV[i, j]
        dev = trial @ setup.A - np.eye(6)
        k = int(np.argmax(np.abs(dev[i])))
        bad.append({"row": PARAMETERS[i], "column": rows[j], "printed": float(PAPER_EQ67_A_PINV[i, j]),
                    "derived": float(derived[i, j]),
                    "why": f"with the printed value (A+ A)[{PARAMETERS[i]}, {PARAMETERS[k]}] = "
                           f"{trial[i] @ setup.A[:, k]:.4f} instead of {float(i == k):.0f}"})
    out["A_pinv"] = {"entries": int(derived.size), "confirmed": int(derived.size - len(bad)), "contradicted": bad}
    from_printed = np.round(np.linalg.pinv(PAPER_EQ66_A), decimals)
    out["pinv_of_printed_A"] = {"entries": int(derived.size),
                                "reproduced": int(np.sum(np.abs(from_printed - PAPER_EQ67_A_PINV)
                                                         <= 0.5 * 10.0 ** -decimals)),
                                "rank": int(np.linalg.matrix_rank(PAPER_EQ66_A))}
    return out


def _format_row(label: str, values, width: int = 8, decimals: int = 4) -> str:
    return f"{label:6s}" + "".join(f"{v:{width}.{decimals}f}" for v in values)


def example_data() -> dict:
    """Everything ``calib slit example`` reports, as a JSON-ready dict.

    Returns
    -------
    dict
        ``A`` (12, 6) and ``A_pinv`` (6, 12) as lists, ``rank``, ``rows`` (X1 ... Z4),
        ``columns`` (:data:`PARAMETERS`), ``points_nominal`` (4, 3) mm, ``condition_number``,
        ``sensor_block_ranks`` (the rank of each sensor's three rows), ``three_sensor_ranks``
        (rank of A for each three of the four sensors) and ``comparison``
        (:func:`compare_with_paper`).
    """
    setup = paper_example_setup()
    triples = []
    for idx in itertools.combinations(range(len(setup)), 3):
        try:
            rank = SlitSetup(setup.planes[list(idx)], setup.lines[list(idx)]).rank
        except DegenerateConfigurationError as exc:
            rank = exc.rank
        triples.append({"sensors": [i + 1 for i in idx], "rank": rank})
    return {"A": setup.A.tolist(), "A_pinv": setup.A_pinv.tolist(), "rank": setup.rank,
            "rows": row_labels(len(setup)), "columns": list(PARAMETERS),
            "points_nominal": setup.points_nominal.tolist(), "condition_number": setup.condition_number,
            "sensor_block_ranks": [int(np.linalg.matrix_rank(setup.A[3 * i:3 * i + 3])) for i in range(len(setup))],
            "three_sensor_ranks": triples, "comparison": compare_with_paper(setup)}


def example_text(data: dict) -> str:
    """The terminal report of ``calib slit example`` from :func:`example_data`'s dict."""
    A, Ap = np.array(data["A"]), np.array(data["A_pinv"])
    v = np.array(data["points_nominal"]).ravel()
    rows, cols = data["rows"], data["columns"]
    out = ["calib slit example: paper 1, section 5 (Fig 6): four slit sensors on the corner lines of a box",
           ("feature lines (body frame): a1(2, 1/2, 0)-b1(2, 3/2, 0), a2(1/2, 2, 0)-b2(3/2, 2, 0), "
            "a3(1/2, 0, 0)-b3(3/2, 0, 0), a4(2, 0, -3/2)-b4(2, 0, -1/2)"),
           "light planes (ref frame): Y = 1, X = 1, X = 1, Z = -1",
           "",
           "A (eq 66), derived from the geometry (d point / d pose at the nominal pose), beside the printed A and v:",
           f"{'':6s}" + "".join(f"{c:>7s}" for c in cols) + f"{'v':>7s}   | printed A            v",
           ]
    for i, r in enumerate(rows):
        mark = "" if np.allclose(A[i], PAPER_EQ66_A[i]) and abs(v[i] - PAPER_EQ66_V[i]) < 1e-9 else "  <- differs"
        out.append(f"{r:6s}" + "".join(f"{a:7.0f}" for a in A[i]) + f"{v[i]:7.0f}   | "
                   + " ".join(f"{a:2.0f}" for a in PAPER_EQ66_A[i]) + f"  {PAPER_EQ66_V[i]:2.0f}" + mark)
    out.append(f"rank(A) = {data['rank']} ({A.shape[0]} x {A.shape[1]}; independent rows per sensor: "
               f"{', '.join(map(str, data['sensor_block_ranks']))}), condition number "
               f"{data['condition_number']:.4g} (column-equilibrated)")
    out += ["", "A+ = (A^T A)^-1 A^T (eq 67), derived:",
            f"{'':6s}" + "".join(f"{r:>8s}" for r in rows)]
    out += [_format_row(c, Ap[j]) for j, c in enumerate(cols)]
    cmp = data["comparison"]
    out += ["", "the printed tables against the derivation:",
            f"{'table':10s} {'entries':>7s} {'confirmed':>9s}  contradicted (printed -> derived: why)"]
    for key, name in (("A", "A (66)"), ("v", "v (66)"), ("A_pinv", "A+ (67)")):
        c = cmp[key]
        bad = c["contradicted"]
        first = (f"{bad[0].get('row')}{'/' + bad[0]['column'] if 'column' in bad[0] else ''}: "
                 f"{bad[0]['printed']:+g} -> {bad[0]['derived']:+g}: {bad[0]['why']}") if bad else "none"
        out.append(f"{name:10s} {c['entries']:7d} {c['confirmed']:9d}  {first}")
        for b in bad[1:]:
            out.append(f"{'':30s}{b.get('row')}{'/' + b['column'] if 'column' in b else ''}: "
                       f"{b['printed']:+g} -> {b['derived']:+g}: {b['why']}")
    pp = cmp["pinv_of_printed_A"]
    out.append(f"the pseudo-inverse of the printed A (rank {pp['rank']}) reproduces only {pp['reproduced']} of the "
               f"{pp['entries']} printed A+ entries: the printed A+ was computed from the derived A, and the printed "
               "A's two differing signs are misprints")
    full = [t["sensors"] for t in data["three_sensor_ranks"] if t["rank"] == 6]
    out.append("three of the four sensors: rank(A) = " + ", ".join(
        f"{'+'.join(map(str, t['sensors']))}: {t['rank']}" for t in data["three_sensor_ranks"])
        + ("; the paper adds a fourth sensor because three lose rank, which holds for all triples but "
           + " and ".join("+".join(map(str, f)) for f in full) if full else "; no three of them reach rank 6"))
    return "\n".join(out)
