//! Property tests of the decoders (issue 20: fuzzing for every decoder): whatever bytes arrive,
//! the schema-driven decoder and the typed command decoders return a value or an error, never
//! panic, and a valid message with a byte changed or cut still decodes or is refused cleanly.
//! `PROPTEST_CASES` sets the number of cases (default 256; `scripts/fuzz.sh` runs many more).

use msgs::registry::Registry;
use msgs::spacegrains_msgs::{DriveCommand, SetDriveRequest};
use proptest::prelude::*;

fn command_bytes() -> Vec<u8> {
    let cmd = DriveCommand {
        id: 7,
        piston: 2,
        amplitude_m: 0.005,
        frequency_hz: 10.0,
        phase_rad: f64::NAN,
        ramp_s: 0.1,
    };
    msgs::encode_cdr(&cmd).unwrap_or_default()
}

/// Arbitrary bytes, most behind a valid little-endian CDR header so that the decoders get past
/// it, with small numbers frequent (lengths and counts that fit).
fn payload() -> impl Strategy<Value = Vec<u8>> {
    let byte = prop_oneof![3 => 0u8..4, 1 => any::<u8>()];
    prop_oneof![
        1 => proptest::collection::vec(any::<u8>(), 0..64),
        4 => proptest::collection::vec(byte, 0..512).prop_map(|b| [vec![0, 1, 0, 0], b].concat()),
    ]
}

proptest! {
    #[test]
    fn every_builtin_type_decodes_arbitrary_bytes_without_panicking(bytes in payload()) {
        let registry = Registry::builtin().expect("builtin registry");
        for name in registry.type_names() {
            let _ = msgs::dynamic::decode_leaves(registry, name, &bytes);
        }
    }

    #[test]
    fn commands_decode_any_bytes_to_a_value_or_an_error(bytes in payload()) {
        let _ = msgs::decode_cdr::<DriveCommand>(&bytes);
        let _ = msgs::decode_cdr::<SetDriveRequest>(&bytes);
    }

    #[test]
    fn a_damaged_command_is_decoded_or_refused(at in 0usize..64, value in any::<u8>(), cut in 0usize..64) {
        let mut bytes = command_bytes();
        prop_assume!(!bytes.is_empty());
        let i = at % bytes.len();
        bytes[i] = value;
        let registry = Registry::builtin().expect("builtin registry");
        let typed = msgs::decode_cdr::<DriveCommand>(&bytes);
        let dynamic = msgs::dynamic::decode_leaves(registry, "spacegrains_msgs/msg/DriveCommand", &bytes);
        // The two decoders agree on whether the bytes are a DriveCommand.
        prop_assert_eq!(typed.is_ok(), dynamic.is_ok(), "typed {:?} dynamic {:?}", typed, dynamic);
        bytes.truncate(cut.min(bytes.len()));
        let _ = msgs::decode_cdr::<DriveCommand>(&bytes);
    }
}
