#!/usr/bin/env python3
"""Writes the concatenated ROS 2 message definitions (the `ros2msg` schema text rosbag2 stores
in MCAP) of the types cf-scan reads and writes, from the single .msg definitions below.

usage: generate.py [--check]     (--check: fail when a written file differs)

The definitions are the upstream .msg files (see README.md) with comments and blank lines
stripped; every other character of a line is upstream's. The concatenation follows rosbag2's
LocalMessageDefinitionSource: the main definition, then, depth first, each dependency not seen
before (a definition's dependencies in sorted order), each after a line of 80 `=` and a line
`MSG: pkg/Type`.
"""
import re
import sys
from pathlib import Path

MSGS = {
    "builtin_interfaces/Time": """
int32 sec
uint32 nanosec
""",
    "std_msgs/Header": """
builtin_interfaces/Time stamp
string frame_id
""",
    "unique_identifier_msgs/UUID": """
uint8[16] uuid
""",
    "geometry_msgs/Point": """
float64 x
float64 y
float64 z
""",
    "geometry_msgs/Point32": """
float32 x
float32 y
float32 z
""",
    "geometry_msgs/Polygon": """
Point32[] points
""",
    "geometry_msgs/Quaternion": """
float64 x 0
float64 y 0
float64 z 0
float64 w 1
""",
    "geometry_msgs/Vector3": """
float64 x
float64 y
float64 z
""",
    "geometry_msgs/Pose": """
Point position
Quaternion orientation
""",
    "geometry_msgs/PoseWithCovariance": """
Pose pose
float64[36] covariance
""",
    "geometry_msgs/Twist": """
Vector3  linear
Vector3  angular
""",
    "geometry_msgs/TwistWithCovariance": """
Twist twist
float64[36] covariance
""",
    "geometry_msgs/Accel": """
Vector3  linear
Vector3  angular
""",
    "geometry_msgs/AccelWithCovariance": """
Accel accel
float64[36] covariance
""",
    "geometry_msgs/AccelWithCovarianceStamped": """
std_msgs/Header header
AccelWithCovariance accel
""",
    "nav_msgs/Odometry": """
std_msgs/Header header
string child_frame_id
geometry_msgs/PoseWithCovariance pose
geometry_msgs/TwistWithCovariance twist
""",
    "autoware_perception_msgs/ObjectClassification": """
uint8 UNKNOWN = 0
uint8 CAR = 1
uint8 TRUCK = 2
uint8 BUS = 3
uint8 TRAILER = 4
uint8 MOTORCYCLE = 5
uint8 BICYCLE = 6
uint8 PEDESTRIAN = 7
uint8 ANIMAL = 8
uint8 HAZARD = 9
uint8 OVER_DRIVABLE = 10
uint8 UNDER_DRIVABLE = 11
uint8 label
float32 probability
""",
    "autoware_perception_msgs/Shape": """
uint8 BOUNDING_BOX=0
uint8 CYLINDER=1
uint8 POLYGON=2
uint8 type
geometry_msgs/Polygon footprint
geometry_msgs/Vector3 dimensions
""",
    "autoware_perception_msgs/TrackedObjectKinematics": """
uint8 UNAVAILABLE=0
uint8 SIGN_UNKNOWN=1
uint8 AVAILABLE=2
geometry_msgs/PoseWithCovariance pose_with_covariance
geometry_msgs/TwistWithCovariance twist_with_covariance
geometry_msgs/AccelWithCovariance acceleration_with_covariance
uint8 orientation_availability
bool is_stationary
""",
    "autoware_perception_msgs/TrackedObject": """
unique_identifier_msgs/UUID object_id
float32 existence_probability
ObjectClassification[] classification
TrackedObjectKinematics kinematics
Shape shape
""",
    "autoware_perception_msgs/TrackedObjects": """
std_msgs/Header header
TrackedObject[] objects
""",
}

# The schema files: ROS 2 type name -> file name.
SCHEMAS = {
    "nav_msgs/msg/Odometry": "nav_msgs__msg__Odometry.msg",
    "geometry_msgs/msg/AccelWithCovarianceStamped": "geometry_msgs__msg__AccelWithCovarianceStamped.msg",
    "autoware_perception_msgs/msg/TrackedObjects": "autoware_perception_msgs__msg__TrackedObjects.msg",
}

PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
              "uint32", "int64", "uint64", "string", "wstring"}


def deps(name):
    """The full names of the message types `name`'s fields use, sorted (rosbag2 keeps a set)."""
    pkg = name.split("/")[0]
    out = set()
    for line in MSGS[name].strip().splitlines():
        typ = re.split(r"[\[<]", line.split()[0])[0]
        if typ in PRIMITIVES or "=" in line.split(None, 1)[1]:
            continue
        out.add(typ if "/" in typ else f"{pkg}/{typ}")
    return sorted(out)


def full_text(ros_type):
    pkg, _, typ = ros_type.split("/")
    top = f"{pkg}/{typ}"
    seen = set()

    def rec(name):
        text = MSGS[name].strip("\n")
        for d in deps(name):
            if d not in seen:
                seen.add(d)
                text += "\n" + "=" * 80 + f"\nMSG: {d}\n" + rec(d)
        return text

    return rec(top) + "\n"


def main():
    here = Path(__file__).resolve().parent
    bad = []
    for ros_type, fname in SCHEMAS.items():
        text = full_text(ros_type)
        p = here / fname
        if "--check" in sys.argv:
            if not p.exists() or p.read_text() != text:
                bad.append(fname)
        else:
            p.write_text(text)
            print(f"wrote {p} ({len(text)} bytes)")
    if bad:
        sys.exit(f"differ from generate.py: {', '.join(bad)}")


if __name__ == "__main__":
    main()
