//! Where the transports are opened: the one module that knows every transport, so that the
//! trait module ([`crate::bus`]) and the transports (`crate::dds`, `crate::zenoh`) do not
//! know each other.

use crate::bus::{BusConfig, BusError, Listener, Transport};

/// Opens the transports a command line asked for: ROS 2 over DDS (`ros2`) and/or Zenoh with
/// the configuration file `zenoh`, all sharing `cfg`. A transport this build lacks (its cargo
/// feature is off) is an error naming the feature.
pub fn open_transports(
    cfg: &BusConfig,
    ros2: bool,
    zenoh: Option<&std::path::Path>,
    catalogue: &msgs::catalogue::Catalogue,
) -> Result<Vec<Box<dyn Transport>>, BusError> {
    #[cfg_attr(not(any(feature = "dds", feature = "zenoh")), allow(unused_mut))]
    let mut out: Vec<Box<dyn Transport>> = Vec::new();
    if ros2 {
        #[cfg(feature = "dds")]
        out.push(Box::new(crate::dds::DdsTransport::open(cfg, catalogue)?));
        #[cfg(not(feature = "dds"))]
        return Err(missing_feature("dds"));
    }
    if let Some(config) = zenoh {
        #[cfg(feature = "zenoh")]
        out.push(Box::new(crate::zenoh::ZenohTransport::open(cfg, config, catalogue)?));
        #[cfg(not(feature = "zenoh"))]
        {
            let _ = config;
            return Err(missing_feature("zenoh"));
        }
    }
    let _ = (cfg, catalogue);
    Ok(out)
}

/// Opens the PUS gateway (`--pus ENDPOINT`, docs/pus.md) for the twin of `catalogue`, its
/// mission epoch `epoch_unix_ns` (ns since the Unix epoch; 0: the run's start as today's
/// stamps count it). Without the `pus` feature: an error naming it.
pub fn open_pus(
    endpoint: &str,
    epoch_unix_ns: i64,
    catalogue: &msgs::catalogue::Catalogue,
) -> Result<Box<dyn Transport>, BusError> {
    #[cfg(feature = "pus")]
    {
        let endpoint = endpoint
            .parse::<crate::pus::PusEndpoint>()
            .map_err(|message| BusError::Setup { transport: "pus", message })?;
        let cfg = crate::pus::PusConfig { epoch_unix_ns, ..crate::pus::PusConfig::new(endpoint) };
        Ok(Box::new(crate::pus::PusTransport::open(&cfg, catalogue)?))
    }
    #[cfg(not(feature = "pus"))]
    {
        let _ = (endpoint, epoch_unix_ns, catalogue);
        Err(BusError::Setup { transport: "pus", message: "this build has no `pus` feature".into() })
    }
}

/// Opens the listeners (`bridge record`) for the same options as [`open_transports`].
pub fn open_listeners(
    cfg: &BusConfig,
    ros2: bool,
    zenoh: Option<&std::path::Path>,
    catalogue: &msgs::catalogue::Catalogue,
) -> Result<Vec<Box<dyn Listener>>, BusError> {
    #[cfg_attr(not(any(feature = "dds", feature = "zenoh")), allow(unused_mut))]
    let mut out: Vec<Box<dyn Listener>> = Vec::new();
    if ros2 {
        #[cfg(feature = "dds")]
        out.push(Box::new(crate::dds::DdsListener::open(cfg, catalogue)?));
        #[cfg(not(feature = "dds"))]
        return Err(missing_feature("dds"));
    }
    if let Some(config) = zenoh {
        #[cfg(feature = "zenoh")]
        out.push(Box::new(crate::zenoh::ZenohListener::open(cfg, config, catalogue)?));
        #[cfg(not(feature = "zenoh"))]
        {
            let _ = config;
            return Err(missing_feature("zenoh"));
        }
    }
    let _ = (cfg, catalogue);
    Ok(out)
}

#[cfg(not(all(feature = "dds", feature = "zenoh")))]
fn missing_feature(feature: &'static str) -> BusError {
    BusError::Setup { transport: feature, message: format!("this build has no `{feature}` feature") }
}
