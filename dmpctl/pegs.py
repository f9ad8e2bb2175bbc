"""The pegs of the cell: the thesis's round peg and the DMP lecture's square one, with what depends on them.

A peg type is a fact of the cell (which peg is in the gripper, which hole in the block) that travels with the
files: ``record --peg`` writes it into ``recording.json``, convert carries it into ``peg.json`` beside the
task-space CSVs, fit into ``model.json``, generate into ``manifest.json``, and execute refuses trajectories
made for another peg (:func:`check_peg`). Files that do not name a peg were made with the round one, the
only peg dmpctl had before (:data:`DEFAULT_PEG`).

* **round** (the thesis): Ø 10.2 mm peg, Ø 12 mm hole with a 1 mm × 45° chamfer: 0.9 mm radial clearance.
* **square** (the lecture): a 10 mm square peg with 0.5 mm × 45° chamfers on the edges of its end and on its
  four long edges, a 10.8 mm square hole with a 1 mm × 45° chamfer: 0.4 mm clearance per side. Centred, it
  fits the bore only within ±5.4° of the hole's yaw (below); turned by more it stops on the chamfer, 0.9 mm
  deep at 15°: the orientation has to be corrected before it goes in (:mod:`dmpctl.control.strategies.align`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from dmpctl import scenario

#: What every file means when it does not name a peg.
DEFAULT_PEG = "round"
PEGS = ("round", "square")

# --- the square cell [m] ----------------------------------------------------------------------------------
SQUARE_PEG_SIDE = 0.010
#: 45° chamfer on the four edges of the peg's end (a turned part's usual 0.5 mm): it reaches over the hole's
#: rim edge, so a peg a little off the hole still slides in on it.
SQUARE_PEG_END_CHAMFER = 0.0005
#: The four long edges broken by a 0.5 mm × 45° chamfer (a sharp corner would be the only thing touching a
#: wall when the peg is turned).
SQUARE_PEG_EDGE_CHAMFER = 0.0005
SQUARE_HOLE_SIDE = 0.0108
SQUARE_HOLE_CHAMFER = 0.001


@dataclass(frozen=True)
class Peg:
    """One peg type: ``clearance_m`` between peg and hole wall (radial, or per side), the hole's rim chamfer,
    the chamfer of the peg's end, and ``lateral_tol_m``, the largest distance of an inserted peg tip from the
    hole's axis: the clearance (for the square peg in a corner of the bore, √2 × its clearance per side)
    plus 0.05 mm (the 24-sided round hole is up to 0.05 mm wider; contacts give a few hundredths)."""

    name: str
    clearance_m: float
    chamfer_m: float
    end_chamfer_m: float
    lateral_tol_m: float
    #: diametral clearance [m]: hole diameter − peg diameter (square: hole side − peg side)
    diametral_clearance_m: float = 0.0
    #: the round hole's diameter [m] (None: the square hole)
    hole_diameter_m: float | None = None

    @property
    def capture_m(self) -> float:
        """How far off the hole's axis (towards a wall) the peg's end still reaches the hole's chamfer:
        clearance + the hole's chamfer + the peg's (1.9 mm for both pegs)."""
        return self.clearance_m + self.chamfer_m + self.end_chamfer_m

    @property
    def chamfer_depth_m(self) -> float:
        """How deep the peg's end can get below the rim without being in the bore (both chamfers)."""
        return self.chamfer_m + self.end_chamfer_m


ROUND = Peg(
    "round",
    (scenario.HOLE_DIAMETER - scenario.PEG_DIAMETER) / 2,
    scenario.HOLE_CHAMFER,
    0.0,
    (scenario.HOLE_DIAMETER - scenario.PEG_DIAMETER) / 2 + 0.00005,
    scenario.HOLE_DIAMETER - scenario.PEG_DIAMETER,
    scenario.HOLE_DIAMETER,
)
SQUARE = Peg(
    "square",
    (SQUARE_HOLE_SIDE - SQUARE_PEG_SIDE) / 2,
    SQUARE_HOLE_CHAMFER,
    SQUARE_PEG_END_CHAMFER,
    math.sqrt(2.0) * (SQUARE_HOLE_SIDE - SQUARE_PEG_SIDE) / 2 + 0.00005,
    SQUARE_HOLE_SIDE - SQUARE_PEG_SIDE,
)
_BY_NAME = {p.name: p for p in (ROUND, SQUARE)}

# --- the round hole's diameter (--hole-diameter) ------------------------------------------------------------
#: Largest hole the cell takes, as a multiple of the peg's diameter (beyond it nothing is a peg-in-hole task).
MAX_HOLE_FACTOR = 3.0
#: Largest geometric error of the simulated hole's polygon, as a fraction of the radial clearance (issue 20).
MAX_POLYGON_ERROR = 0.05
#: Most annulus sectors the round hole is built from; with the error bound it sets the tightest clearance.
MAX_SECTORS = 128
#: Sectors of the thesis's Ø 12 mm hole: today's 24 (its polygon is 0.052 mm, 5.8 % of 0.9 mm, too wide at
#: the corners; kept so that the default cell, and make demo's table, do not move).
DEFAULT_SECTORS = 24


def polygon_error_m(diameter_m: float, sectors: int) -> float:
    """How much wider than ``diameter_m`` [m] the hole of ``sectors`` chords tangent to its circle gets at
    their corners (radially): r (1/cos(π/N) − 1); the free radius is never below the nominal one."""
    return diameter_m / 2 * (1.0 / math.cos(math.pi / sectors) - 1.0)


