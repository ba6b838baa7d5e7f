//! Unit tests: published ROS 2 values reproduced byte for byte, and the Rust types checked
//! against the `.msg` definitions.
#![allow(clippy::unwrap_used)]

use serde::de::{DeserializeOwned, Visitor};

use crate::idl::{ArrayKind, BaseType, MessageSpec, Primitive};
use crate::qos::QosProfile;
use crate::registry::SCHEMA_SEPARATOR;
use crate::*;

// --- RIHS01 type hashes -------------------------------------------------------------------

/// TEST-VECTORS.md, byte for byte.
#[test]
fn type_hashes_match_published_test_vectors() {
    let cases = [
        ("std_msgs/msg/String", "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"),
        ("sensor_msgs/msg/Imu", "RIHS01_7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b"),
        ("sensor_msgs/msg/Image", "RIHS01_d31d41a9a4c4bc8eae9be757b0beed306564f7526c88ea6a4588fb9582527d47"),
    ];
    for (name, expected) in cases {
        assert_eq!(type_hash(name).unwrap(), expected, "{name}");
    }
}

/// Hashes that rosidl (Jazzy generation) embeds in the generated `*__description.c` of the
/// standard packages (the `…__get_type_hash` / `…__EXPECTED_HASH` arrays), as hex.
#[test]
fn type_hashes_match_rosidl_generated_values() {
    let cases = [
        ("builtin_interfaces/msg/Time", "b106235e25a4c5ed35098aa0a61a3ee9c9b18d197f398b0e4206cea9acf9c197"),
        ("std_msgs/msg/Header", "f49fb3ae2cf070f793645ff749683ac6b06203e41c891e17701b1cb597ce6a01"),
        ("geometry_msgs/msg/Vector3", "cc12fe83e4c02719f1ce8070bfd14aecd40f75a96696a67a2a1f37f7dbb0765d"),
        ("geometry_msgs/msg/Point", "6963084842a9b04494d6b2941d11444708d892da2f4b09843b9c43f42a7f6881"),
        ("geometry_msgs/msg/Quaternion", "8a765f66778c8ff7c8ab94afcc590a2ed5325a1d9a076ffff38fbce36f458684"),
        ("geometry_msgs/msg/Wrench", "018e8519d57c16adbe97c9fe1460ef21fec7e31bc541de3d653a35895677ce52"),
        (
            "geometry_msgs/msg/WrenchStamped",
            "8dc3deaf06b2ab281f9f9a742a8961c328ca7cec16e3fd6586d3a5c83fa78f77",
        ),
        ("geometry_msgs/msg/Accel", "dc448243ded9b1fcbcca24aba0c22f013dae06c354ba2d849571c0a2a3f57ca0"),
        (
            "geometry_msgs/msg/AccelStamped",
            "ef1df9eabae0a708cc049a061ebcddc4e2a5f745730100ba680e086a9698b165",
        ),
        ("sensor_msgs/msg/CameraInfo", "b3dfd68ff46c9d56c80fd3bd4ed22c7a4ddce8c8348f2f59c299e73118e7e275"),
        (
            "sensor_msgs/msg/RegionOfInterest",
            "ad16bcba5f9131dcdba6fbded19f726f5440e3c513b4fb586dd3027eeed8abb1",
        ),
        (
            "diagnostic_msgs/msg/DiagnosticArray",
            "5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e",
        ),
        (
            "diagnostic_msgs/msg/DiagnosticStatus",
            "b0e3e692ea2d54a8af2f4ef1930e81556a2db55216b771f8a7d2724ed47bf0e4",
        ),
        ("diagnostic_msgs/msg/KeyValue", "d68081eaa540288c5440753baecef0c4e16e81a5f78ad68902ded5100413bb42"),
        ("sensor_msgs/msg/PointField", "5c6a4750728c2bcfbbf7037225b20b02d4429634732146b742dee1726637ef01"),
        // Also in a published rmw_zenoh liveliness key `…/sensor_msgs::msg::dds_::PointCloud2_/RIHS01_9198…`.
        ("sensor_msgs/msg/PointCloud2", "9198cabf7da3796ae6fe19c4cb3bdd3525492988c70522628af5daa124bae2b5"),
        (
            "service_msgs/msg/ServiceEventInfo",
            "41bcbbe07a75c9b52bc96bfd5c24d7f0fc0a08c0cb7921b3373c5732345a6f45",
        ),
    ];
    for (name, hex) in cases {
        assert_eq!(type_hash(name).unwrap(), format!("RIHS01_{hex}"), "{name}");
    }
}

/// Service hashing (service type with request/response/event parts, bounded sequences of
/// capacity 1) against the hashes rosidl generated for std_srvs/srv/SetBool.
#[test]
fn service_type_hashes_match_rosidl_for_std_srvs_set_bool() {
    let mut registry = Registry::new();
    registry
        .add_msg("builtin_interfaces", "Time", definition_text("builtin_interfaces/msg/Time").unwrap())
        .unwrap();
    registry
        .add_msg(
            "service_msgs",
            "ServiceEventInfo",
            definition_text("service_msgs/msg/ServiceEventInfo").unwrap(),
        )
        .unwrap();
    registry
        .add_srv(
            "std_srvs",
            "SetBool",
            "bool data # e.g. for hardware enabling / disabling\n---\n\
             bool success   # indicate successful run of triggered service\n\
             string message # informational, e.g. for error messages\n",
        )
        .unwrap();
    let cases = [
        ("std_srvs/srv/SetBool", "abe9e4bb6b41b40e6789712c00ec8871923e089af3f667a79992a428cff2da0a"),
        ("std_srvs/srv/SetBool_Request", "c62fbb99d94e1b25e8ef9e109f9581956bb1b3361a45a4e5810c36a90d29932e"),
        ("std_srvs/srv/SetBool_Response", "d0814e7f7b4880ab77e9c57426c7aa1562ab69f11eef8e2e968812f9cbd0b059"),
        ("std_srvs/srv/SetBool_Event", "3c4c20015afb4303eafd347b1d6a786f171a89c814726961a9593ef10df878cf"),
    ];
    for (name, hex) in cases {
        assert_eq!(registry.type_hash(name).unwrap(), format!("RIHS01_{hex}"), "{name}");
    }
}

