//! The codec: round trips, strictness on every malformed input, and the
//! byte layout documented in docs/PROTOCOL.md.

use protocol::{
    decode, encode, Actuation, AgentDetail, CameraPose, CommandState, ControllerStatus, Counters,
    DecodeError, EmergencyStop, ImageObservations, ImagePoints, ImageSize, Intrinsics,
    LandmarkLayout, LandmarkObservation, Message, NodeDetail, NodeStatus, PixelPoint,
    RobotObservation, RobotPose, RobotState, RobotStatus, Role, TargetImage, VelocityCommand,
    WheelSpeeds, WorldDetail, WorldState, PROTOCOL_VERSION,
};

fn command() -> VelocityCommand {
    VelocityCommand {
        robot_id: 3,
        sequence: 42,
        frame: 41,
        stamp_s: 12.5,
        valid_for_s: 0.5,
        linear_mps: 0.03,
        angular_radps: -0.25,
    }
}

fn observations() -> ImageObservations {
    ImageObservations {
        image_size: ImageSize::new(1280, 960),
        robots: vec![RobotObservation {
            id: 1,
            pixel: PixelPoint::new(640.5, 480.25),
            front: Some(PixelPoint::new(650.0, 470.0)),
        }],
        landmarks: vec![LandmarkObservation {
            id: 100,
            pixel: PixelPoint::new(10.0, 20.0),
        }],
    }
}

fn image_points() -> ImagePoints {
    ImagePoints {
        camera_id: "cam0".into(),
        frame: 7,
        capture_time_s: 1.5,
        observations: observations(),
    }
}

fn world_state() -> WorldState {
    WorldState {
        tick: 3,
        time_s: 0.3,
        robots: vec![RobotState {
            pose: RobotPose {
                id: 1,
                x_m: 0.1,
                y_m: 0.2,
                heading_rad: 0.3,
            },
            linear_mps: 0.01,
            angular_radps: 0.0,
        }],
        camera: CameraPose {
            position_m: [0.0, 0.0, 2.0],
            world_to_camera: [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]],
        },
        intrinsics: Intrinsics {
            focal_px: 1600.0,
            principal_point: [640.0, 480.0],
            image_size: ImageSize::new(1280, 960),
            radial_k1: 0.0,
        },
        landmarks: vec![(100, [0.0, 0.0])],
        lockstep: true,
        views: vec![],
    }
}

fn round_trip<M: Message + PartialEq + std::fmt::Debug>(m: &M) {
    let bytes = encode(m);
    assert_eq!(bytes[0], PROTOCOL_VERSION);
    assert_eq!(bytes[1], M::KIND);
    assert_eq!(&decode::<M>(&bytes).expect("decodes"), m);
    // Every truncation is an error, never a panic.
    for n in 0..bytes.len() {
        assert!(
            decode::<M>(&bytes[..n]).is_err(),
            "{} truncated to {n} bytes decoded",
            M::NAME
        );
    }
    let mut longer = bytes.clone();
    longer.push(0);
    assert_eq!(
        decode::<M>(&longer),
        Err(DecodeError::TrailingBytes {
            message: M::NAME,
            count: 1
        })
    );
    let mut other = bytes.clone();
    other[0] = PROTOCOL_VERSION + 1;
    assert_eq!(
        decode::<M>(&other),
        Err(DecodeError::UnknownVersion {
            got: PROTOCOL_VERSION + 1
        })
    );
}

