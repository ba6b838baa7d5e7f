//! Opens the transports `sim_node run` was asked for (`--ros2`, `--zenoh CONFIG`, `--pus ENDPOINT`).

use anyhow::{Context, Result};
use bridge::{BusConfig, Transport};
use msgs::catalogue::Catalogue;

use crate::BusArgs;

/// One transport per bus option, all sharing one [`BusConfig`] (domain from ROS_DOMAIN_ID).
/// The PUS gateway counts its on-board time (CUC) from the run's mission epoch, the instant of
/// simulated t = 0, so that CUC time is simulated time and a TM's stamp is the recording's.
pub fn open_transports(
    bus: &BusArgs,
    catalogue: &Catalogue,
    epoch: sim_node::mission::MissionEpoch,
) -> Result<Vec<Box<dyn Transport>>> {
    let mut out = Vec::new();
    if bus.ros2 || bus.zenoh.is_some() {
        let cfg = BusConfig::from_env(&bus.node_name, catalogue.namespace())?;
        out = bridge::transports::open_transports(&cfg, bus.ros2, bus.zenoh.as_deref(), catalogue)
            .context("--ros2/--zenoh")?;
    }
    if let Some(endpoint) = &bus.pus {
        out.push(bridge::transports::open_pus(endpoint, epoch.unix_ns(), catalogue).context("--pus")?);
    }
    Ok(out)
}
