//! Prints the interface as Markdown tables: every type with its DDS name and RIHS01 hash, and
//! every catalogue entry with its type, rate and QoS (the tables of docs/ICD.md).
//!
//! `cargo run -p msgs --example interface_table [namespace]`

use msgs::{Catalogue, Direction, Durability, History, MsgsError, Rate, Registry, Reliability};

fn main() -> Result<(), MsgsError> {
    let namespace = std::env::args().nth(1).unwrap_or_else(|| msgs::DEFAULT_NAMESPACE.to_string());
    let registry = Registry::builtin()?;
    println!("| type | DDS type name | type hash |\n|---|---|---|");
    for name in registry.type_names() {
        println!("| `{name}` | `{}` | `{}` |", msgs::dds_type_name(name)?, registry.type_hash(name)?);
    }
    println!();
    println!("| name | type | direction | default rate | reliability | durability | history |");
    println!("|---|---|---|---|---|---|---|");
    for e in Catalogue::new(&namespace)?.entries() {
        let direction = match e.direction {
            Direction::Published => "published",
            Direction::Subscribed => "subscribed",
            Direction::Service => "service",
            Direction::Recorded => "recorded",
        };
        let rate = match e.rate {
            Rate::Periodic { hz } => format!("{hz} Hz"),
            Rate::OnEvent => "on event".to_string(),
        };
        let reliability = match e.qos.reliability {
            Reliability::Reliable => "RELIABLE",
            Reliability::BestEffort => "BEST_EFFORT",
        };
        let durability = match e.qos.durability {
            Durability::Volatile => "VOLATILE",
            Durability::TransientLocal => "TRANSIENT_LOCAL",
        };
        let history = match e.qos.history {
            History::KeepLast(n) => format!("KEEP_LAST {n}"),
            History::KeepAll => "KEEP_ALL".to_string(),
        };
        println!(
            "| `{}` | {} | {direction} | {rate} | {reliability} | {durability} | {history} |",
            e.name, e.ros_type
        );
    }
    Ok(())
}
