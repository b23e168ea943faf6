"""ROS 2 robots as their DDS layer is, written with CycloneDDS's own Python
binding (the `cyclonedds` package, which bundles CycloneDDS 11.0.1), for
the test of the real `zenoh-bridge-ros2dds` (tests/tests/ros2.rs).

One DDS participant serves the robots given. Each robot is a ROS 2 node
`/robotN`, as `rmw_cyclonedds` makes one:

- a reader on `rt/robotN/cmd_vel`, type `geometry_msgs::msg::dds_::Twist_`
  (or `TwistStamped_` for the robots of `--stamped`), reliable;
- a writer on `rt/robotN/odom`, type `nav_msgs::msg::dds_::Odometry_`,
  XCDR1 (as ROS 2 writes it): after each command, the pose integrated from
  the commands so far (odom frame, from the origin) and the command as the
  twist;
- the node's entry in `ros_discovery_info`
  (`rmw_dds_common::msg::dds_::ParticipantEntitiesInfo_`, 16-byte GIDs as
  since Iron), which is how a bridge learns which readers and writers are a
  ROS node's: without it the bridge routes nothing.

Standard output, one JSON object a line: `{"event": "cmd_matched",
"robot": N}` and `{"event": "odom_matched", "robot": N}` once DDS matched
the bridge's writer and reader; then every command as decoded by CycloneDDS,
`{"robot": N, "v": ..., "omega": ..., "twist": [6 numbers], "stamp": [sec,
nanosec] or null, "frame_id": ... or null}`. It runs until it is
terminated, or with `--exit-with-parent` until its standard input closes.
DDS settings come from `--dds-config FILE.xml` or `CYCLONEDDS_URI` (the
test and the `ros2-fake` demo confine them to the loopback interface).
"""

import argparse
import json
import math
import os
import signal
import sys
import threading
import time
from dataclasses import dataclass, field

from cyclonedds.core import Policy, Qos, ReadCondition, SampleState, ViewState, InstanceState, WaitSet
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.annotations import final
from cyclonedds.idl.types import array, float64, int32, sequence, uint8, uint32
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration


# -- the ROS 2 message types, as rosidl names them for DDS ------------------


@dataclass
@final
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32 = 0
    nanosec: uint32 = 0


@dataclass
@final
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time = field(default_factory=Time)
    frame_id: str = ""


