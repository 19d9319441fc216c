"""Every numerical tolerance of ribbonplan, in one place.

Lengths are millimetres, angles radians. The verifier's tolerances are those of the plan
contract (``FORMATS.md``, "What makes a plan valid").
"""

#: Distances (clearances, entry-plane offsets) may fall short by this much (mm).
DISTANCE_TOLERANCE = 0.01

#: Bounds on steps, curvature, torsion and their totals hold within this relative amount.
RELATIVE_BOUND_TOLERANCE = 1e-6

#: Poses agree with their re-integration from the controls within this (matrix entries).
POSE_TOLERANCE = 1e-6

#: The verifier sweeps every step with cross-sections at most this far apart (mm).
VERIFY_SAMPLE_SPACING = 0.1

#: Curved primitives (cylinders, spheres, disks) become inscribed meshes whose faces lie at
#: most this far inside the true surface (mm).
TESSELLATION_TOLERANCE = 0.005

#: Largest |cos| of the angle between a start tangent and binormal, both normalised.
PERPENDICULAR_TOLERANCE = 1e-6

#: The entry region's points must lie this close to the implant surface (mm).
ENTRY_ON_BOUNDARY_TOLERANCE = 0.05

# ----------------------------------------------------------------------------- the margin ladder
# Every distance a piece of ribbonplan keeps from the implant wall, obstacles and other ribbons
# is one of the functions below, of the scenario's clearance (mm). From the smallest up:
#
#   verifier_floor  <  clearance  <  rrt_distance  <  sqp_distance  <  single_channel_gap
#                                                                   <= design_gap
#
# The verifier judges the exact swept ribbon and accepts a distance that falls short of the
# clearance by the contract's DISTANCE_TOLERANCE. The planners decide on approximations (convex
# hulls of consecutive cross-sections, which miss the swept ribbon by a hull error bounded from
# the limits; linearised constraints), so they keep more than the clearance, on top of each
# piece's hull error: whatever they accept then passes the verifier. Checkers are built with
# the resolved distance; no other module adds a margin of its own. The SQP's two margins on
# other bounds (the exit angle's cosine, the totals) are here for the same reason.

#: What the RRT keeps beyond the clearance (mm), before each piece's hull error: room for coal's
#: distance error and the rounding of propagated poses.
RRT_MARGIN = 0.02

#: What the SQP keeps beyond the clearance (mm), before each piece's hull error. Larger than the
#: RRT's: the SQP meets its linearised constraints only to first order and to the QP's
#: tolerance, and the accepted step is not re-checked piece by piece.
SQP_MARGIN = 0.03

#: What the SQP adds to the cosine of the largest exit angle, so that a linearised exit
#: constraint met to the QP's tolerance still meets the verifier's angle bound.
SQP_EXIT_COSINE_MARGIN = 1e-4

#: The SQP constrains the total curvature and torsion to this fraction less than their
#: bounds: landing the last step on the entry plane (which may lengthen it slightly) then
#: keeps them within the bounds the verifier checks.
SQP_TOTAL_SHRINK = 1e-5

#: What the single-channel baseline leaves between neighbouring channels' dwell segments
#: beyond the clearance (mm). Larger than the RRT's margin plus its hull errors (0.02 + up to
#: 0.025 mm): next to a neighbour exactly ``clearance`` away a channel cannot leave its start
#: (when it was chosen, on multi-ribbon and implant-fig8 with 2 and 3 channels, seeds 0 and
#: 1, many channels failed with 0.05 mm and all were solved with 0.25 mm; the baseline's
#: results with it are in docs/results/baseline.json and docs/results/protocol.json).
SINGLE_CHANNEL_MARGIN = 0.25


def verifier_floor(clearance: float) -> float:
    """The least distance (mm) the verifier accepts for a required ``clearance`` (mm); the
    loader and the RRT hold start poses and dwell segments to it too, so that a start the
    verifier would accept is never refused."""
    return clearance - DISTANCE_TOLERANCE


def rrt_distance(clearance: float) -> float:
    """The distance (mm) the RRT keeps, before each piece's hull error, for ``clearance`` (mm)."""
    return clearance + RRT_MARGIN


def sqp_distance(clearance: float, margin: float = SQP_MARGIN) -> float:
    """The distance (mm) the SQP keeps, before each piece's hull error, for ``clearance`` (mm);
    ``margin`` is the optimizer's setting (:data:`SQP_MARGIN` by default)."""
    return clearance + margin


def sqp_total_bound(total: float) -> float:
    """The bound (rad) the SQP keeps on a total curvature or torsion whose limit is ``total``
    (rad)."""
    return total * (1.0 - SQP_TOTAL_SHRINK)


def single_channel_gap(clearance: float, margin: float = SINGLE_CHANNEL_MARGIN) -> float:
    """The gap (mm) between neighbouring dwell segments of the single-channel baseline for
    ``clearance`` (mm); ``margin`` is :data:`SINGLE_CHANNEL_MARGIN` by default."""
    return clearance + margin


#: What ``ribbonplan design`` leaves beyond the clearance (mm) between a placed dwell segment
#: and the implant wall, obstacles and the other placed segments: the single-channel
#: baseline's margin, so that the RRT can leave every start it places.
DESIGN_MARGIN = SINGLE_CHANNEL_MARGIN


def design_gap(clearance: float, margin: float = DESIGN_MARGIN) -> float:
    """The gap (mm) ``ribbonplan design`` keeps around every dwell segment it places, for
    ``clearance`` (mm)."""
    return clearance + margin
