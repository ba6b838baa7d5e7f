//! Every shipped protocol parses, validates and builds an engine configuration (the
//! protocol crate boundary: recordings → sim_node::protocol → granular).
#![allow(clippy::unwrap_used)]

use granular::SimConfig;
use sim_node::protocol::Protocol;

#[test]
fn shipped_protocols_build_valid_engine_configurations() {
    for p in recordings::PROTOCOLS {
        let proto = Protocol::from_toml_str(p.toml, p.name).unwrap_or_else(|e| panic!("{}: {e}", p.name));
        let cfg: SimConfig = proto.sim_config(None, None).unwrap_or_else(|e| panic!("{}: {e}", p.name));
        cfg.validate().unwrap();
        assert!(proto.duration_s() > 0.0, "{}", p.name);
        assert!(!proto.schedule().commands.is_empty(), "{}", p.name);
    }
}
