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
