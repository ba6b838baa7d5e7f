//! The XTCE 1.2 mission database of the gateway (`bridge xtce --out spacegrains.xtce.xml`),
//! generated from the packet definitions ([`super::hk::STRUCTURES`], [`super::hk::EVENTS`],
//! the ST[1] and ST[17] layouts of [`super::tm`], the TCs of [`super::tc`]): every TM packet the
//! gateway sends is a `SequenceContainer` under `CCSDSPacket`, every TC it takes a
//! `MetaCommand`. The file in the repository is checked to be what this module writes
//! (bridge/tests/pus_xtce.rs), and PyPI `space-packet-parser` decodes the gateway's packets
//! with it alone.

use std::fmt::Write as _;

use super::hk::{Kind, Param, EVENTS, STRUCTURES};
use super::{ids, APID};

/// The repository's copy, relative to the repository root.
pub const SHIPPED_PATH: &str = "spacegrains.xtce.xml";

const NS: &str = "http://www.omg.org/spec/XTCE/20180204";

fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// An unsigned integer type of `bits` bits.
fn uint_type(out: &mut String, name: &str, bits: u32) {
    let _ = writeln!(
        out,
        "      <xtce:IntegerParameterType name=\"{name}\" signed=\"false\" sizeInBits=\"{bits}\">\n        \
         <xtce:IntegerDataEncoding sizeInBits=\"{bits}\" encoding=\"unsigned\"/>\n      </xtce:IntegerParameterType>"
    );
}

fn param_type(out: &mut String, type_name: &str, p: &Param) {
    let units = if p.unit.is_empty() {
        String::new()
    } else {
        format!("\n        <xtce:UnitSet><xtce:Unit>{}</xtce:Unit></xtce:UnitSet>", esc(p.unit))
    };
    match p.kind {
        Kind::F64 => {
            let _ = writeln!(
                out,
                "      <xtce:FloatParameterType name=\"{type_name}\" sizeInBits=\"64\">{units}\n        \
                 <xtce:FloatDataEncoding sizeInBits=\"64\" encoding=\"IEEE754_1985\"/>\n      </xtce:FloatParameterType>"
            );
        }
        k => {
            let bits = k.bytes() * 8;
            let _ = writeln!(
                out,
                "      <xtce:IntegerParameterType name=\"{type_name}\" signed=\"false\" sizeInBits=\"{bits}\">{units}\n        \
                 <xtce:IntegerDataEncoding sizeInBits=\"{bits}\" encoding=\"unsigned\"/>\n      </xtce:IntegerParameterType>"
            );
        }
    }
}

/// The header parameters: (name, bits, description).
const PRIMARY: [(&str, u32, &str); 7] = [
    ("VERSION", 3, "CCSDS packet version number (0)"),
    ("PKT_TYPE", 1, "packet type: 0 TM, 1 TC"),
    ("SEC_HDR_FLG", 1, "secondary header flag (1)"),
    ("PKT_APID", 11, "application process ID"),
    ("SEQ_FLGS", 2, "sequence flags (3: unsegmented)"),
    ("SRC_SEQ_CTR", 14, "packet sequence count"),
    ("PKT_LEN", 16, "packet data length: bytes after the primary header, minus one"),
];
const SECONDARY: [(&str, u32, &str); 8] = [
    ("PUS_VERSION", 4, "PUS version (2: PUS-C)"),
    ("TIME_REF_STATUS", 4, "spacecraft time reference status"),
    ("SERVICE", 8, "service type ID"),
    ("SUBTYPE", 8, "message subtype ID"),
    ("MSG_COUNTER", 16, "message type counter (per service)"),
    ("DEST_ID", 16, "destination ID"),
    ("CUC_COARSE_S", 32, "on-board time: seconds since the mission epoch (CUC, P-field 0x2E implicit)"),
    ("CUC_FINE", 16, "on-board time: fraction of a second, units of 2^-16 s"),
];
const REQUEST: [(&str, u32, &str); 2] = [
    ("TC_PACKET_ID", 16, "request ID: the TC's packet version, type, secondary header flag and APID"),
    ("TC_SEQ_CTRL", 16, "request ID: the TC's sequence flags and count"),
];

