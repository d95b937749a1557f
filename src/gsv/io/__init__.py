"""Real data in and out (SPICE kernels, CCSDS OEM/AEM, URDF, ROS bags): the readers and writers
of the ``gsv.io`` contract. Above the analysis layer, below deployments and the CLI; nothing
below imports it.

Units are SI inside gsv; readers convert at the boundary. A bad file raises
:class:`FormatError` (a :class:`gsv.GSVError` and ``ValueError``) naming the file, the line or
record, and what was expected.
"""

from ._format import FormatError
from ._ros import TransformIngest, transform_fields
from ._rosbag import read_rosbag, ros_covariance_to_xi
from ._urdf import Joint, JointLimit, Mimic, Robot, read_urdf

__all__: list[str] = ["FormatError"]
__all__ += ["Joint", "JointLimit", "Mimic", "Robot", "read_urdf"]
__all__ += ["TransformIngest", "read_rosbag", "ros_covariance_to_xi", "transform_fields"]