@dataclass
@final
class Vector3(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@dataclass
@final
class Twist(IdlStruct, typename="geometry_msgs::msg::dds_::Twist_"):
    linear: Vector3 = field(default_factory=Vector3)
    angular: Vector3 = field(default_factory=Vector3)


@dataclass
@final
class TwistStamped(IdlStruct, typename="geometry_msgs::msg::dds_::TwistStamped_"):
    header: Header = field(default_factory=Header)
    twist: Twist = field(default_factory=Twist)


@dataclass
@final
class Point(IdlStruct, typename="geometry_msgs::msg::dds_::Point_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@dataclass
@final
class Quaternion(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0
    w: float64 = 1.0


@dataclass
@final
class Pose(IdlStruct, typename="geometry_msgs::msg::dds_::Pose_"):
    position: Point = field(default_factory=Point)
    orientation: Quaternion = field(default_factory=Quaternion)


@dataclass
@final
class PoseWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::PoseWithCovariance_"):
    pose: Pose = field(default_factory=Pose)
    covariance: array[float64, 36] = field(default_factory=lambda: [0.0] * 36)


@dataclass
@final
class TwistWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::TwistWithCovariance_"):
    twist: Twist = field(default_factory=Twist)
    covariance: array[float64, 36] = field(default_factory=lambda: [0.0] * 36)


@dataclass
@final
class Odometry(IdlStruct, typename="nav_msgs::msg::dds_::Odometry_"):
    header: Header = field(default_factory=Header)
    child_frame_id: str = ""
    pose: PoseWithCovariance = field(default_factory=PoseWithCovariance)
    twist: TwistWithCovariance = field(default_factory=TwistWithCovariance)


@dataclass
@final
class Gid(IdlStruct, typename="rmw_dds_common::msg::dds_::Gid_"):
    data: array[uint8, 16] = field(default_factory=lambda: [0] * 16)


@dataclass
@final
class NodeEntitiesInfo(IdlStruct, typename="rmw_dds_common::msg::dds_::NodeEntitiesInfo_"):
    node_namespace: str = "/"
    node_name: str = ""
    reader_gid_seq: sequence[Gid] = field(default_factory=list)
    writer_gid_seq: sequence[Gid] = field(default_factory=list)


@dataclass
@final
class ParticipantEntitiesInfo(
    IdlStruct, typename="rmw_dds_common::msg::dds_::ParticipantEntitiesInfo_"
):
    gid: Gid = field(default_factory=Gid)
    node_entities_info_seq: sequence[NodeEntitiesInfo] = field(default_factory=list)


# rmw_dds_common's type hash of ParticipantEntitiesInfo (REP-2016), which
# Iron and later put in the USER_DATA of its reader and writer.
DISCOVERY_TYPE_HASH = "RIHS01_91a0593bacdcc50ea9bdcf849a938b128412cc1ea821245c663bcd26f83c295e"

# XCDR1, the representation ROS 2 writes.
XCDR1 = Policy.DataRepresentation(use_cdrv0_representation=True)


def gid(entity):
    return Gid(data=list(entity.guid.bytes))


def emit(obj, lock=threading.Lock()):
    with lock:
        sys.stdout.write(json.dumps(obj) + "\n")
        sys.stdout.flush()


class Robot:
    """One robot: its command reader, its odometry writer, its pose."""

    def __init__(self, participant, robot_id, stamped):
        self.id = robot_id
        self.stamped = stamped
        ty = TwistStamped if stamped else Twist
        reliable = Qos(
            Policy.Reliability.Reliable(duration(seconds=1)),
            Policy.History.KeepLast(100),
            Policy.DataRepresentation(use_cdrv0_representation=True, use_xcdrv2_representation=True),
        )
        self.reader = DataReader(
            participant, Topic(participant, f"rt/robot{robot_id}/cmd_vel", ty), qos=reliable
        )
        self.writer = DataWriter(
            participant,
            Topic(participant, f"rt/robot{robot_id}/odom", Odometry),
            qos=Qos(Policy.Reliability.Reliable(duration(seconds=1)), Policy.History.KeepLast(10), XCDR1),
        )
        self.x = self.y = self.theta = 0.0
        self.v = self.omega = 0.0
        self.last = None
        self.told = set()

    def matched(self):
        if "cmd" not in self.told and self.reader.get_subscription_matched_status().current_count > 0:
            self.told.add("cmd")
            emit({"event": "cmd_matched", "robot": self.id})
        if "odom" not in self.told and self.writer.get_publication_matched_status().current_count > 0:
            self.told.add("odom")
            emit({"event": "odom_matched", "robot": self.id})

    def take(self):
        for sample in self.reader.take(N=100):
            if not getattr(sample, "sample_info", None) or not sample.sample_info.valid_data:
                continue
            if self.stamped:
                twist, stamp = sample.twist, [sample.header.stamp.sec, sample.header.stamp.nanosec]
                frame_id = sample.header.frame_id
            else:
                twist, stamp, frame_id = sample, None, None
            six = [twist.linear.x, twist.linear.y, twist.linear.z,
                   twist.angular.x, twist.angular.y, twist.angular.z]
            emit({"robot": self.id, "v": six[0], "omega": six[5], "twist": six,
                  "stamp": stamp, "frame_id": frame_id})
            self.drive(six[0], six[5])

    def drive(self, v, omega):
        # The velocity held since the last command moved the robot.
        now = time.monotonic()
        if self.last is not None:
            dt = now - self.last
            self.theta += self.omega * dt
            self.x += self.v * math.cos(self.theta) * dt
            self.y += self.v * math.sin(self.theta) * dt
        self.last, self.v, self.omega = now, v, omega
        t = time.time_ns()
        odom = Odometry(
            header=Header(stamp=Time(sec=t // 1_000_000_000, nanosec=t % 1_000_000_000), frame_id="odom"),
            child_frame_id=f"robot{self.id}/base_link",
            pose=PoseWithCovariance(
                pose=Pose(
                    position=Point(x=self.x, y=self.y),
                    orientation=Quaternion(z=math.sin(self.theta / 2), w=math.cos(self.theta / 2)),
                )
            ),
            twist=TwistWithCovariance(twist=Twist(linear=Vector3(x=v), angular=Vector3(z=omega))),
        )
        self.writer.write(odom)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--domain", type=int, required=True, help="the ROS domain id")
    parser.add_argument("--robots", required=True, help="robot ids, e.g. 1,2,3,4")
    parser.add_argument("--stamped", default="", help="the robots that take TwistStamped")
    parser.add_argument("--dds-config", help="CycloneDDS's XML configuration file")
    parser.add_argument("--exit-with-parent", action="store_true",
                        help="exit when standard input closes")
    args = parser.parse_args()
    if args.dds_config:
        # Read by CycloneDDS when the participant is created, below.
        os.environ["CYCLONEDDS_URI"] = "file://" + os.path.abspath(args.dds_config)
    ids = [int(i) for i in args.robots.split(",") if i]
    stamped = {int(i) for i in args.stamped.split(",") if i}

    participant = DomainParticipant(args.domain)
    robots = [Robot(participant, i, i in stamped) for i in ids]

    # The nodes' entry in ros_discovery_info, as rmw_cyclonedds writes it.
    user_data = Policy.Userdata(f"typehash={DISCOVERY_TYPE_HASH};".encode())
    discovery = DataWriter(
        participant,
        Topic(participant, "ros_discovery_info", ParticipantEntitiesInfo),
        qos=Qos(
            Policy.Reliability.Reliable(duration(seconds=1)),
            Policy.Durability.TransientLocal,
            Policy.History.KeepLast(1),
            user_data,
            XCDR1,
        ),
    )
    info = ParticipantEntitiesInfo(
        gid=gid(participant),
        node_entities_info_seq=[
            NodeEntitiesInfo(
                node_namespace="/",
                node_name=f"robot{r.id}",
                reader_gid_seq=[gid(r.reader)],
                writer_gid_seq=[gid(r.writer)],
            )
            for r in robots
        ],
    )
    discovery.write(info)

    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    if args.exit_with_parent:
        # Standard input closing (the test or the launcher died) ends it.
        threading.Thread(target=lambda: (sys.stdin.read(), stop.set()), daemon=True).start()

    waitset = WaitSet(participant)
    for r in robots:
        waitset.attach(ReadCondition(r.reader, SampleState.Any | ViewState.Any | InstanceState.Any))
    while not stop.is_set():
        waitset.wait(duration(milliseconds=100))
        for r in robots:
            r.matched()
            r.take()


if __name__ == "__main__":
    main()