#[test]
fn type_description_json_has_rosidl_canonical_form() {
    let json = Registry::builtin().unwrap().type_description_json("std_msgs/msg/String").unwrap();
    assert_eq!(
        json,
        "{\"type_description\": {\"type_name\": \"std_msgs/msg/String\", \"fields\": [{\"name\": \"data\", \
         \"type\": {\"type_id\": 17, \"capacity\": 0, \"string_capacity\": 0, \"nested_type_name\": \"\"}}]}, \
         \"referenced_type_descriptions\": []}"
    );
    // Referenced types are sorted by name and default values are left out.
    let imu = Registry::builtin().unwrap().type_description_json("sensor_msgs/msg/Imu").unwrap();
    let order: Vec<usize> = [
        "\"type_name\": \"builtin_interfaces/msg/Time\"",
        "\"type_name\": \"geometry_msgs/msg/Quaternion\"",
        "\"type_name\": \"geometry_msgs/msg/Vector3\"",
        "\"type_name\": \"std_msgs/msg/Header\"",
    ]
    .iter()
    .map(|s| imu.find(s).unwrap())
    .collect();
    assert!(order.windows(2).all(|w| w[0] < w[1]), "{imu}");
    assert!(imu.contains("{\"type_id\": 59, \"capacity\": 9,"));
    assert!(!imu.contains("default"));
}

#[test]
fn spacegrains_types_all_have_distinct_hashes() {
    let registry = Registry::builtin().unwrap();
    let names: Vec<&str> = registry.type_names();
    let hashes: std::collections::BTreeSet<String> =
        names.iter().map(|n| registry.type_hash(n).unwrap()).collect();
    assert_eq!(hashes.len(), names.len());
    assert!(names.contains(&"spacegrains_msgs/srv/SetDrive"));
    assert!(names.contains(&"spacegrains_msgs/srv/SetDrive_Event"));
}

// --- ros2msg schema text -------------------------------------------------------------------

fn text(name: &str) -> &'static str {
    definition_text(name).unwrap()
}

/// TEST-VECTORS.md structure for Imu: top-level text, then per dependency (depth first, in
/// rosbag2's sorted order) a newline, 80 '=', `MSG: pkg/Type` as the field names it, text.
#[test]
fn imu_schema_text_matches_rosbag2_layout() {
    let schema = ros2msg_schema("sensor_msgs/msg/Imu").unwrap();
    let sep = "=".repeat(80);
    assert_eq!(SCHEMA_SEPARATOR, sep);
    let expected = format!(
        "{imu}\n{sep}\nMSG: geometry_msgs/Quaternion\n{q}\n{sep}\nMSG: geometry_msgs/Vector3\n{v}\n{sep}\nMSG: std_msgs/Header\n{h}\n{sep}\nMSG: builtin_interfaces/Time\n{t}",
        imu = text("sensor_msgs/msg/Imu"),
        q = text("geometry_msgs/msg/Quaternion"),
        v = text("geometry_msgs/msg/Vector3"),
        h = text("std_msgs/msg/Header"),
        t = text("builtin_interfaces/msg/Time"),
    );
    assert_eq!(schema, expected);
    assert!(schema.starts_with("# This is a message to hold data from an IMU (Inertial Measurement Unit)\n"));
    let lines: Vec<&str> = schema.lines().collect();
    let msg_lines: Vec<(usize, &str)> =
        lines.iter().enumerate().filter(|(_, l)| l.starts_with("MSG: ")).map(|(i, l)| (i, *l)).collect();
    assert_eq!(
        msg_lines.iter().map(|(_, l)| *l).collect::<Vec<_>>(),
        [
            "MSG: geometry_msgs/Quaternion",
            "MSG: geometry_msgs/Vector3",
            "MSG: std_msgs/Header",
            "MSG: builtin_interfaces/Time"
        ]
    );
    for (i, _) in msg_lines {
        assert_eq!(lines[i - 1], sep);
        assert_eq!(lines[i - 2], "", "the .msg text ends with a newline, then rosbag2 adds one");
    }
}

#[test]
fn schema_writes_each_dependency_once_depth_first() {
    let schema = ros2msg_schema("spacegrains_msgs/msg/ImpactArray").unwrap();
    let msg_lines: Vec<&str> = schema.lines().filter(|l| l.starts_with("MSG: ")).collect();
    // ImpactArray -> {spacegrains_msgs/Impact, std_msgs/Header}; Impact -> {Time, Point};
    // Header's Time was already written inside Impact.
    assert_eq!(
        msg_lines,
        [
            "MSG: spacegrains_msgs/Impact",
            "MSG: builtin_interfaces/Time",
            "MSG: geometry_msgs/Point",
            "MSG: std_msgs/Header"
        ]
    );
    // Same-package types without a package prefix are named with the referring package.
    let diag = ros2msg_schema("diagnostic_msgs/msg/DiagnosticArray").unwrap();
    let diag_lines: Vec<&str> = diag.lines().filter(|l| l.starts_with("MSG: ")).collect();
    assert_eq!(
        diag_lines,
        [
            "MSG: diagnostic_msgs/DiagnosticStatus",
            "MSG: diagnostic_msgs/KeyValue",
            "MSG: std_msgs/Header",
            "MSG: builtin_interfaces/Time"
        ]
    );
    // A type without dependencies is its .msg text alone.
    assert_eq!(ros2msg_schema("std_msgs/msg/String").unwrap(), text("std_msgs/msg/String"));
}

#[test]
fn services_have_no_ros2msg_schema() {
    assert!(matches!(
        ros2msg_schema("spacegrains_msgs/srv/SetDrive_Request"),
        Err(MsgsError::NoMsgDefinition(_))
    ));
    let info = type_info("spacegrains_msgs/srv/SetDrive").unwrap();
    assert_eq!(info.ros2msg_schema, None);
    assert_eq!(info.dds_type_name, "spacegrains_msgs::srv::dds_::SetDrive_");
    assert!(info.type_hash.starts_with("RIHS01_"));
}

