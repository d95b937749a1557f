"""Real data in and out (SPICE kernels, CCSDS OEM/AEM, URDF, ROS bags): the readers and writers
of the ``gsv.io`` contract. Above the analysis layer, below deployments and the CLI; nothing
below imports it.

Units are SI inside gsv; readers convert at the boundary. A bad file raises
:class:`FormatError` (a :class:`gsv.GSVError` and ``ValueError``) naming the file, the line or
record, and what was expected.
"""

from ._aem import AemSegment, AttitudeEphemeris, read_aem, write_aem
from ._format import FormatError
from ._oem import OemSegment, OrbitEphemeris, read_oem, write_oem

__all__: list[str] = ["FormatError"]
__all__ += ["AemSegment", "AttitudeEphemeris", "OemSegment", "OrbitEphemeris", "read_aem",
            "read_oem", "write_aem", "write_oem"]