#[test]
fn every_message_round_trips_strictly() {
    round_trip(&command());
    round_trip(&image_points());
    round_trip(&world_state());
    round_trip(&Actuation {
        robot_id: 2,
        sequence: 9,
        frame: Some(4),
        wheels: WheelSpeeds {
            left_radps: 1.0,
            right_radps: -1.0,
        },
    });
    round_trip(&TargetImage {
        observations: observations(),
        layout: Some(LandmarkLayout {
            ids: [100, 101, 102, 103],
            size_m: Some([1.0, 1.0]),
            aspect_ratio: 1.0,
        }),
    });
    round_trip(&ControllerStatus {
        frame: 1,
        capture_time_s: 0.1,
        step: 1,
        homography: Some([1.0, 0.0, 0.0, 0.0]),
        target_homography: None,
        scale: Some(1.0),
        rotation: Some(0.0),
        formation_error_percent: Some(3.0),
        distance_error_percent: Some(2.0),
        robots: vec![RobotStatus {
            id: 1,
            status: CommandState::Active,
            linear_mps: 0.01,
            angular_radps: 0.1,
            rho: Some(0.1),
            alpha: None,
            desired_px: Some([320.0, 240.0]),
            desired_floor: Some([0.5, 0.25]),
            floor: Some([0.4, 0.2]),
            heading_rad: Some(0.3),
            held_by: Some(3),
        }],
        missing: vec![2],
        unknown: vec![],
        offline: vec![],
        error: None,
        stalled_s: Some(21.5),
        estopped: true,
        motion: Some(protocol::MotionStatus {
            phase: protocol::MotionPhase::Moving,
            path_time_s: 12.5,
            centre_m: [0.5, 0.75],
            rotation_rad: 0.4,
        }),
        positioning: Some(protocol::PositioningStatus {
            done: false,
            remaining: 2,
            worst_distance_m: 0.12,
            worst_heading_deg: 35.0,
        }),
        counters: Counters {
            received: 5,
            invalid: 1,
            dropped: 0,
            sent: 4,
        },
    });
    round_trip(&agent_status());
    round_trip(&camera_image());
    round_trip(&protocol::UnitMotion {
        robot_id: 7,
        frame: 12,
        stamp_s: 1.25,
        valid_for_s: 0.3,
        ahead_m: -0.5,
        left_m: 0.0,
        camera_id: "uav-2".into(),
        scale_refs: vec![],
        neighbours: vec![],
    });
}

fn camera_image() -> protocol::CameraImage {
    protocol::CameraImage {
        camera_id: "cam0".into(),
        frame: 7,
        capture_time_s: 0.7,
        width: 640,
        height: 480,
        format: protocol::ImageFormat::Jpeg,
        data: vec![0xff, 0xd8, 0xff, 0xd9],
    }
}

#[test]
fn camera_image_layout_and_refusals() {
    let bytes = encode(&camera_image());
    // version, kind 8, "cam0", frame 7, 0.7, 640, 480, jpeg, 4 bytes.
    let mut want = vec![PROTOCOL_VERSION, 8, 4];
    want.extend(b"cam0");
    want.push(7);
    want.extend(0.7f64.to_le_bytes());
    want.extend([0x80, 0x05, 0xe0, 0x03, 0x00, 0x04, 0xff, 0xd8, 0xff, 0xd9]);
    assert_eq!(bytes, want);
    let mut empty = camera_image();
    empty.data.clear();
    assert!(decode::<protocol::CameraImage>(&encode(&empty)).is_err());
    let mut zero = camera_image();
    zero.width = 0;
    assert!(decode::<protocol::CameraImage>(&encode(&zero)).is_err());
}

fn agent_status() -> NodeStatus {
    NodeStatus {
        role: Role::Agent,
        id: "3".into(),
        counters: Counters {
            received: 5,
            invalid: 0,
            dropped: 1,
            sent: 4,
        },
        detail: NodeDetail::Agent(AgentDetail {
            accepted: 4,
            stale: 1,
            out_of_order: 0,
            sequence_jumps: 0,
            invalid: 0,
            wrong_robot: 0,
            watchdog_stops: 2,
            ahead: 0,
            clock_offset_us: Some(-1500),
            estopped: false,
            odometry: None,
            odometry_invalid: 0,
        }),
        problem: None,
        final_report: true,
    }
}