/// The parameters of every packet: (parameter name, type name, description).
fn parameters() -> Vec<(String, String, String)> {
    let mut out = Vec::new();
    for (name, bits, d) in PRIMARY.iter().chain(&SECONDARY).chain(&REQUEST) {
        out.push((name.to_string(), format!("U{bits}_Type"), d.to_string()));
    }
    for (name, d) in [
        ("SID", "housekeeping structure ID"),
        ("EVENT_ID", "event definition ID"),
        ("FAILURE_CODE", "failure code (docs/pus.md, Failure codes)"),
        ("PKT_CRC", "CRC-16/CCITT-FALSE of the packet"),
    ] {
        out.push((name.into(), "U16_Type".into(), d.into()));
    }
    out.push((
        "FAILURE_REASON".into(),
        "FAILURE_REASON_Type".into(),
        "why, UTF-8 (the drive/ack reason for a start failure)".into(),
    ));
    out
}

fn qualified(group: &str, p: &Param) -> String {
    format!("{group}_{}", p.name)
}

fn telemetry_types(out: &mut String) {
    out.push_str("    <xtce:ParameterTypeSet>\n");
    for bits in [1, 2, 3, 4, 8, 11, 14, 16, 32] {
        uint_type(out, &format!("U{bits}_Type"), bits);
    }
    // The reason fills the packet up to the CRC: PKT_LEN + 7 bytes in all, less 27 of headers,
    // request ID, code and CRC.
    out.push_str(
        "      <xtce:StringParameterType name=\"FAILURE_REASON_Type\">\n        <xtce:StringDataEncoding encoding=\"UTF-8\">\n          \
         <xtce:Variable maxSizeInBits=\"8192\">\n            <xtce:DynamicValue>\n              \
         <xtce:ParameterInstanceRef parameterRef=\"PKT_LEN\" useCalibratedValue=\"false\"/>\n              \
         <xtce:LinearAdjustment intercept=\"-160\" slope=\"8\"/>\n            </xtce:DynamicValue>\n          \
         </xtce:Variable>\n        </xtce:StringDataEncoding>\n      </xtce:StringParameterType>\n",
    );
    for s in &STRUCTURES {
        for p in s.params {
            param_type(out, &format!("{}_Type", qualified(s.name, p)), p);
        }
    }
    for e in &EVENTS {
        for p in e.params {
            param_type(out, &format!("{}_Type", qualified(e.name, p)), p);
        }
    }
    out.push_str("    </xtce:ParameterTypeSet>\n");
}

fn telemetry_parameters(out: &mut String) {
    out.push_str("    <xtce:ParameterSet>\n");
    let mut one = |name: &str, ty: &str, d: &str| {
        let _ = writeln!(
            out,
            "      <xtce:Parameter name=\"{name}\" parameterTypeRef=\"{ty}\" shortDescription=\"{}\"/>",
            esc(d)
        );
    };
    for (name, ty, d) in parameters() {
        one(&name, &ty, &d);
    }
    for s in &STRUCTURES {
        for p in s.params {
            let q = qualified(s.name, p);
            one(&q, &format!("{q}_Type"), p.description);
        }
    }
    for e in &EVENTS {
        for p in e.params {
            let q = qualified(e.name, p);
            one(&q, &format!("{q}_Type"), p.description);
        }
    }
    out.push_str("    </xtce:ParameterSet>\n");
}

/// One `SequenceContainer`: its entries, its base and the comparisons that select it.
fn container(
    out: &mut String,
    name: &str,
    abstract_: bool,
    entries: &[String],
    base: Option<(&str, &[(&str, u32)])>,
) {
    let abs = if abstract_ { " abstract=\"true\"" } else { "" };
    let _ = writeln!(out, "      <xtce:SequenceContainer name=\"{name}\"{abs}>\n        <xtce:EntryList>");
    for e in entries {
        let _ = writeln!(out, "          <xtce:ParameterRefEntry parameterRef=\"{e}\"/>");
    }
    out.push_str("        </xtce:EntryList>\n");
    if let Some((base, criteria)) = base {
        let _ = writeln!(out, "        <xtce:BaseContainer containerRef=\"{base}\">");
        if !criteria.is_empty() {
            out.push_str("          <xtce:RestrictionCriteria>\n            <xtce:ComparisonList>\n");
            for (p, v) in criteria {
                let _ = writeln!(
                    out,
                    "              <xtce:Comparison parameterRef=\"{p}\" value=\"{v}\" useCalibratedValue=\"false\"/>"
                );
            }
            out.push_str("            </xtce:ComparisonList>\n          </xtce:RestrictionCriteria>\n");
        }
        out.push_str("        </xtce:BaseContainer>\n");
    }
    out.push_str("      </xtce:SequenceContainer>\n");
}