def hole_sectors(diameter_m: float) -> int:
    """Annulus sectors of the round hole of ``diameter_m`` [m]: :data:`DEFAULT_SECTORS` for the thesis's
    Ø 12 mm, else the fewest (a multiple of 8, at least 24) that keep the polygon within
    :data:`MAX_POLYGON_ERROR` of the radial clearance; ValueError (one line) if that needs more than
    :data:`MAX_SECTORS`."""
    if diameter_m == scenario.HOLE_DIAMETER:
        return DEFAULT_SECTORS
    radial = (diameter_m - scenario.PEG_DIAMETER) / 2
    n = 24
    while polygon_error_m(diameter_m, n) > MAX_POLYGON_ERROR * radial:
        n += 8
        if n > MAX_SECTORS:
            raise ValueError(
                f"--hole-diameter {diameter_m * 1000:g} mm: a {(diameter_m - scenario.PEG_DIAMETER) * 1000:g} mm "
                f"diametral clearance needs more than {MAX_SECTORS} sectors to build the hole within "
                f"{MAX_POLYGON_ERROR:.0%} of it; the cell takes {min_hole_diameter_m() * 1000:.3f} mm or more"
            )
    return n


def min_hole_diameter_m() -> float:
    """The tightest round hole the cell builds honestly [m] (:data:`MAX_SECTORS` sectors, rounded up to µm)."""
    # r (1/cos − 1) <= e (r − r_peg)  <=>  r >= e r_peg / (e − (1/cos − 1))
    k = 1.0 / math.cos(math.pi / MAX_SECTORS) - 1.0
    r = MAX_POLYGON_ERROR * scenario.PEG_DIAMETER / 2 / (MAX_POLYGON_ERROR - k)
    return math.ceil(2 * r * 1e6) / 1e6


def round_cell(hole_diameter_m: float | None = None) -> Peg:
    """The round peg in a hole of ``hole_diameter_m`` [m] (None: the thesis's 12 mm, :data:`ROUND` itself).

    The hole keeps its 1 mm × 45° chamfer; an inserted tip may be off the axis by the radial clearance plus
    the default cell's 0.05 mm scaled with the clearance (5.6 % of it: the polygon's ≤ 5 % and contacts)."""
    if hole_diameter_m is None or hole_diameter_m == scenario.HOLE_DIAMETER:
        return ROUND
    check_hole_diameter(hole_diameter_m)
    radial = (hole_diameter_m - scenario.PEG_DIAMETER) / 2
    return Peg("round", radial, scenario.HOLE_CHAMFER, 0.0, radial + 0.00005 * (radial / ROUND.clearance_m),
               hole_diameter_m - scenario.PEG_DIAMETER, float(hole_diameter_m))  # fmt: skip


def check_hole_diameter(hole_diameter_m: float | None, peg_name: str | None = None) -> None:
    """ValueError (one line) for a hole the cell cannot build honestly: not finite, not larger than the peg,
    more than :data:`MAX_HOLE_FACTOR` times it, too tight for :data:`MAX_SECTORS`, or any diameter with the
    square peg (its hole is the lecture's 10.8 mm square)."""
    if hole_diameter_m is None:
        return
    d = float(hole_diameter_m)
    mm = f"--hole-diameter {d * 1000:g} mm"
    if peg_name is not None and peg(peg_name).name != "round":
        raise ValueError(f"{mm}: the {peg(peg_name).name} peg's hole is the lecture's "
                         f"{SQUARE_HOLE_SIDE * 1000:g} mm square; --hole-diameter is the round hole's")  # fmt: skip
    if not math.isfinite(d):
        raise ValueError(f"{mm}: not a diameter")
    if d <= scenario.PEG_DIAMETER:
        raise ValueError(f"{mm}: the hole must be larger than the {scenario.PEG_DIAMETER * 1000:g} mm peg")
    if d > MAX_HOLE_FACTOR * scenario.PEG_DIAMETER:
        raise ValueError(f"{mm}: more than {MAX_HOLE_FACTOR:g} x the {scenario.PEG_DIAMETER * 1000:g} mm peg "
                         f"(at most {MAX_HOLE_FACTOR * scenario.PEG_DIAMETER * 1000:g} mm)")  # fmt: skip
    hole_sectors(d)


def peg(name: str | Peg | None) -> Peg:
    """The peg called ``name`` (None: the default round one; a :class:`Peg`: itself, e.g. a
    :func:`round_cell`); ValueError naming the known ones."""
    if isinstance(name, Peg):
        return name
    key = DEFAULT_PEG if name is None else str(name)
    if key not in _BY_NAME:
        raise ValueError(f"unknown peg {key!r}; known: {', '.join(PEGS)}")
    return _BY_NAME[key]


def square_yaw_tolerance_rad(offset_m: float = 0.0) -> float:
    """Largest yaw [rad] at which the square peg, ``offset_m`` off the axis towards a wall, fits the bore.

    The peg's extent towards a wall turned by θ is ``a cos θ + (a − e) sin θ`` (a = half side, e = edge
    chamfer; the chamfered corner is what reaches out); it fits while that is at most ``b − offset``
    (b = half the hole's side). 5.39° centred.
    """
    a, e = SQUARE_PEG_SIDE / 2, SQUARE_PEG_EDGE_CHAMFER
    b = SQUARE_HOLE_SIDE / 2 - offset_m
    r, phi = math.hypot(a, a - e), math.atan2(a, a - e)
    return max(0.0, math.asin(min(1.0, b / r)) - phi)


def check_peg(found: str | None, expected: str | None, where: str) -> str:
    """The peg both sides agree on; ValueError (one line) if ``found`` (what a file says, None = round) and
    ``expected`` (what the user or the next file says) differ. ``where`` names what ``found`` came from."""
    a, b = peg(found).name, peg(expected).name
    if a != b:
        raise ValueError(f"{where} is for the {a} peg, not the {b} peg (--peg {a} runs it)")
    return a
