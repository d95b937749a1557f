"""Real data in and out (SPICE kernels, CCSDS OEM/AEM, URDF, ROS bags): the readers and writers
of the ``gsv.io`` contract. Above the analysis layer, below deployments and the CLI; nothing
below imports it.

Units are SI inside gsv; readers convert at the boundary. A bad file raises
:class:`FormatError` (a :class:`gsv.GSVError` and ``ValueError``) naming the file, the line or
record, and what was expected.
"""

from ._aem import AemSegment, AttitudeEphemeris, read_aem, write_aem
from ._ck import CkSegment, ck_summary, read_ck
from ._fk import read_fk
from ._format import FormatError, FormatWarning
from ._naif import naif_id, naif_name
from ._oem import OemSegment, OrbitEphemeris, read_oem, write_oem
from ._ros import TransformIngest, transform_fields
from ._rosbag import read_rosbag, ros_covariance_to_xi
from ._sclk import SpacecraftClock, read_sclk
from ._spk import SpkSegment, SpkSummary, kernel_comments, read_spk, spk_summary
from ._urdf import Joint, JointLimit, Mimic, Robot, read_urdf

__all__: list[str] = ["FormatError", "FormatWarning"]
__all__ += ["AemSegment", "AttitudeEphemeris", "OemSegment", "OrbitEphemeris", "read_aem",
            "read_oem", "write_aem", "write_oem"]
__all__ += [
    "CkSegment", "SpacecraftClock", "SpkSegment", "SpkSummary", "ck_summary", "kernel_comments",
    "naif_id", "naif_name", "read_ck", "read_fk", "read_sclk", "read_spk", "spk_summary",
]
__all__ += ["Joint", "JointLimit", "Mimic", "Robot", "read_urdf"]
__all__ += ["TransformIngest", "read_rosbag", "ros_covariance_to_xi", "transform_fields"]