#[test]
fn definition_files_are_verbatim_and_newline_terminated() {
    for name in Registry::builtin().unwrap().type_names() {
        if let Ok(t) = definition_text(name) {
            assert!(t.ends_with('\n') && !t.ends_with("\n\n"), "{name}");
            assert!(!t.contains('\r'), "{name}");
        }
    }
    // Spot checks of the Jazzy text (comments matter: rosbag2 copies them).
    assert!(text("builtin_interfaces/msg/Time").contains("to be added to the seconds component. \n"));
    assert!(text("sensor_msgs/msg/CameraInfo").contains("\nfloat64[9]  k # 3x3 row-major matrix\n"));
}

// --- DDS names -----------------------------------------------------------------------------

#[test]
fn dds_type_names() {
    assert_eq!(dds_type_name("sensor_msgs/msg/Imu").unwrap(), "sensor_msgs::msg::dds_::Imu_");
    assert_eq!(dds_type_name("std_msgs/msg/String").unwrap(), "std_msgs::msg::dds_::String_");
    assert_eq!(
        dds_type_name("spacegrains_msgs/srv/SetDrive_Request").unwrap(),
        "spacegrains_msgs::srv::dds_::SetDrive_Request_"
    );
    for bad in ["sensor_msgs/Imu", "Sensor/msg/Imu", "sensor_msgs/msg/imu", "a/b/c/d", ""] {
        assert!(matches!(dds_type_name(bad), Err(MsgsError::InvalidTypeName(_))), "{bad}");
    }
}

// --- CDR -----------------------------------------------------------------------------------

#[test]
fn cdr_layout_of_time_and_string() {
    let t = builtin_interfaces::Time { sec: 1, nanosec: 2 };
    assert_eq!(encode_cdr(&t).unwrap(), [0, 1, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0]);
    let s = std_msgs::String { data: "hello".to_string() };
    assert_eq!(encode_cdr(&s).unwrap(), [0, 1, 0, 0, 6, 0, 0, 0, b'h', b'e', b'l', b'l', b'o', 0]);
    let empty = std_msgs::String::default();
    assert_eq!(encode_cdr(&empty).unwrap(), [0, 1, 0, 0, 1, 0, 0, 0, 0]);
}