fn names(list: &[(&str, u32, &str)]) -> Vec<String> {
    list.iter().map(|(n, _, _)| n.to_string()).collect()
}

fn containers(out: &mut String) {
    out.push_str("    <xtce:ContainerSet>\n");
    container(out, "CCSDSPacket", true, &names(&PRIMARY), None);
    let tm = [("PKT_APID", u32::from(APID)), ("PKT_TYPE", 0)];
    container(out, "PUS_TM", true, &names(&SECONDARY), Some(("CCSDSPacket", &tm)));
    let crc = "PKT_CRC".to_string();
    let request = names(&REQUEST);
    for (sub, what) in [(1u8, "ACCEPTANCE_SUCCESS"), (3, "START_SUCCESS"), (7, "COMPLETION_SUCCESS")] {
        let entries: Vec<String> = request.iter().cloned().chain([crc.clone()]).collect();
        let c = [("SERVICE", u32::from(ids::VERIFICATION)), ("SUBTYPE", u32::from(sub))];
        container(out, &format!("TM_1_{sub}_{what}"), false, &entries, Some(("PUS_TM", &c)));
    }
    for (sub, what) in [(2u8, "ACCEPTANCE_FAILURE"), (4, "START_FAILURE"), (8, "COMPLETION_FAILURE")] {
        let tail = ["FAILURE_CODE".to_string(), "FAILURE_REASON".into(), crc.clone()];
        let entries: Vec<String> = request.iter().cloned().chain(tail).collect();
        let c = [("SERVICE", u32::from(ids::VERIFICATION)), ("SUBTYPE", u32::from(sub))];
        container(out, &format!("TM_1_{sub}_{what}"), false, &entries, Some(("PUS_TM", &c)));
    }
    let c = [("SERVICE", u32::from(ids::TEST)), ("SUBTYPE", u32::from(ids::TEST_PONG))];
    container(out, "TM_17_2_PONG", false, std::slice::from_ref(&crc), Some(("PUS_TM", &c)));
    let c = [("SERVICE", u32::from(ids::HK)), ("SUBTYPE", u32::from(ids::HK_REPORT))];
    container(out, "TM_3_25_HK", true, &["SID".to_string()], Some(("PUS_TM", &c)));
    for s in &STRUCTURES {
        let entries: Vec<String> =
            s.params.iter().map(|p| qualified(s.name, p)).chain([crc.clone()]).collect();
        let c = [("SID", u32::from(s.sid))];
        container(out, &format!("HK_{}", s.name.to_uppercase()), false, &entries, Some(("TM_3_25_HK", &c)));
    }
    let c = [("SERVICE", u32::from(ids::EVENT))];
    container(out, "TM_5_EVENT", true, &["EVENT_ID".to_string()], Some(("PUS_TM", &c)));
    for e in &EVENTS {
        let entries: Vec<String> =
            e.params.iter().map(|p| qualified(e.name, p)).chain([crc.clone()]).collect();
        let c = [("EVENT_ID", u32::from(e.id))];
        container(out, &format!("EV_{}", e.name.to_uppercase()), false, &entries, Some(("TM_5_EVENT", &c)));
    }
    out.push_str("    </xtce:ContainerSet>\n");
}

/// A telecommand argument: name, bits (0: a float64), description.
type Arg = (&'static str, u32, &'static str);