/// The node-status example of docs/PROTOCOL.md: enums as their varint
/// discriminant (role agent = 2, detail agent = 3), then the fields.
#[test]
fn node_status_layout_matches_protocol_md() {
    let bytes = encode(&agent_status());
    let want = [
        PROTOCOL_VERSION,
        7,
        2, // role: agent
        1,
        b'3', // id "3"
        5,
        0,
        1,
        4, // counters
        3, // detail: agent
        4,
        1,
        0,
        0,
        0,
        0,
        2, // accepted, stale, out_of_order, sequence_jumps, invalid, wrong_robot, watchdog_stops
        0, // ahead
        1,
        0xb7,
        0x17, // clock_offset_us: Some(-1500), zigzag 2999 as a varint
        0,    // estopped: false
        0,    // odometry: none
        0,    // odometry_invalid
        0,    // problem: none
        1,    // final_report
    ];
    assert_eq!(bytes, want);
    assert_documented(&bytes);
}

/// A status whose detail belongs to another role is refused, and a
/// robot's command state is its discriminant on the wire.
#[test]
fn node_status_role_and_detail_must_agree() {
    let mut s = agent_status();
    s.detail = NodeDetail::World(WorldDetail::default());
    assert!(matches!(
        decode::<NodeStatus>(&encode(&s)),
        Err(DecodeError::Invalid { .. })
    ));
    let states = [
        CommandState::Active,
        CommandState::Missing,
        CommandState::NoHeading,
        CommandState::OffFloor,
        CommandState::Halted,
        CommandState::Offline,
        CommandState::Deadlock,
        CommandState::Predicted,
        CommandState::OutOfArena,
        CommandState::EStopped,
        CommandState::Leader,
    ];
    for (code, state) in states.into_iter().enumerate() {
        assert_eq!(
            postcard::to_allocvec(&state).expect("encodes"),
            [code as u8]
        );
    }
    assert_eq!(
        serde_json::to_string(&CommandState::NoHeading).expect("json"),
        "\"no-heading\""
    );
    assert_eq!(
        serde_json::to_string(&CommandState::OutOfArena).expect("json"),
        "\"out-of-arena\""
    );
    assert_eq!(
        serde_json::to_string(&CommandState::EStopped).expect("json"),
        "\"e-stopped\""
    );
}

/// The emergency stop's layout (docs/PROTOCOL.md): engaged, the stamp, the
/// reason; a non-finite stamp or an over-long reason is refused.
#[test]
fn emergency_stop_layout_and_refusals() {
    let stop = EmergencyStop {
        engaged: true,
        stamp_s: 1.5,
        reason: "op".into(),
    };
    let bytes = encode(&stop);
    let mut want = vec![PROTOCOL_VERSION, 9, 1];
    want.extend(1.5f64.to_le_bytes());
    want.extend([2, b'o', b'p']);
    assert_eq!(bytes, want);
    assert_documented(&bytes);
    assert_eq!(decode::<EmergencyStop>(&bytes), Ok(stop.clone()));
    let mut nan = stop.clone();
    nan.stamp_s = f64::NAN;
    assert_eq!(
        decode::<EmergencyStop>(&encode(&nan)),
        Err(DecodeError::NonFinite("EmergencyStop"))
    );
    let mut long = stop;
    long.reason = "x".repeat(protocol::operator_to_agent::MAX_ESTOP_REASON + 1);
    assert!(matches!(
        decode::<EmergencyStop>(&encode(&long)),
        Err(DecodeError::Invalid { .. })
    ));
}

#[test]
fn wrong_kind_and_garbage_are_errors() {
    let bytes = encode(&command());
    assert!(matches!(
        decode::<ImagePoints>(&bytes),
        Err(DecodeError::WrongKind { got: 2, .. })
    ));
    assert_eq!(
        decode::<VelocityCommand>(&[]),
        Err(DecodeError::TooShort(0))
    );
    // Random garbage after a valid header never panics.
    let mut state = 12345u64;
    for len in 0..200 {
        let mut b = vec![PROTOCOL_VERSION, ImagePoints::KIND];
        for _ in 0..len {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            b.push((state >> 33) as u8);
        }
        let _ = decode::<ImagePoints>(&b);
        b[1] = WorldState::KIND;
        let _ = decode::<WorldState>(&b);
    }
}