/// Imu with frame `imu_link`: the 9-byte string ends at payload offset 21, so three padding
/// bytes bring the first float64 to offset 24 — alignment counts from the payload start.
#[test]
fn cdr_layout_of_imu_aligns_relative_to_payload() {
    let mut imu = sensor_msgs::Imu::default();
    imu.header.stamp = builtin_interfaces::Time { sec: 0x0102_0304, nanosec: 5 };
    imu.header.frame_id = "imu_link".to_string();
    imu.orientation_covariance[0] = -1.0;
    imu.angular_velocity.z = 0.5;
    imu.linear_acceleration_covariance[8] = 2.0;
    let bytes = encode_cdr(&imu).unwrap();

    let mut expected = vec![0u8, 1, 0, 0];
    expected.extend([4, 3, 2, 1, 5, 0, 0, 0]);
    expected.extend(9u32.to_le_bytes());
    expected.extend(b"imu_link\0");
    expected.extend([0, 0, 0]); // payload offset 21 -> 24
    let mut f64s = |values: &[f64]| {
        for v in values {
            expected.extend(v.to_le_bytes());
        }
    };
    f64s(&[0.0, 0.0, 0.0, 1.0]);
    f64s(&[-1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
    f64s(&[0.0, 0.0, 0.5]);
    f64s(&[0.0; 9]);
    f64s(&[0.0; 3]);
    f64s(&[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 2.0]);
    assert_eq!(bytes.len(), 4 + 320);
    assert_eq!(bytes, expected);
    assert_eq!(decode_cdr::<sensor_msgs::Imu>(&bytes).unwrap(), imu);
}

#[test]
fn cdr_image_data_is_a_length_prefixed_octet_sequence() {
    let image = sensor_msgs::Image {
        header: std_msgs::Header { stamp: builtin_interfaces::Time::default(), frame_id: "a".into() },
        height: 1,
        width: 3,
        encoding: "mono8".into(),
        is_bigendian: 0,
        step: 3,
        data: vec![7, 8, 9],
    };
    let bytes = encode_cdr(&image).unwrap();
    let mut expected = vec![0u8, 1, 0, 0];
    expected.extend([0; 8]);
    expected.extend(2u32.to_le_bytes());
    expected.extend(b"a\0");
    expected.extend([0, 0]); // offset 14 -> 16
    expected.extend(1u32.to_le_bytes());
    expected.extend(3u32.to_le_bytes());
    expected.extend(6u32.to_le_bytes());
    expected.extend(b"mono8\0");
    expected.push(0); // is_bigendian at offset 34
    expected.push(0); // offset 35 -> 36
    expected.extend(3u32.to_le_bytes());
    expected.extend(3u32.to_le_bytes());
    expected.extend([7, 8, 9]);
    assert_eq!(bytes, expected);
    assert_eq!(decode_cdr::<sensor_msgs::Image>(&bytes).unwrap(), image);
}

#[test]
fn decode_cdr_checks_header_and_length() {
    let ok = encode_cdr(&builtin_interfaces::Time { sec: -3, nanosec: 9 }).unwrap();
    assert!(matches!(decode_cdr::<builtin_interfaces::Time>(&ok[..3]), Err(MsgsError::TooShort { len: 3 })));
    let mut bad = ok.clone();
    bad[1] = 0x07;
    assert!(matches!(
        decode_cdr::<builtin_interfaces::Time>(&bad),
        Err(MsgsError::UnsupportedEncapsulation(0, 7))
    ));
    assert!(matches!(decode_cdr::<builtin_interfaces::Time>(&ok[..10]), Err(MsgsError::CdrDecode(_))));
    let mut long = ok.clone();
    long.extend([0; 4]);
    assert!(matches!(
        decode_cdr::<builtin_interfaces::Time>(&long),
        Err(MsgsError::TrailingBytes { trailing: 4 })
    ));
    let mut padded = ok.clone();
    padded.extend([0; 3]);
    assert_eq!(decode_cdr::<builtin_interfaces::Time>(&padded).unwrap().sec, -3);
    // Big-endian plain CDR is read too.
    let be = [0u8, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 2];
    assert_eq!(
        decode_cdr::<builtin_interfaces::Time>(&be).unwrap(),
        builtin_interfaces::Time { sec: 1, nanosec: 2 }
    );
}

fn round_trip<T: RosMessage + PartialEq + std::fmt::Debug>(msg: &T) {
    let bytes = encode_cdr(msg).unwrap();
    assert_eq!(&bytes[..4], &CDR_LE_HEADER);
    assert_eq!(&decode_cdr::<T>(&bytes).unwrap(), msg, "{}", T::ROS_NAME);
}

fn header(frame: &str) -> std_msgs::Header {
    std_msgs::Header {
        stamp: builtin_interfaces::Time { sec: 12, nanosec: 345_678_901 },
        frame_id: frame.into(),
    }
}

#[test]
fn every_message_type_round_trips_through_cdr() {
    use geometry_msgs::*;
    use spacegrains_msgs::*;
    let v = Vector3 { x: 1.5, y: -2.0, z: 3.25 };
    let t = builtin_interfaces::Time { sec: -1, nanosec: 999_999_999 };
    round_trip(&t);
    round_trip(&header("cell"));
    round_trip(&std_msgs::String { data: "héllo".into() });
    round_trip(&rosgraph_msgs::Clock { clock: t });
    round_trip(&v);
    round_trip(&Point { x: 0.1, y: 0.2, z: 0.3 });
    round_trip(&Quaternion { x: 0.5, y: 0.5, z: 0.5, w: 0.5 });
    round_trip(&Wrench { force: v, torque: Vector3 { x: 9.0, ..v } });
    round_trip(&WrenchStamped { header: header("cell"), wrench: Wrench { force: v, torque: v } });
    round_trip(&Accel { linear: v, angular: v });
    round_trip(&AccelStamped { header: header("c"), accel: Accel { linear: v, angular: v } });
    round_trip(&sensor_msgs::Imu {
        header: header("piston_bottom"),
        orientation: Quaternion::default(),
        orientation_covariance: [-1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        angular_velocity: v,
        angular_velocity_covariance: [0.25; 9],
        linear_acceleration: v,
        linear_acceleration_covariance: [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0],
    });
    round_trip(&sensor_msgs::Image {
        header: header("camera_a"),
        height: 2,
        width: 3,
        encoding: "mono8".into(),
        is_bigendian: 0,
        step: 3,
        data: vec![0, 1, 2, 253, 254, 255],
    });
    let roi =
        sensor_msgs::RegionOfInterest { x_offset: 1, y_offset: 2, height: 3, width: 4, do_rectify: true };
    round_trip(&roi);
    round_trip(&sensor_msgs::CameraInfo {
        header: header("camera_b"),
        height: 480,
        width: 640,
        distortion_model: "plumb_bob".into(),
        d: vec![0.1, -0.2, 0.0, 0.0, 0.01],
        k: [500.0, 0.0, 320.0, 0.0, 500.0, 240.0, 0.0, 0.0, 1.0],
        r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        p: [500.0, 0.0, 320.0, 0.0, 0.0, 500.0, 240.0, 0.0, 0.0, 0.0, 1.0, 0.0],
        binning_x: 1,
        binning_y: 2,
        roi,
    });
    let kv = diagnostic_msgs::KeyValue { key: "rtf".into(), value: "0.98".into() };
    round_trip(&kv);
    let status = diagnostic_msgs::DiagnosticStatus {
        level: diagnostic_msgs::DiagnosticStatus::WARN,
        name: "engine".into(),
        message: "lagging".into(),
        hardware_id: "twin".into(),
        values: vec![kv.clone(), kv],
    };
    round_trip(&status);
    round_trip(&diagnostic_msgs::DiagnosticArray {
        header: header(""),
        status: vec![status.clone(), status],
    });
    let command = DriveCommand {
        id: 7,
        piston: DriveCommand::PISTON_BOTH,
        amplitude_m: 0.002,
        frequency_hz: 15.0,
        phase_rad: 1.25,
        ramp_s: 2.0,
    };
    round_trip(&command);
    let ack = CommandAck { id: 7, accepted: false, reason: "too far".into(), effective_time: t };
    round_trip(&ack);
    round_trip(&DriveState {
        header: header("cell"),
        frequency_hz: 15.0,
        target_frequency_hz: 20.0,
        bottom_amplitude_m: 0.001,
        bottom_target_amplitude_m: 0.002,
        bottom_phase_rad: 0.0,
        bottom_ramp_progress: 0.5,
        top_amplitude_m: 0.001,
        top_target_amplitude_m: 0.0,
        top_phase_rad: 3.1,
        top_ramp_progress: 1.0,
        last_command_id: 7,
    });
    round_trip(&PistonState {
        header: header("cell"),
        position_m: -0.01,
        velocity_m_s: 0.2,
        commanded_acceleration_m_s2: -30.0,
        grain_force_n: 0.003,
        injected_power_w: 1e-4,
    });
    round_trip(&SampleBatch {
        header: header("cell"),
        sample_rate_hz: 10_000.0,
        first_sample_time: t,
        quantity: "acceleration_z".into(),
        unit: "m/s^2".into(),
        samples: (0..100).map(|i| f64::from(i) * 0.5).collect(),
    });
    let impact = Impact {
        time: t,
        wall: Impact::WALL_Y_PLUS,
        grain_id: 42,
        point: Point { x: 0.0, y: 0.01, z: 0.002 },
        impulse_n_s: 1e-6,
        peak_force_n: 0.02,
        normal_speed_m_s: 0.3,
    };
    round_trip(&impact);
    round_trip(&ImpactArray { header: header("cell"), impacts: vec![impact, impact] });
    round_trip(&ScienceTelemetry {
        header: header("cell"),
        ks_statistic_z: 0.1,
        ks_statistic_xy: 0.05,
        ks_threshold: 0.08,
        regime: ScienceTelemetry::REGIME_PARTIAL_CLUSTER,
        regime_name: ScienceTelemetry::regime_name_of(ScienceTelemetry::REGIME_PARTIAL_CLUSTER).into(),
        granular_temperature_j: 1e-3,
        cluster_z_m: 0.004,
        cluster_thickness_m: 0.003,
        compartment_counts: vec![10, 200, 15],
        packing_fraction: 0.05,
    });
    round_trip(&ProtocolEvent {
        header: header(""),
        kind: ProtocolEvent::CHECK_FAILED,
        step_index: 3,
        step_name: "ramp".into(),
        text: "KS above threshold".into(),
    });
    round_trip(&SetDriveRequest::from(command));
    round_trip(&SetDriveResponse::from(ack));
}

// --- Rust types against the .msg definitions ------------------------------------------------

/// A deserializer that records the field names serde's derive asks for, then stops.
struct FieldNameProbe<'a>(&'a mut Option<&'static [&'static str]>);

impl<'de> serde::Deserializer<'de> for FieldNameProbe<'_> {
    type Error = serde::de::value::Error;

    fn deserialize_any<V: Visitor<'de>>(self, _visitor: V) -> Result<V::Value, Self::Error> {
        Err(serde::de::Error::custom("not a struct"))
    }

    fn deserialize_struct<V: Visitor<'de>>(
        self,
        _name: &'static str,
        fields: &'static [&'static str],
        _visitor: V,
    ) -> Result<V::Value, Self::Error> {
        *self.0 = Some(fields);
        Err(serde::de::Error::custom("probe done"))
    }

    serde::forward_to_deserialize_any! {
        bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string bytes byte_buf
        option unit unit_struct newtype_struct seq tuple tuple_struct map enum identifier
        ignored_any
    }
}

