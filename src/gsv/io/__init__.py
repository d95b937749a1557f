"""Real data in and out (SPICE kernels, CCSDS OEM/AEM, URDF, ROS bags): the readers and writers
of the ``gsv.io`` contract. Above the analysis layer, below deployments and the CLI; nothing
below imports it."""

__all__: list[str] = []
