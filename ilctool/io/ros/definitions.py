"""Definitions of the ROS messages ilctool writes: ``.msg`` texts, type hashes, type names.

Message definitions (:func:`msgdef`) are the concatenated ``.msg`` texts rosbag2 stores (the
top-level definition, then each dependency once after a line of 80 ``=`` and ``MSG: pkg/Type``),
with the type hashes (RIHS01 for ROS 2, MD5 for ROS 1) hard-coded so that writing a log loads
no type store. Parsing ``.msg`` text is left to rosbags (``rosbags.typesys.get_types_from_msg``).
"""

from __future__ import annotations

__all__ = ["MD5", "RIHS01", "STANDARD_TYPES", "msgdef", "normalize_msgtype"]

_SEP = "=" * 80 + "\n"

#: Sub-message texts shared by ROS 1 and ROS 2 (ROS 2 names without ``/msg/``).
_COMMON: dict[str, str] = {
    "geometry_msgs/Point": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Vector3": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Quaternion": "float64 x\nfloat64 y\nfloat64 z\nfloat64 w\n",
    "geometry_msgs/Pose": "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n",
    "geometry_msgs/Transform": (
        "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n"
    ),
    "geometry_msgs/Twist": "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular\n",
    "geometry_msgs/PoseWithCovariance": "geometry_msgs/Pose pose\nfloat64[36] covariance\n",
    "geometry_msgs/TwistWithCovariance": "geometry_msgs/Twist twist\nfloat64[36] covariance\n",
    "geometry_msgs/PoseStamped": "std_msgs/Header header\ngeometry_msgs/Pose pose\n",
    "geometry_msgs/PointStamped": "std_msgs/Header header\ngeometry_msgs/Point point\n",
    "geometry_msgs/TransformStamped": (
        "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform\n"
    ),
    "tf2_msgs/TFMessage": "geometry_msgs/TransformStamped[] transforms\n",
    "nav_msgs/Odometry": (
        "std_msgs/Header header\nstring child_frame_id\n"
        "geometry_msgs/PoseWithCovariance pose\ngeometry_msgs/TwistWithCovariance twist\n"
    ),
    "trajectory_msgs/MultiDOFJointTrajectory": (
        "std_msgs/Header header\nstring[] joint_names\n"
        "trajectory_msgs/MultiDOFJointTrajectoryPoint[] points\n"
    ),
    "std_msgs/MultiArrayDimension": "string label\nuint32 size\nuint32 stride\n",
    "std_msgs/MultiArrayLayout": "std_msgs/MultiArrayDimension[] dim\nuint32 data_offset\n",
    "std_msgs/Float64MultiArray": "std_msgs/MultiArrayLayout layout\nfloat64[] data\n",
    "std_msgs/Int32": "int32 data\n",
    "std_msgs/Float64": "float64 data\n",
    "std_msgs/String": "string data\n",
    # Crazyswarm2 (crazyflie_interfaces/msg/FullState.msg): the full-state setpoint of
    # ``cmd_full_state``; ``twist.angular`` carries the body rates.
    "crazyflie_interfaces/FullState": (
        "std_msgs/Header header\ngeometry_msgs/Pose pose\ngeometry_msgs/Twist twist\n"
        "geometry_msgs/Vector3 acc\n"
    ),
}

_ROS2: dict[str, str] = {
    **_COMMON,
    "std_msgs/Header": "builtin_interfaces/Time stamp\nstring frame_id\n",
    "builtin_interfaces/Time": "int32 sec\nuint32 nanosec\n",
    "builtin_interfaces/Duration": "int32 sec\nuint32 nanosec\n",
    "trajectory_msgs/MultiDOFJointTrajectoryPoint": (
        "geometry_msgs/Transform[] transforms\ngeometry_msgs/Twist[] velocities\n"
        "geometry_msgs/Twist[] accelerations\nbuiltin_interfaces/Duration time_from_start\n"
    ),
}

_ROS1: dict[str, str] = {
    **_COMMON,
    "std_msgs/Header": "uint32 seq\ntime stamp\nstring frame_id\n",
    "trajectory_msgs/MultiDOFJointTrajectoryPoint": (
        "geometry_msgs/Transform[] transforms\ngeometry_msgs/Twist[] velocities\n"
        "geometry_msgs/Twist[] accelerations\nduration time_from_start\n"
    ),
}

