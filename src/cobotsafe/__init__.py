"""cobotsafe: the largest safe speed scaling for a robot near people (combined SSM + PFL, ISO/TS 15066).

The pipeline runs one way: robot state -> segment kinematics (:class:`Segments`) -> kernel
(:func:`scale`, with the labelled human cloud) -> delta and the limiting pair -> trajectory scaling.
"""

from ._core import version as __version__
from .kernel import CRITERIA, SOLVERS, ScaleResult, Segments, scale
from .regions import BodyRegion, body_regions, load_table, region_names
from .contact import ContactModel
from .robot import INERTIA_MODELS, Payload, Robot, scale_robot
from . import human, robots
from .simd import SIMD_PATHS, available_simd_paths, best_simd_path, simd_path
from .simd import _warn_about_request

_warn_about_request()

__all__ = ["CRITERIA", "SOLVERS", "ScaleResult", "Segments", "scale", "__version__", "BodyRegion", "body_regions",
           "load_table", "region_names", "ContactModel", "INERTIA_MODELS", "Payload", "Robot", "robots",
           "scale_robot", "human", "SIMD_PATHS", "available_simd_paths", "best_simd_path", "simd_path"]
