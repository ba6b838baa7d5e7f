//! What the Zenoh access-control list refused, counted: Zenoh drops a refused message inside the
//! twin's own session (its ingress interceptor), before any callback of the twin, so the twin
//! reads the count from the session's own metrics (zenoh's `stats` feature), in the admin
//! space that a session with an access-control list opens for reading
//! (`@/<zid>/<whatami>/metrics`, OpenMetrics text).

use std::collections::BTreeMap;
use std::time::Duration;

use ::zenoh::{Session, Wait};

/// Puts and queries the access-control list refused on the way in (commands and service calls a
/// peer was not allowed to send), by remote peer (its Zenoh id).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct AclRefusals {
    /// Refused puts and queries per remote peer: its Zenoh id, and over TLS its certificate's
    /// common name.
    pub by_peer: BTreeMap<String, u64>,
}

impl AclRefusals {
    /// Every refused message.
    pub fn total(&self) -> u64 {
        self.by_peer.values().sum()
    }
}

/// Reads the session's metrics and counts what the access-control list refused on the way in.
///
/// # Errors
/// A message when the admin space does not answer (it is opened only for a session whose
/// configuration enables access control) or answers something else than metrics.
pub fn refused_by_acl(session: &Session) -> Result<AclRefusals, String> {
    // `disconnected=true`: a peer refused and gone before the count still counts.
    let selector =
        format!("@/{}/**/metrics?descriptors=false;compression=false;disconnected=true", session.zid());
    let replies = session
        .get(selector.as_str())
        .timeout(Duration::from_secs(2))
        .wait()
        .map_err(|e| format!("querying {selector}: {e}"))?;
    let mut text = String::new();
    while let Ok(reply) = replies.recv() {
        match reply.result() {
            Ok(sample) => text.push_str(&sample.payload().try_to_string().map_err(|e| e.to_string())?),
            Err(e) => return Err(format!("{selector}: {}", e.payload().try_to_string().unwrap_or_default())),
        }
    }
    if text.is_empty() {
        return Err(format!("{selector}: no reply (is the admin space open?)"));
    }
    if std::env::var("SPACEGRAINS_DEBUG_ZENOH_METRICS").is_ok() {
        eprintln!("{text}");
    }
    Ok(parse_refusals(&text))
}

/// Counts, in OpenMetrics text, the received puts and queries dropped for access control: the
/// `_count` of each per-transport dropped-payload histogram series
/// (`zenoh_rx_network_message_dropped_payload_per_transport_bytes_count`) labelled
/// `reason="access-control"` and `message="put"` or `"query"`, summed by remote peer: its
/// Zenoh id and, over TLS, its certificate's common name. (Refused declarations, e.g. a
/// liveliness token, are not commands and not counted; the series without a remote peer are
/// the same drops summed over peers.)
///
/// ```
/// let text = r#"zenoh_rx_network_message_dropped_payload_per_transport_bytes_count{message="put",reason="access-control",remote_zid="9fca",remote_cn="spacegrains-observer"} 10
/// zenoh_rx_network_message_dropped_payload_bytes_count{message="put",reason="access-control"} 10"#;
/// let refused = bridge::zenoh::acl_stats::parse_refusals(text);
/// assert_eq!(refused.total(), 10);
/// assert_eq!(refused.by_peer["9fca (certificate spacegrains-observer)"], 10);
/// ```
pub fn parse_refusals(text: &str) -> AclRefusals {
    const SERIES: &str = "zenoh_rx_network_message_dropped_payload_per_transport_bytes_count";
    let mut out = AclRefusals::default();
    for line in text.lines() {
        let Some((series, value)) = line.rsplit_once(' ') else { continue };
        let Some((name, labels)) = series.split_once('{') else { continue };
        let refused_command = matches!(label(labels, "message"), Some("put" | "query"));
        if name != SERIES || label(labels, "reason") != Some("access-control") || !refused_command {
            continue;
        }
        let Ok(n) = value.trim().parse::<f64>() else { continue };
        let zid = label(labels, "remote_zid").unwrap_or("unknown");
        let peer = match label(labels, "remote_cn") {
            Some(cn) if !cn.is_empty() => format!("{zid} (certificate {cn})"),
            _ => zid.to_string(),
        };
        *out.by_peer.entry(peer).or_default() += n as u64;
    }
    out
}

/// The value of label `key` in `a="x",b="y"}`.
fn label<'a>(labels: &'a str, key: &str) -> Option<&'a str> {
    let start = labels.find(&format!("{key}=\""))? + key.len() + 2;
    let rest = &labels[start..];
    Some(&rest[..rest.find('"')?])
}