#: ROS 2 type hashes (``type_description_hash``), as ``rosbags`` computes them (Humble store).
RIHS01: dict[str, str] = {
    "geometry_msgs/msg/PoseStamped":
        "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8",
    "geometry_msgs/msg/PointStamped":
        "RIHS01_4c0296af86e01e562e9e0405d138a01537247580076c58ea38d7923ac1045897",
    "geometry_msgs/msg/TransformStamped":
        "RIHS01_0a241f87d04668d94099cbb5ba11691d5ad32c2f29682e4eb5653424bd275206",
    "tf2_msgs/msg/TFMessage":
        "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087",
    "nav_msgs/msg/Odometry":
        "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0",
    "trajectory_msgs/msg/MultiDOFJointTrajectory":
        "RIHS01_3a18fd095292a65cfde8833c72985a30af981f3ec44494655c6267262b443a4a",
    "std_msgs/msg/Float64MultiArray":
        "RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f",
    "std_msgs/msg/Int32":
        "RIHS01_b6578ded3c58c626cfe8d1a6fb6e04f706f97e9f03d2727c9ff4e74b1cef0deb",
    "std_msgs/msg/Float64":
        "RIHS01_705ba9c3d1a09df43737eb67095534de36fd426c0587779bda2bc51fe790182a",
    "std_msgs/msg/String":
        "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18",
    "crazyflie_interfaces/msg/FullState":
        "RIHS01_bd2e17994c6bec891c6ea8232010a47ecd291bc282ef452814229fd9297ba56f",
}

#: ROS 1 MD5 sums of the same types.
MD5: dict[str, str] = {
    "geometry_msgs/msg/PoseStamped": "d3812c3cbc69362b77dc0b19b345f8f5",
    "geometry_msgs/msg/PointStamped": "c63aecb41bfdfd6b7e1fac37c7cbe7bf",
    "geometry_msgs/msg/TransformStamped": "b5764a33bfeb3588febc2682852579b0",
    "tf2_msgs/msg/TFMessage": "94810edda583a504dfda3829e70d7eec",
    "nav_msgs/msg/Odometry": "cd5e73d190d741a2f92e81eda573aca7",
    "trajectory_msgs/msg/MultiDOFJointTrajectory": "ef145a45a5f47b77b7f5cdde4b16c942",
    "std_msgs/msg/Float64MultiArray": "4b7d974086d4060e7db4613a7e6c3ba4",
    "std_msgs/msg/Int32": "da5909fbe378aeaf85e547e830cc1bb7",
    "std_msgs/msg/Float64": "fdb28210bfa9d7c91146260178d9a584",
    "std_msgs/msg/String": "992ce8a1687cec8c8bd883ec73ca41d1",
    "crazyflie_interfaces/msg/FullState": "710c46575863b90cc689d2b26fefeb38",
}

_PRIMITIVE_PREFIXES = ("bool", "byte", "char", "int", "uint", "float", "string", "time",
                       "duration")


def normalize_msgtype(name: str) -> str:
    """``pkg/Type`` or ``pkg/msg/Type`` -> ``pkg/msg/Type``."""
    parts = name.strip().split("/")
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    return name.strip()


def _short(msgtype: str) -> str:
    parts = msgtype.split("/")
    return f"{parts[0]}/{parts[-1]}" if len(parts) == 3 else msgtype


def _deps(text: str) -> list[str]:
    out = []
    for line in text.splitlines():
        typ = line.split()[0].split("[")[0]
        if "/" in typ and not typ.startswith(_PRIMITIVE_PREFIXES):
            out.append(typ)
    return out


def msgdef(msgtype: str, ros_version: int = 2) -> str:
    """The concatenated message definition text of ``msgtype`` as rosbag2 / ROS 1 store it.

    Dependencies follow in depth-first order of first use, each once, after a separator line of
    80 ``=`` and ``MSG: pkg/Type``.
    """
    table = _ROS2 if ros_version == 2 else _ROS1
    top = _short(normalize_msgtype(msgtype))
    if top not in table:
        raise KeyError(msgtype)
    seen: list[str] = []

    def visit(name: str) -> None:
        for dep in _deps(table[name]):
            if dep not in seen:
                seen.append(dep)
                visit(dep)

    visit(top)
    parts = [table[top]]
    parts += [f"{_SEP}MSG: {dep}\n{table[dep]}" for dep in seen]
    return "".join(parts)



#: Standard ROS message types both the vectorised decoder and the encoder handle.
STANDARD_TYPES: tuple[str, ...] = (
    "geometry_msgs/msg/PoseStamped",
    "geometry_msgs/msg/PointStamped",
    "geometry_msgs/msg/TransformStamped",
    "tf2_msgs/msg/TFMessage",
    "nav_msgs/msg/Odometry",
    "trajectory_msgs/msg/MultiDOFJointTrajectory",
    "std_msgs/msg/Float64MultiArray",
    "std_msgs/msg/Int32",
    "std_msgs/msg/Float64",
)
