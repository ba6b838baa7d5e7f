//! [`PusTransport`]: the gateway ([`super::gateway`]) on its link ([`super::link`]) as a
//! [`Transport`] of the node.

use std::sync::atomic::Ordering;
use std::time::Duration;

use msgs::catalogue::{Catalogue, TopicSpec};
use msgs::spacegrains_msgs::SetDriveResponse;

use super::gateway::{Gateway, GatewayStats, RawPacket};
use super::link::Link;
use super::PusConfig;
use crate::bus::{BusError, Incoming, ReplyToken, Transport, TransportStats};

/// The PUS gateway as a transport.
#[derive(Debug)]
pub struct PusTransport {
    gateway: Gateway,
    link: Link,
    raw: Vec<Vec<u8>>,
    tm: Vec<Vec<u8>>,
}

fn setup(message: String) -> BusError {
    BusError::Setup { transport: "pus", message }
}

impl PusTransport {
    /// Opens the link of `cfg` (binding its address) and the gateway for `catalogue`.
    pub fn open(cfg: &PusConfig, catalogue: &Catalogue) -> Result<Self, BusError> {
        let link = Link::open(&cfg.endpoint, cfg.queue_depth)
            .map_err(|e| setup(format!("{:?} {}: {e}", cfg.endpoint.framing, cfg.endpoint.bind)))?;
        Ok(PusTransport { gateway: Gateway::new(cfg, catalogue), link, raw: Vec::new(), tm: Vec::new() })
    }

    /// The address the link is bound to.
    pub fn local_addr(&self) -> std::net::SocketAddr {
        self.link.local
    }

    /// The gateway's own counts.
    pub fn gateway_stats(&self) -> GatewayStats {
        self.gateway.stats()
    }

    fn flush(&mut self) {
        self.gateway.take_tm(&mut self.tm);
        for p in self.tm.drain(..) {
            self.link.send(p);
        }
    }
}

impl Transport for PusTransport {
    fn name(&self) -> &'static str {
        "pus"
    }

    fn publish(&mut self, topic: &TopicSpec, stamp_ns: i64, cdr: &[u8]) -> Result<(), BusError> {
        self.gateway.set_ground(self.link.has_ground());
        self.gateway.on_publish(topic.key, stamp_ns, cdr);
        self.flush();
        Ok(())
    }

    fn set_time(&mut self, sim_ns: i64) {
        self.gateway.advance(sim_ns);
    }

    fn poll(&mut self, into: &mut Vec<Incoming>) -> Result<(), BusError> {
        self.link.receive(&mut self.raw);
        for packet in std::mem::take(&mut self.raw) {
            self.gateway.on_tc(&packet, into);
        }
        self.gateway.release_due(into);
        self.gateway.set_ground(self.link.has_ground());
        self.gateway.housekeeping();
        self.flush();
        Ok(())
    }

    fn respond(&mut self, token: ReplyToken, response_cdr: &[u8]) -> Result<(), BusError> {
        let resp: SetDriveResponse = msgs::decode_cdr(response_cdr).map_err(|e| BusError::Stopped {
            transport: "pus",
            message: format!("the node's SetDrive response does not decode: {e}"),
        })?;
        self.gateway.on_response(token, &resp)?;
        self.flush();
        Ok(())
    }

    fn stats(&self) -> TransportStats {
        let c = self.link.counters();
        let g = self.gateway.stats();
        TransportStats {
            offered: g.tm_generated,
            sent: c.sent.load(Ordering::Relaxed),
            dropped: c.dropped.load(Ordering::Relaxed),
            received: c.received.load(Ordering::Relaxed),
            discarded: c.discarded.load(Ordering::Relaxed) + g.tc_unanswerable,
            commands_refused_unauthorised: 0,
        }
    }

    fn take_packets(&mut self, into: &mut Vec<RawPacket>) {
        self.gateway.take_traffic(into);
    }

    fn shutdown(&mut self, timeout: Duration) -> Result<TransportStats, BusError> {
        self.flush();
        if !self.link.shutdown(timeout) {
            return Err(BusError::Stopped {
                transport: "pus",
                message: format!("TM still queued after {timeout:?}"),
            });
        }
        Ok(self.stats())
    }
}