fn serde_field_names<T: DeserializeOwned>() -> &'static [&'static str] {
    let mut fields = None;
    let _ = T::deserialize(FieldNameProbe(&mut fields));
    fields.unwrap()
}

fn align(buf: &mut Vec<u8>, n: usize) {
    let pad = (n - (buf.len() - 4) % n) % n;
    buf.extend(std::iter::repeat_n(0, pad));
}

fn write_default_primitive(p: Primitive, default: Option<&str>, buf: &mut Vec<u8>) {
    align(buf, p.size_bytes());
    match (p, default) {
        (Primitive::Float64, Some(d)) => buf.extend(d.parse::<f64>().unwrap().to_le_bytes()),
        (_, None) => buf.extend(std::iter::repeat_n(0, p.size_bytes())),
        (p, Some(d)) => panic!("no test support for default {d} of {p:?}"),
    }
}

/// The CDR of a message whose every field holds its `.msg` default (0, empty, or the value
/// written in the file), computed from the parsed definition alone.
fn spec_default_cdr(spec: &MessageSpec, buf: &mut Vec<u8>) {
    let registry = Registry::builtin().unwrap();
    for field in &spec.fields {
        let count = match field.field_type.array {
            ArrayKind::Single => 1,
            ArrayKind::Fixed(n) => n,
            ArrayKind::Bounded(_) | ArrayKind::Unbounded => {
                align(buf, 4);
                buf.extend(0u32.to_le_bytes());
                continue;
            }
        };
        for _ in 0..count {
            match &field.field_type.base {
                BaseType::Primitive(p) => write_default_primitive(*p, field.default_value.as_deref(), buf),
                BaseType::String { .. } => {
                    align(buf, 4);
                    buf.extend([1, 0, 0, 0, 0]);
                }
                BaseType::Nested(r) => spec_default_cdr(registry.message(&r.ros_name()).unwrap(), buf),
                BaseType::WString { .. } => panic!("no wstring in the twin's types"),
            }
        }
    }
}

fn check_against_definition<T: RosMessage + Default>() {
    let spec = Registry::builtin().unwrap().message(T::ROS_NAME).unwrap();
    let spec_names: Vec<&str> = spec.fields.iter().map(|f| f.name.as_str()).collect();
    assert_eq!(serde_field_names::<T>(), spec_names.as_slice(), "{}", T::ROS_NAME);
    let mut expected = CDR_LE_HEADER.to_vec();
    spec_default_cdr(spec, &mut expected);
    assert_eq!(encode_cdr(&T::default()).unwrap(), expected, "{}", T::ROS_NAME);
}

#[test]
fn rust_types_match_their_msg_definitions() {
    check_against_definition::<builtin_interfaces::Time>();
    check_against_definition::<std_msgs::Header>();
    check_against_definition::<std_msgs::String>();
    check_against_definition::<rosgraph_msgs::Clock>();
    check_against_definition::<geometry_msgs::Vector3>();
    check_against_definition::<geometry_msgs::Point>();
    check_against_definition::<geometry_msgs::Quaternion>();
    check_against_definition::<geometry_msgs::Wrench>();
    check_against_definition::<geometry_msgs::WrenchStamped>();
    check_against_definition::<geometry_msgs::Accel>();
    check_against_definition::<geometry_msgs::AccelStamped>();
    check_against_definition::<sensor_msgs::Imu>();
    check_against_definition::<sensor_msgs::Image>();
    check_against_definition::<sensor_msgs::RegionOfInterest>();
    check_against_definition::<sensor_msgs::CameraInfo>();
    check_against_definition::<sensor_msgs::PointField>();
    check_against_definition::<sensor_msgs::PointCloud2>();
    check_against_definition::<diagnostic_msgs::KeyValue>();
    check_against_definition::<diagnostic_msgs::DiagnosticStatus>();
    check_against_definition::<diagnostic_msgs::DiagnosticArray>();
    check_against_definition::<spacegrains_msgs::DriveCommand>();
    check_against_definition::<spacegrains_msgs::CommandAck>();
    check_against_definition::<spacegrains_msgs::DriveState>();
    check_against_definition::<spacegrains_msgs::PistonState>();
    check_against_definition::<spacegrains_msgs::SampleBatch>();
    check_against_definition::<spacegrains_msgs::Impact>();
    check_against_definition::<spacegrains_msgs::ImpactArray>();
    check_against_definition::<spacegrains_msgs::ScienceTelemetry>();
    check_against_definition::<spacegrains_msgs::ProtocolEvent>();
    check_against_definition::<spacegrains_msgs::SpacePacket>();
    check_against_definition::<spacegrains_msgs::SetDriveRequest>();
    check_against_definition::<spacegrains_msgs::SetDriveResponse>();
}

fn constant(name: &str, constant: &str) -> String {
    let spec = Registry::builtin().unwrap().message(name).unwrap();
    spec.constants.iter().find(|c| c.name == constant).unwrap().value.clone()
}