/// A TC: name, service, subtype, function ID (ST[8]), arguments, description.
type Command = (&'static str, u8, u8, Option<u16>, &'static [Arg], &'static str);

/// The TCs.
const COMMANDS: [Command; 5] = [
    ("PING", ids::TEST, ids::TEST_PING, None, &[], "TC[17,1] are-you-alive: TM[17,2]"),
    (
        "SET_DRIVE",
        ids::FUNCTION,
        ids::FUNCTION_PERFORM,
        Some(ids::FN_SET_DRIVE),
        &[
            ("command_id", 32, "identifier, echoed on drive/ack"),
            ("piston", 8, "0 bottom, 1 top, 2 both"),
            ("amplitude_m", 0, "zero-to-peak amplitude (m)"),
            ("frequency_hz", 0, "drive frequency (Hz)"),
            ("phase_rad", 0, "phase (rad); NaN keeps it"),
            ("ramp_s", 0, "ramp duration (s); 0: the shortest within the motor envelope"),
        ],
        "TC[8,1] SET_DRIVE: the fields of drive/set, validated as drive/set",
    ),
    (
        "STOP_DRIVE",
        ids::FUNCTION,
        ids::FUNCTION_PERFORM,
        Some(ids::FN_STOP_DRIVE),
        &[("command_id", 32, "identifier, echoed on drive/ack"), ("ramp_s", 0, "ramp duration (s); 0: the shortest")],
        "TC[8,1] STOP_DRIVE: both pistons to amplitude 0 at the drive's frequency",
    ),
    (
        "SET_HK_INTERVAL",
        ids::HK,
        ids::HK_SET_INTERVALS,
        None,
        &[
            ("n", 8, "number of structures that follow (1 here)"),
            ("sid", 16, "housekeeping structure ID"),
            ("interval_ms", 32, "collection interval (ms of simulated time); 0 stops it"),
        ],
        "TC[3,31] modify the collection interval of a housekeeping structure",
    ),
    (
        "INSERT_TIME_TAGGED",
        ids::SCHEDULING,
        ids::SCHEDULING_INSERT,
        None,
        &[
            ("release_coarse_s", 32, "release time: seconds since the mission epoch (CUC)"),
            ("release_fine", 16, "release time: fraction, units of 2^-16 s"),
        ],
        "TC[11,4] insert an activity: the release time, then the whole TC to release (appended by the ground)",
    ),
];

fn argument_types(out: &mut String) {
    out.push_str("    <xtce:ArgumentTypeSet>\n");
    for bits in [2, 3, 4, 8, 11, 14, 16, 32] {
        let _ = writeln!(
            out,
            "      <xtce:IntegerArgumentType name=\"ARG_U{bits}_Type\" signed=\"false\" sizeInBits=\"{bits}\">\n        \
             <xtce:IntegerDataEncoding sizeInBits=\"{bits}\" encoding=\"unsigned\"/>\n      </xtce:IntegerArgumentType>"
        );
    }
    out.push_str(
        "      <xtce:FloatArgumentType name=\"ARG_F64_Type\" sizeInBits=\"64\">\n        \
         <xtce:FloatDataEncoding sizeInBits=\"64\" encoding=\"IEEE754_1985\"/>\n      </xtce:FloatArgumentType>\n",
    );
    out.push_str("    </xtce:ArgumentTypeSet>\n");
}

fn arg_type(bits: u32) -> String {
    if bits == 0 {
        "ARG_F64_Type".into()
    } else {
        format!("ARG_U{bits}_Type")
    }
}

/// The abstract PUS-C TC every command derives from: primary and secondary header. The ground
/// fills `seq_count`, `packet_length` and appends the CRC-16/CCITT-FALSE (Yamcs: its PUS
/// command post-processor; OpenC3: the CRC accessor), as the XTCE 1.2 command model has no CRC.
fn base_command(out: &mut String) {
    out.push_str("      <xtce:MetaCommand name=\"PUS_TC\" abstract=\"true\">\n        <xtce:ArgumentList>\n");
    let args: [(&str, u32, &str); 6] = [
        ("seq_count", 14, "0"),
        ("packet_length", 16, "0"),
        ("ack_flags", 4, "15"),
        ("service", 8, "0"),
        ("subtype", 8, "0"),
        ("source_id", 16, "0"),
    ];
    for (n, bits, init) in args {
        let _ = writeln!(
            out,
            "          <xtce:Argument name=\"{n}\" argumentTypeRef=\"ARG_U{bits}_Type\" initialValue=\"{init}\"/>"
        );
    }
    out.push_str("        </xtce:ArgumentList>\n        <xtce:CommandContainer name=\"PUS_TC_Container\">\n          <xtce:EntryList>\n");
    // Version 0, type TC, secondary header, APID; sequence flags 0b11.
    let id = 0x1800 | APID;
    let _ = writeln!(
        out,
        "            <xtce:FixedValueEntry name=\"packet_id\" binaryValue=\"{id:04X}\" sizeInBits=\"16\"/>"
    );
    out.push_str(
        "            <xtce:FixedValueEntry name=\"seq_flags\" binaryValue=\"03\" sizeInBits=\"2\"/>\n",
    );
    out.push_str("            <xtce:ArgumentRefEntry argumentRef=\"seq_count\"/>\n");
    out.push_str("            <xtce:ArgumentRefEntry argumentRef=\"packet_length\"/>\n");
    out.push_str(
        "            <xtce:FixedValueEntry name=\"pus_version\" binaryValue=\"02\" sizeInBits=\"4\"/>\n",
    );
    for n in ["ack_flags", "service", "subtype", "source_id"] {
        let _ = writeln!(out, "            <xtce:ArgumentRefEntry argumentRef=\"{n}\"/>");
    }
    out.push_str(
        "          </xtce:EntryList>\n        </xtce:CommandContainer>\n      </xtce:MetaCommand>\n",
    );
}

fn commands(out: &mut String) {
    out.push_str("  <xtce:CommandMetaData>\n");
    argument_types(out);
    out.push_str("    <xtce:MetaCommandSet>\n");
    base_command(out);
    for (name, service, subtype, function, args, description) in COMMANDS {
        let _ = writeln!(
            out,
            "      <xtce:MetaCommand name=\"{name}\" shortDescription=\"{}\">",
            esc(description)
        );
        let _ = writeln!(
            out,
            "        <xtce:BaseMetaCommand metaCommandRef=\"PUS_TC\">\n          <xtce:ArgumentAssignmentList>\n            \
             <xtce:ArgumentAssignment argumentName=\"service\" argumentValue=\"{service}\"/>\n            \
             <xtce:ArgumentAssignment argumentName=\"subtype\" argumentValue=\"{subtype}\"/>\n          \
             </xtce:ArgumentAssignmentList>\n        </xtce:BaseMetaCommand>"
        );
        if !args.is_empty() {
            out.push_str("        <xtce:ArgumentList>\n");
            for (a, bits, d) in args {
                let _ = writeln!(
                    out,
                    "          <xtce:Argument name=\"{a}\" argumentTypeRef=\"{}\" shortDescription=\"{}\"/>",
                    arg_type(*bits),
                    esc(d)
                );
            }
            out.push_str("        </xtce:ArgumentList>\n");
        }
        let _ = writeln!(
            out,
            "        <xtce:CommandContainer name=\"{name}_Container\">\n          <xtce:EntryList>"
        );
        if let Some(f) = function {
            let _ = writeln!(out, "            <xtce:FixedValueEntry name=\"function_id\" binaryValue=\"{f:04X}\" sizeInBits=\"16\"/>");
        }
        for (a, _, _) in args {
            let _ = writeln!(out, "            <xtce:ArgumentRefEntry argumentRef=\"{a}\"/>");
        }
        out.push_str("          </xtce:EntryList>\n          <xtce:BaseContainer containerRef=\"PUS_TC_Container\"/>\n        </xtce:CommandContainer>\n      </xtce:MetaCommand>\n");
    }
    out.push_str("    </xtce:MetaCommandSet>\n  </xtce:CommandMetaData>\n");
}

/// The whole XTCE document.
pub fn document() -> String {
    let mut out = String::new();
    let _ = writeln!(out, "<?xml version=\"1.0\" encoding=\"UTF-8\"?>");
    let _ = writeln!(
        out,
        "<!-- Generated by `bridge xtce` from bridge/src/pus (docs/pus.md); do not edit: regenerate. -->"
    );
    let _ = writeln!(
        out,
        "<xtce:SpaceSystem xmlns:xtce=\"{NS}\" xmlns:xsi=\"http://www.w3.org/2001/XMLSchema-instance\" \
         xsi:schemaLocation=\"{NS} https://www.omg.org/spec/XTCE/20180204/SpaceSystem.xsd\" name=\"SpaceGrains\" \
         shortDescription=\"SpaceGrains digital twin: the PUS-C gateway's TM and TC, APID {APID}\">"
    );
    out.push_str("  <xtce:TelemetryMetaData>\n");
    telemetry_types(&mut out);
    telemetry_parameters(&mut out);
    containers(&mut out);
    out.push_str("  </xtce:TelemetryMetaData>\n");
    commands(&mut out);
    out.push_str("</xtce:SpaceSystem>\n");
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_structure_and_event_has_a_container() {
        let doc = document();
        for s in &STRUCTURES {
            assert!(doc.contains(&format!("name=\"HK_{}\"", s.name.to_uppercase())), "{}", s.name);
        }
        for e in &EVENTS {
            assert!(doc.contains(&format!("name=\"EV_{}\"", e.name.to_uppercase())), "{}", e.name);
        }
        assert_eq!(doc.matches("<xtce:MetaCommand ").count(), COMMANDS.len() + 1);
    }
}