#[test]
fn non_finite_numbers_are_refused() {
    let mut c = command();
    c.linear_mps = f64::NAN;
    assert_eq!(
        decode::<VelocityCommand>(&encode(&c)),
        Err(DecodeError::NonFinite("VelocityCommand"))
    );
    let mut p = image_points();
    p.observations.robots[0].pixel.u = f64::INFINITY;
    assert!(matches!(
        decode::<ImagePoints>(&encode(&p)),
        Err(DecodeError::Invalid { .. })
    ));
    let mut w = world_state();
    w.robots[0].pose.x_m = f64::NAN;
    assert_eq!(
        decode::<WorldState>(&encode(&w)),
        Err(DecodeError::NonFinite("WorldState"))
    );
}

/// docs/PROTOCOL.md shows these example bytes.
fn assert_documented(bytes: &[u8]) {
    let doc = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/PROTOCOL.md"))
        .expect("docs/PROTOCOL.md");
    assert!(
        doc.contains(&hex(bytes)),
        "docs/PROTOCOL.md must show the example bytes:\n{}",
        hex(bytes)
    );
}

fn hex(bytes: &[u8]) -> String {
    bytes
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect::<Vec<_>>()
        .join(" ")
}

/// The velocity command's layout is fixed-size: 2 header bytes, u32 robot
/// id, u64 sequence, u64 frame, then four little-endian f64.
#[test]
fn velocity_command_layout_matches_protocol_md() {
    let bytes = encode(&command());
    assert_eq!(bytes.len(), 54);
    let mut want = vec![PROTOCOL_VERSION, 2];
    want.extend_from_slice(&3u32.to_le_bytes());
    want.extend_from_slice(&42u64.to_le_bytes());
    want.extend_from_slice(&41u64.to_le_bytes());
    for x in [12.5f64, 0.5, 0.03, -0.25] {
        want.extend_from_slice(&x.to_le_bytes());
    }
    assert_eq!(bytes, want);
    assert_documented(&bytes);
}

/// The image-points example of docs/PROTOCOL.md (varint integers, strings
/// and sequences with a varint length, options with a 0/1 tag).
#[test]
fn image_points_layout_matches_protocol_md() {
    let p = ImagePoints {
        camera_id: "c0".into(),
        frame: 300,
        capture_time_s: 2.0,
        observations: ImageObservations {
            image_size: ImageSize::new(1280, 960),
            robots: vec![RobotObservation {
                id: 1,
                pixel: PixelPoint::new(640.0, 480.0),
                front: None,
            }],
            landmarks: vec![],
        },
    };
    let bytes = encode(&p);
    assert_documented(&bytes);
}