#[test]
fn rust_constants_match_their_msg_definitions() {
    use spacegrains_msgs::*;
    let check =
        |name: &str, c: &str, value: u8| assert_eq!(constant(name, c), value.to_string(), "{name} {c}");
    let dc = DriveCommand::ROS_NAME;
    check(dc, "PISTON_BOTTOM", DriveCommand::PISTON_BOTTOM);
    check(dc, "PISTON_TOP", DriveCommand::PISTON_TOP);
    check(dc, "PISTON_BOTH", DriveCommand::PISTON_BOTH);
    let rq = SetDriveRequest::ROS_NAME;
    check(rq, "PISTON_BOTTOM", SetDriveRequest::PISTON_BOTTOM);
    check(rq, "PISTON_TOP", SetDriveRequest::PISTON_TOP);
    check(rq, "PISTON_BOTH", SetDriveRequest::PISTON_BOTH);
    let im = Impact::ROS_NAME;
    for (c, v) in [
        ("WALL_BOTTOM", Impact::WALL_BOTTOM),
        ("WALL_TOP", Impact::WALL_TOP),
        ("WALL_X_MINUS", Impact::WALL_X_MINUS),
        ("WALL_X_PLUS", Impact::WALL_X_PLUS),
        ("WALL_Y_MINUS", Impact::WALL_Y_MINUS),
        ("WALL_Y_PLUS", Impact::WALL_Y_PLUS),
    ] {
        check(im, c, v);
    }
    let st = ScienceTelemetry::ROS_NAME;
    check(st, "REGIME_UNKNOWN", ScienceTelemetry::REGIME_UNKNOWN);
    check(st, "REGIME_GAS", ScienceTelemetry::REGIME_GAS);
    check(st, "REGIME_PARTIAL_CLUSTER", ScienceTelemetry::REGIME_PARTIAL_CLUSTER);
    check(st, "REGIME_COMPLETE_CLUSTER", ScienceTelemetry::REGIME_COMPLETE_CLUSTER);
    check(st, "REGIME_BOUNCING_AGGREGATE", ScienceTelemetry::REGIME_BOUNCING_AGGREGATE);
    let pe = ProtocolEvent::ROS_NAME;
    check(pe, "STEP_STARTED", ProtocolEvent::STEP_STARTED);
    check(pe, "STEP_ENDED", ProtocolEvent::STEP_ENDED);
    check(pe, "CHECK_PASSED", ProtocolEvent::CHECK_PASSED);
    check(pe, "CHECK_FAILED", ProtocolEvent::CHECK_FAILED);
    check(pe, "PROMPT", ProtocolEvent::PROMPT);
    check(pe, "WAIT_TIMED_OUT", ProtocolEvent::WAIT_TIMED_OUT);
    check(pe, "FAULT_STARTED", ProtocolEvent::FAULT_STARTED);
    check(pe, "FAULT_ENDED", ProtocolEvent::FAULT_ENDED);
    let ds = diagnostic_msgs::DiagnosticStatus::ROS_NAME;
    check(ds, "OK", diagnostic_msgs::DiagnosticStatus::OK);
    check(ds, "STALE", diagnostic_msgs::DiagnosticStatus::STALE);
    for wall in Wall::ALL {
        assert_eq!(Wall::ALL[usize::from(wall.impact_code())], wall);
    }
}

#[test]
fn science_regimes_are_the_four_thesis_regimes() {
    use spacegrains_msgs::ScienceTelemetry as St;
    // PHYSICS.md §4.2 regimes I–IV, coded 1–4 with sim_node's `Regime::name()` strings; 0 is
    // "not computed".
    let expected = [
        ("REGIME_UNKNOWN", St::REGIME_UNKNOWN, 0, "unknown"),
        ("REGIME_GAS", St::REGIME_GAS, 1, "gas"),
        ("REGIME_PARTIAL_CLUSTER", St::REGIME_PARTIAL_CLUSTER, 2, "partial_cluster"),
        ("REGIME_COMPLETE_CLUSTER", St::REGIME_COMPLETE_CLUSTER, 3, "complete_cluster"),
        ("REGIME_BOUNCING_AGGREGATE", St::REGIME_BOUNCING_AGGREGATE, 4, "bouncing_aggregate"),
    ];
    for (_, value, code, name) in expected {
        assert_eq!(value, code);
        assert_eq!(St::regime_name_of(value), name);
    }
    assert_eq!(St::regime_name_of(5), "unknown");
    assert_eq!(St::regime_name_of(u8::MAX), "unknown");
    let spec = Registry::builtin().unwrap().message(St::ROS_NAME).unwrap().clone();
    let names: Vec<&str> = spec.constants.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names, expected.map(|e| e.0), "ScienceTelemetry.msg defines exactly these regimes");
}

#[test]
fn set_drive_mirrors_drive_command_and_ack() {
    let registry = Registry::builtin().unwrap();
    let fields = |name: &str| registry.message(name).unwrap().fields.clone();
    assert_eq!(fields("spacegrains_msgs/srv/SetDrive_Request"), fields("spacegrains_msgs/msg/DriveCommand"));
    assert_eq!(fields("spacegrains_msgs/srv/SetDrive_Response"), fields("spacegrains_msgs/msg/CommandAck"));
}

// --- parser --------------------------------------------------------------------------------

