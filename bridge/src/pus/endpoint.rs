//! Where the gateway listens and sends: `udp:HOST:PORT` or `tcp:HOST:PORT`, then options
//! separated by commas: `tm=HOST:PORT` (UDP: also send TM there, e.g. a Yamcs UDP TM data
//! link; without it TM goes to wherever the latest TC came from) and `remote` (allow an
//! address other than the loopback: without it only 127.0.0.0/8 and ::1 are taken).

use std::net::SocketAddr;

/// UDP datagrams (one packet each) or a TCP stream of packets back to back.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Framing {
    /// One Space Packet per datagram.
    Udp,
    /// Space Packets back to back on a TCP stream, each delimited by its own packet length
    /// field (docs/pus.md, "Framing").
    Tcp,
}

/// A parsed `--pus` value.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PusEndpoint {
    /// UDP or TCP.
    pub framing: Framing,
    /// The address the gateway binds (UDP) or listens on (TCP).
    pub bind: SocketAddr,
    /// UDP: a fixed destination for TM besides the latest TC's sender.
    pub tm_to: Option<SocketAddr>,
    /// Whether a non-loopback address was asked for (`remote`).
    pub remote: bool,
}

impl std::str::FromStr for PusEndpoint {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        let mut parts = s.split(',');
        let head = parts.next().unwrap_or_default();
        let (framing, addr) = match head.split_once(':') {
            Some(("udp", a)) => (Framing::Udp, a),
            Some(("tcp", a)) => (Framing::Tcp, a),
            _ => {
                return Err(format!(
                    "{s:?}: expected udp:HOST:PORT or tcp:HOST:PORT (e.g. udp:127.0.0.1:10025)"
                ))
            }
        };
        let sock = |a: &str, what: &str| {
            a.parse::<SocketAddr>()
                .map_err(|e| format!("{s:?}: {what} {a:?} is not an IP address and port: {e}"))
        };
        let bind = sock(addr, "address")?;
        let (mut tm_to, mut remote) = (None, false);
        for opt in parts {
            match opt.split_once('=') {
                Some(("tm", a)) if framing == Framing::Udp => tm_to = Some(sock(a, "tm")?),
                None if opt == "remote" => remote = true,
                _ => return Err(format!("{s:?}: unknown option {opt:?} (tm=HOST:PORT with udp, remote)")),
            }
        }
        for a in std::iter::once(bind).chain(tm_to) {
            if !remote && !a.ip().is_loopback() {
                return Err(format!(
                    "{s:?}: {} is not a loopback address: add `,remote` to serve another network on purpose",
                    a.ip()
                ));
            }
        }
        Ok(PusEndpoint { framing, bind, tm_to, remote })
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn endpoints_are_the_loopback_unless_remote_is_asked_for() {
        let e: PusEndpoint = "udp:127.0.0.1:10025".parse().unwrap();
        assert_eq!((e.framing, e.bind.port(), e.tm_to, e.remote), (Framing::Udp, 10025, None, false));
        let e: PusEndpoint = "udp:127.0.0.1:10025,tm=127.0.0.1:10015".parse().unwrap();
        assert_eq!(e.tm_to.map(|a| a.port()), Some(10015));
        let e: PusEndpoint = "tcp:[::1]:10025".parse().unwrap();
        assert_eq!(e.framing, Framing::Tcp);
        // The unspecified address stands for any other one here: refused without `remote`.
        let e = "udp:0.0.0.0:10025".parse::<PusEndpoint>().unwrap_err();
        assert!(e.contains("not a loopback address") && e.contains(",remote"), "{e}");
        assert!("udp:0.0.0.0:10025,remote".parse::<PusEndpoint>().unwrap().remote);
        for bad in [
            "10025",
            "udp:localhost:1",
            "sctp:127.0.0.1:1",
            "udp:127.0.0.1:1,x",
            "tcp:127.0.0.1:1,tm=127.0.0.1:2",
        ] {
            assert!(bad.parse::<PusEndpoint>().is_err(), "{bad}");
        }
    }
}