/// A control unit's motion vector: the fixed head (u32 robot id, u64
/// frame, four f64) at fixed offsets, then the camera id and the
/// scale references (varint lengths), as docs/PROTOCOL.md shows; a
/// non-positive validity, a camera id that is no key chunk, a non-finite
/// or non-positive distance, too many references or one to the robot
/// itself are refused.
#[test]
fn unit_motion_layout_and_refusals() {
    use protocol::UnitMotion;
    let m = UnitMotion {
        robot_id: 3,
        frame: 41,
        stamp_s: 12.5,
        valid_for_s: 0.5,
        ahead_m: 0.25,
        left_m: -0.125,
        camera_id: "cam1".into(),
        scale_refs: vec![protocol::ScaleRef {
            robot_id: 4,
            distance: 80.0,
        }],
        neighbours: vec![protocol::Neighbour {
            robot_id: 4,
            ahead_m: 0.5,
            left_m: 0.25,
            heading_rad: Some(-0.5),
            goal_m: None,
        }],
    };
    let bytes = encode(&m);
    let mut want = vec![PROTOCOL_VERSION, 10];
    want.extend_from_slice(&3u32.to_le_bytes());
    want.extend_from_slice(&41u64.to_le_bytes());
    for x in [12.5f64, 0.5, 0.25, -0.125] {
        want.extend_from_slice(&x.to_le_bytes());
    }
    want.extend_from_slice(&[4, b'c', b'a', b'm', b'1', 1]);
    // One scale reference: its fixed u32 id and an f64.
    want.extend_from_slice(&4u32.to_le_bytes());
    want.extend_from_slice(&80f64.to_le_bytes());
    // One neighbour: its fixed u32 id, two f64, a heading (Some), no goal.
    want.extend_from_slice(&[1, 4, 0, 0, 0]);
    for x in [0.5f64, 0.25] {
        want.extend_from_slice(&x.to_le_bytes());
    }
    want.push(1);
    want.extend_from_slice(&(-0.5f64).to_le_bytes());
    want.push(0);
    assert_eq!(bytes, want);
    assert_eq!(
        bytes.len(),
        2 + 4 + 8 + 32 + 5 + 1 + 12 + 1 + 4 + 16 + 9 + 1
    );
    assert_documented(&bytes);
    assert_eq!(decode::<UnitMotion>(&bytes), Ok(m.clone()));
    let refused = |f: &dyn Fn(&mut UnitMotion)| {
        let mut bad = m.clone();
        f(&mut bad);
        decode::<UnitMotion>(&encode(&bad))
    };
    assert_eq!(
        refused(&|b| b.ahead_m = f64::NAN),
        Err(DecodeError::NonFinite("UnitMotion"))
    );
    assert_eq!(
        refused(&|b| b.scale_refs[0].distance = f64::INFINITY),
        Err(DecodeError::NonFinite("UnitMotion"))
    );
    assert_eq!(
        refused(&|b| b.neighbours[0].goal_m = Some([0.0, f64::NAN])),
        Err(DecodeError::NonFinite("UnitMotion"))
    );
    for f in [
        &|b: &mut UnitMotion| b.valid_for_s = 0.0,
        &|b: &mut UnitMotion| b.camera_id = "cam/1".into(),
        &|b: &mut UnitMotion| b.camera_id = String::new(),
        &|b: &mut UnitMotion| b.scale_refs[0].distance = 0.0,
        &|b: &mut UnitMotion| b.scale_refs = vec![b.scale_refs[0]; 9],
        &|b: &mut UnitMotion| b.scale_refs[0].robot_id = 3,
        &|b: &mut UnitMotion| b.neighbours[0].robot_id = 3,
        &|b: &mut UnitMotion| b.neighbours = vec![b.neighbours[0]; 25],
    ] as [&dyn Fn(&mut UnitMotion); 8]
    {
        assert!(
            matches!(refused(f), Err(DecodeError::Invalid { .. })),
            "{:?}",
            refused(f)
        );
    }
}

/// A unit's view of a frame, byte by byte as docs/PROTOCOL.md shows it:
/// varints for the frame and the ids, the camera id as a length and its
/// bytes; a driven robot not seen, a negative cost and a camera id that is
/// no key chunk are refused.
#[test]
fn unit_status_layout_matches_protocol_md() {
    use protocol::UnitStatus;
    let m = UnitStatus {
        camera_id: "a".into(),
        frame: 5,
        stamp_s: 0.5,
        seen: vec![2, 3],
        driven: vec![2],
        cost_m2: 0.25,
    };
    let bytes = encode(&m);
    let mut want = vec![PROTOCOL_VERSION, 11, 1, b'a', 5];
    want.extend_from_slice(&0.5f64.to_le_bytes());
    want.extend_from_slice(&[2, 2, 3, 1, 2]);
    want.extend_from_slice(&0.25f64.to_le_bytes());
    assert_eq!(bytes, want);
    assert_documented(&bytes);
    assert_eq!(decode::<UnitStatus>(&bytes), Ok(m.clone()));
    for f in [
        &|b: &mut UnitStatus| b.driven = vec![4],
        &|b: &mut UnitStatus| b.cost_m2 = -1.0,
        &|b: &mut UnitStatus| b.camera_id = "a/b".into(),
    ] as [&dyn Fn(&mut UnitStatus); 3]
    {
        let mut bad = m.clone();
        f(&mut bad);
        let got = decode::<UnitStatus>(&encode(&bad));
        assert!(matches!(got, Err(DecodeError::Invalid { .. })), "{got:?}");
    }
    let mut bad = m.clone();
    bad.cost_m2 = f64::NAN;
    assert_eq!(
        decode::<UnitStatus>(&encode(&bad)),
        Err(DecodeError::NonFinite("UnitStatus"))
    );
}