#[test]
fn parser_reads_the_msg_grammar() {
    let spec = idl::parse_message(
        "pkg",
        "msg",
        "All",
        "# comment\n\
         int8 A=-1   # constant without spaces\n\
         string NAME = hi there\n\
         uint8[] u\n\
         float64[3] f 1.0 # default\n\
         string<=8[<=4] s\n\
         Other o\n\
         other_pkg/Thing t\n\
         \tbool   b\n",
    )
    .unwrap();
    assert_eq!(spec.constants.len(), 2);
    assert_eq!(spec.constants[0].value, "-1");
    assert_eq!(spec.constants[1].value, "hi there");
    let kinds: Vec<(&str, ArrayKind)> =
        spec.fields.iter().map(|f| (f.name.as_str(), f.field_type.array)).collect();
    assert_eq!(
        kinds,
        [
            ("u", ArrayKind::Unbounded),
            ("f", ArrayKind::Fixed(3)),
            ("s", ArrayKind::Bounded(4)),
            ("o", ArrayKind::Single),
            ("t", ArrayKind::Single),
            ("b", ArrayKind::Single),
        ]
    );
    assert_eq!(spec.fields[1].default_value.as_deref(), Some("1.0"));
    assert_eq!(spec.fields[2].field_type.base, BaseType::String { max_len: Some(8) });
    match (&spec.fields[3].field_type.base, &spec.fields[4].field_type.base) {
        (BaseType::Nested(o), BaseType::Nested(t)) => {
            assert_eq!(o.ros_name(), "pkg/msg/Other");
            assert_eq!(o.schema_name("pkg"), "pkg/Other");
            assert_eq!(t.ros_name(), "other_pkg/msg/Thing");
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn parser_rejects_malformed_lines() {
    for (line, bad) in [
        (1, "uint8\n"),
        (2, "# ok\nuint8 Bad\n"),
        (1, "uint8[x] a\n"),
        (1, "uint8 lower = 1\n"),
        (1, "uint8[] A = 1\n"),
        (2, "uint8 a\nuint8 a\n"),
        (1, "not/a/good/type a\n"),
        (1, "uint8[3 a\n"),
    ] {
        match idl::parse_message("pkg", "msg", "Bad", bad) {
            Err(MsgsError::Parse { line: l, .. }) => assert_eq!(l, line, "{bad:?}"),
            other => panic!("{bad:?} gave {other:?}"),
        }
    }
    assert!(idl::parse_service("pkg", "S", "uint8 a\n").is_err());
    assert!(idl::parse_service("pkg", "S", "uint8 a\n---\n---\n").is_err());
    let srv = idl::parse_service("pkg", "S", "uint8 a\n---\nuint8 b\n").unwrap();
    assert_eq!(srv.request.name, "S_Request");
    assert_eq!(srv.response.fields[0].name, "b");
    assert_eq!(srv.event().fields[1].field_type.array, ArrayKind::Bounded(1));
}

#[test]
fn registry_rejects_duplicates_and_unknown_types() {
    let mut registry = Registry::new();
    registry.add_msg("pkg", "A", "pkg/B b\n").unwrap();
    assert!(matches!(registry.add_msg("pkg", "A", "uint8 x\n"), Err(MsgsError::Duplicate(_))));
    assert!(matches!(registry.type_hash("pkg/msg/A"), Err(MsgsError::UnknownType(t)) if t == "pkg/msg/B"));
    assert!(matches!(registry.ros2msg_schema("pkg/msg/A"), Err(MsgsError::UnknownType(_))));
    registry.add_msg("pkg", "B", "A a\n").unwrap();
    assert!(registry.ros2msg_schema("pkg/msg/A").is_ok(), "a cycle is cut by `seen`");
    assert!(registry.type_hash("pkg/msg/A").is_ok());
}

// --- QoS and catalogue ---------------------------------------------------------------------

/// The channel metadata of a `ros2 bag record` (Jazzy, MCAP) of a keep-last-7 talker.
#[test]
fn offered_qos_profiles_yaml_matches_rosbag2() {
    let expected = "- history: keep_last\n  depth: 7\n  reliability: reliable\n  durability: volatile\n  deadline:\n    sec: 9223372036\n    nsec: 854775807\n  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n  liveliness: automatic\n  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n  avoid_ros_namespace_conventions: false";
    assert_eq!(QosProfile::reliable(7).rosbag2_yaml(), expected);
    let latched = QosProfile::latched().rosbag2_yaml();
    assert!(latched.starts_with(
        "- history: keep_last\n  depth: 1\n  reliability: reliable\n  durability: transient_local\n"
    ));
    let two = offered_qos_profiles_yaml(&[QosProfile::reliable(7), QosProfile::latched()]);
    assert_eq!(two, format!("{expected}\n{latched}"));
    assert_eq!(offered_qos_profiles_yaml(&[]), "[]");
    let best_effort_all = QosProfile {
        reliability: Reliability::BestEffort,
        durability: Durability::Volatile,
        history: History::KeepAll,
    };
    assert!(best_effort_all
        .rosbag2_yaml()
        .starts_with("- history: keep_all\n  depth: 0\n  reliability: best_effort\n"));
}

#[test]
fn catalogue_lists_every_icd_topic() {
    let catalogue = Catalogue::default();
    assert_eq!(catalogue.namespace(), "/spacegrains");
    let entries = catalogue.entries();
    // clock, cell/grains, 3 per piston, 3 per wall, 2 per camera, 8 others, the PUS packets.
    assert_eq!(entries.len(), 1 + 1 + 3 * 2 + 3 * 6 + 2 * 2 + 8 + 1);
    let names: std::collections::BTreeSet<&str> = entries.iter().map(|e| e.name.as_str()).collect();
    assert_eq!(names.len(), entries.len(), "names are unique");
    for expected in [
        "/clock",
        "/spacegrains/cell/grains",
        "/diagnostics",
        "/spacegrains/piston/bottom/accel",
        "/spacegrains/piston/top/accel/samples",
        "/spacegrains/piston/top/state",
        "/spacegrains/wall/x_minus/force",
        "/spacegrains/wall/y_plus/force/samples",
        "/spacegrains/wall/bottom/impacts",
        "/spacegrains/camera/a/image_raw",
        "/spacegrains/camera/b/camera_info",
        "/spacegrains/gravity",
        "/spacegrains/drive/state",
        "/spacegrains/drive/ack",
        "/spacegrains/science",
        "/spacegrains/protocol/events",
        "/spacegrains/drive/command",
        "/spacegrains/drive/set",
        "/spacegrains/pus/packets",
    ] {
        assert!(names.contains(expected), "{expected}");
    }
    let registry = Registry::builtin().unwrap();
    for entry in entries {
        let hash = entry.type_hash().unwrap();
        assert_eq!(hash, registry.type_hash(entry.ros_type).unwrap());
        let metadata = entry.mcap_channel_metadata().unwrap();
        assert_eq!(metadata["topic_type_hash"], hash);
        assert!(metadata["offered_qos_profiles"].starts_with("- history: keep_last\n"));
        if entry.direction == Direction::Service {
            assert!(matches!(entry.ros2msg_schema(), Err(MsgsError::NoMsgDefinition(_))));
        } else {
            assert!(entry.ros2msg_schema().unwrap().starts_with(text(entry.ros_type)));
        }
        assert_eq!(catalogue.get(entry.key), Some(entry));
        assert_eq!(catalogue.find(&entry.name), Some(entry));
    }
    let accel = catalogue.get(TopicKey::PistonAccel(Piston::Bottom)).unwrap();
    assert_eq!(accel.ros_type, "sensor_msgs/msg/Imu");
    assert_eq!(accel.rate, Rate::Periodic { hz: 1000.0 });
    assert_eq!(accel.dds_topic_names(), ["rt/spacegrains/piston/bottom/accel"]);
    assert_eq!(accel.dds_type_name().unwrap(), "sensor_msgs::msg::dds_::Imu_");
    let state = catalogue.get(TopicKey::DriveState).unwrap();
    assert_eq!(state.qos, QosProfile::latched());
    let set = catalogue.get(TopicKey::DriveSet).unwrap();
    assert_eq!(set.direction, Direction::Service);
    assert_eq!(set.dds_topic_names(), ["rq/spacegrains/drive/setRequest", "rr/spacegrains/drive/setReply"]);
    assert_eq!(catalogue.by_direction(Direction::Subscribed).count(), 1);
    assert_eq!(catalogue.by_direction(Direction::Service).count(), 1);
}

#[test]
fn catalogue_namespace_is_configurable_and_checked() {
    let twin2 = Catalogue::new("/lab/twin2/").unwrap();
    assert_eq!(twin2.namespace(), "/lab/twin2");
    assert_eq!(twin2.get(TopicKey::Gravity).unwrap().name, "/lab/twin2/gravity");
    assert_eq!(twin2.get(TopicKey::Clock).unwrap().name, "/clock");
    let root = Catalogue::new("/").unwrap();
    assert_eq!(root.get(TopicKey::WallImpacts(Wall::Top)).unwrap().name, "/wall/top/impacts");
    for bad in ["spacegrains", "/two//slashes", "/9lives", "/sp-ace", ""] {
        assert!(matches!(Catalogue::new(bad), Err(MsgsError::InvalidNamespace(_))), "{bad}");
    }
}

// --- small helpers -------------------------------------------------------------------------

#[test]
fn time_nanosecond_conversions() {
    use builtin_interfaces::Time;
    assert_eq!(Time::from_nanos(1_700_000_001), Time { sec: 1, nanosec: 700_000_001 });
    assert_eq!(Time::from_nanos(-1_700_000_000), Time { sec: -2, nanosec: 300_000_000 });
    assert_eq!(Time::from_nanos(-1_700_000_000).as_nanos(), -1_700_000_000);
    assert_eq!(Time::from_nanos(i64::MAX).sec, i32::MAX);
    assert!((Time { sec: 1, nanosec: 500_000_000 }.as_secs_f64() - 1.5).abs() < 1e-12);
}

#[test]
fn type_info_of_a_message() {
    let info = <sensor_msgs::Imu as RosMessage>::type_info().unwrap();
    assert_eq!(info.ros_name, "sensor_msgs/msg/Imu");
    assert_eq!(info.dds_type_name, "sensor_msgs::msg::dds_::Imu_");
    assert_eq!(info.type_hash, type_hash("sensor_msgs/msg/Imu").unwrap());
    assert_eq!(info.ros2msg_schema.unwrap(), ros2msg_schema("sensor_msgs/msg/Imu").unwrap());
}

// --- docs/ICD.md stays true ----------------------------------------------------------------

fn icd() -> String {
    std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/ICD.md")).unwrap()
}

#[test]
fn icd_tables_match_the_code() {
    let icd = icd();
    let registry = Registry::builtin().unwrap();
    for name in registry.type_names() {
        let row = format!(
            "| `{name}` | `{}` | `{}` |",
            dds_type_name(name).unwrap(),
            registry.type_hash(name).unwrap()
        );
        assert!(icd.contains(&row), "docs/ICD.md lacks or has a stale row: {row}");
    }
    for entry in Catalogue::default().entries() {
        let row = format!("| `{}` | {} |", entry.name, entry.ros_type);
        assert!(icd.contains(&row), "docs/ICD.md lacks {row}");
        // The row's QoS columns are the catalogue's.
        let q = entry.qos;
        let qos = format!(
            "| {} | {} | {} |",
            match q.reliability {
                crate::Reliability::Reliable => "RELIABLE",
                crate::Reliability::BestEffort => "BEST_EFFORT",
            },
            match q.durability {
                crate::Durability::Volatile => "VOLATILE",
                crate::Durability::TransientLocal => "TRANSIENT_LOCAL",
            },
            match q.history {
                crate::History::KeepLast(n) => format!("KEEP_LAST {n}"),
                crate::History::KeepAll => "KEEP_ALL".to_string(),
            }
        );
        let line = icd.lines().find(|l| l.starts_with(&row)).unwrap_or_default();
        assert!(line.ends_with(&qos), "docs/ICD.md's row {line:?} does not end with {qos}");
    }
    let clock_qos = Catalogue::default().get(TopicKey::Clock).unwrap().offered_qos_profiles_yaml();
    assert!(icd.contains(&format!("```\n{clock_qos}\n```")), "QoS example in docs/ICD.md");
}

#[test]
fn point_cloud_layout_and_round_trip() {
    let cloud = sensor_msgs::PointCloud2::from_f32_points(
        std_msgs::Header::default(),
        &["x", "y", "z", "radius", "vz"],
        vec![vec![1.0, 2.0, 3.0, 0.5, -1.0], vec![4.0, 5.0, 6.0, 0.5, 2.0]],
    );
    assert_eq!((cloud.width, cloud.height, cloud.point_step, cloud.row_step), (2, 1, 20, 40));
    assert_eq!(cloud.fields[3].offset, 12);
    assert_eq!(cloud.f32_field("vz").unwrap(), vec![-1.0, 2.0]);
    assert!(cloud.f32_field("intensity").is_none());
    let bytes = encode_cdr(&cloud).unwrap();
    assert_eq!(decode_cdr::<sensor_msgs::PointCloud2>(&bytes).unwrap(), cloud);
    let mut short = cloud.clone();
    short.data.truncate(30);
    assert!(short.f32_field("x").is_none(), "data shorter than the layout");
    assert_eq!(
        constant("sensor_msgs/msg/PointField", "FLOAT32"),
        sensor_msgs::PointField::FLOAT32.to_string()
    );
}
