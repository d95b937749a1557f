#!/usr/bin/env bash
# Install the peers measured by `make bench` that do not come from PyPI:
# ROS tf2's Python bindings from Debian (python3-tf2), for the system python3.
set -u
if /usr/bin/python3 -c "import tf2_py, rospy, geometry_msgs.msg" 2>/dev/null; then
    exit 0
fi
if [ "$(id -u)" = "0" ] && command -v apt-get >/dev/null; then
    echo "installing python3-tf2 (Debian) for the tf2 peer benchmark..."
    apt-get update -qq >/dev/null 2>&1 || true
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq python3-tf2 >/dev/null 2>&1 \
        || echo "could not install python3-tf2; the tf2 rows will be skipped"
else
    echo "python3-tf2 is not installed and apt-get is not usable; the tf2 rows will be skipped"
fi
exit 0
