"""ribbonplan: plan curvature- and torsion-constrained ribbons of channels in 3D printed implants.

All lengths are millimetres and all angles radians.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("ribbonplan")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"
