//! The network side of the gateway: threads of its own that read TCs into a bounded inbox and
//! write TMs from a bounded outbox, so that [`crate::bus::Transport::publish`] and `poll`
//! never block the simulation.
//!
//! - UDP: one Space Packet per datagram. TM goes to the sender of the latest TC and to the
//!   endpoint's `tm=` address, if any.
//! - TCP: the gateway listens; one ground connection at a time (a new one replaces it). Both
//!   ways the stream is Space Packets back to back, each delimited by its primary header's
//!   packet data length (+7 bytes): no other framing, as Yamcs's and OpenC3's TCP links and
//!   tmtccmd's TCP client with its CCSDS packet ID list read it.

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream, UdpSocket};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{self, Receiver, SyncSender, TrySendError};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use super::endpoint::{Framing, PusEndpoint};
use super::MAX_TC_BYTES;

/// Received packets the inbox holds between two polls; beyond it a packet is discarded and
/// counted.
pub const INBOX_PACKETS: usize = 16_384;

/// What the link threads count.
#[derive(Debug, Default)]
pub struct LinkCounters {
    /// Packets received.
    pub received: AtomicU64,
    /// Packets received but discarded (inbox full).
    pub discarded: AtomicU64,
    /// TM packets written to the network.
    pub sent: AtomicU64,
    /// TM packets dropped (outbox full, nowhere to send, or a network error).
    pub dropped: AtomicU64,
}

/// Where TM goes now.
#[derive(Default)]
struct Ground {
    udp_peer: Option<SocketAddr>,
    tcp: Option<TcpStream>,
}

/// The running link.
pub struct Link {
    inbox: Receiver<Vec<u8>>,
    outbox: Option<SyncSender<Vec<u8>>>,
    counters: Arc<LinkCounters>,
    ground: Arc<Mutex<Ground>>,
    fixed_tm: bool,
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
    /// The address bound (the port the OS chose for port 0).
    pub local: SocketAddr,
}

impl std::fmt::Debug for Link {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Link").field("local", &self.local).finish_non_exhaustive()
    }
}

fn spawn(name: &str, f: impl FnOnce() + Send + 'static) -> std::io::Result<JoinHandle<()>> {
    std::thread::Builder::new().name(name.into()).spawn(f)
}

fn queue(inbox: &SyncSender<Vec<u8>>, counters: &LinkCounters, packet: Vec<u8>) {
    counters.received.fetch_add(1, Ordering::Relaxed);
    if let Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) = inbox.try_send(packet) {
        counters.discarded.fetch_add(1, Ordering::Relaxed);
    }
}

impl Link {
    /// Binds or listens on `endpoint` and starts the threads; the outbox holds `depth` TMs.
    pub fn open(endpoint: &PusEndpoint, depth: usize) -> std::io::Result<Link> {
        let (in_tx, inbox) = mpsc::sync_channel(INBOX_PACKETS);
        let (out_tx, out_rx) = mpsc::sync_channel::<Vec<u8>>(depth.max(1));
        let counters = Arc::new(LinkCounters::default());
        let ground = Arc::new(Mutex::new(Ground::default()));
        let stop = Arc::new(AtomicBool::new(false));
        let (local, threads) = match endpoint.framing {
            Framing::Udp => {
                let socket = UdpSocket::bind(endpoint.bind)?;
                socket.set_read_timeout(Some(Duration::from_millis(20)))?;
                let local = socket.local_addr()?;
                let reader = socket.try_clone()?;
                let (c, g, s) = (counters.clone(), ground.clone(), stop.clone());
                let r = spawn("pus-udp-rx", move || udp_reader(&reader, &in_tx, &c, &g, &s))?;
                let (c, g, tm_to) = (counters.clone(), ground.clone(), endpoint.tm_to);
                let w = spawn("pus-udp-tx", move || udp_writer(&socket, &out_rx, &c, &g, tm_to))?;
                (local, vec![r, w])
            }
            Framing::Tcp => {
                let listener = TcpListener::bind(endpoint.bind)?;
                listener.set_nonblocking(true)?;
                let local = listener.local_addr()?;
                let (c, g, s) = (counters.clone(), ground.clone(), stop.clone());
                let r = spawn("pus-tcp-rx", move || tcp_acceptor(&listener, &in_tx, &c, &g, &s))?;
                let (c, g) = (counters.clone(), ground.clone());
                let w = spawn("pus-tcp-tx", move || tcp_writer(&out_rx, &c, &g))?;
                (local, vec![r, w])
            }
        };
        let fixed_tm = endpoint.tm_to.is_some();
        Ok(Link { inbox, outbox: Some(out_tx), counters, ground, fixed_tm, stop, threads, local })
    }

    /// The counters.
    pub fn counters(&self) -> &LinkCounters {
        &self.counters
    }

    /// Whether TM has somewhere to go (a ground sent a TC or is connected, or `tm=` is set).
    pub fn has_ground(&self) -> bool {
        self.fixed_tm || self.ground.lock().is_ok_and(|g| g.udp_peer.is_some() || g.tcp.is_some())
    }

    /// Moves the packets received since the last call into `into`.
    pub fn receive(&self, into: &mut Vec<Vec<u8>>) {
        into.extend(self.inbox.try_iter());
    }

    /// Queues a TM (never blocks; a full outbox drops it and counts it).
    pub fn send(&self, packet: Vec<u8>) {
        let queued = self.outbox.as_ref().is_some_and(|o| o.try_send(packet).is_ok());
        if !queued {
            self.counters.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Sends what is queued (waiting at most `timeout`), then stops the threads. Returns
    /// whether everything finished in time.
    pub fn shutdown(&mut self, timeout: Duration) -> bool {
        self.outbox = None;
        let t0 = Instant::now();
        let writer_done = |threads: &[JoinHandle<()>]| threads.get(1).is_none_or(JoinHandle::is_finished);
        while !writer_done(&self.threads) && t0.elapsed() < timeout {
            std::thread::sleep(Duration::from_millis(2));
        }
        self.stop.store(true, Ordering::SeqCst);
        if let Ok(mut g) = self.ground.lock() {
            if let Some(s) = g.tcp.take() {
                let _ = s.shutdown(std::net::Shutdown::Both);
            }
        }
        let finished = writer_done(&self.threads);
        for t in self.threads.drain(..) {
            if t.is_finished() || t0.elapsed() < timeout + Duration::from_millis(200) {
                let _ = t.join();
            }
        }
        finished
    }
}

impl Drop for Link {
    fn drop(&mut self) {
        if !self.threads.is_empty() {
            self.shutdown(Duration::from_millis(200));
        }
    }
}

fn udp_reader(
    socket: &UdpSocket,
    inbox: &SyncSender<Vec<u8>>,
    counters: &LinkCounters,
    ground: &Mutex<Ground>,
    stop: &AtomicBool,
) {
    let mut buf = vec![0u8; 65_536];
    while !stop.load(Ordering::SeqCst) {
        match socket.recv_from(&mut buf) {
            Ok((n, from)) => {
                if let Ok(mut g) = ground.lock() {
                    g.udp_peer = Some(from);
                }
                queue(inbox, counters, buf[..n].to_vec());
            }
            Err(e) if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut) => {}
            // An ICMP error of an earlier send (the ground went away): go on.
            Err(_) => std::thread::sleep(Duration::from_millis(1)),
        }
    }
}

fn udp_writer(
    socket: &UdpSocket,
    outbox: &Receiver<Vec<u8>>,
    counters: &LinkCounters,
    ground: &Mutex<Ground>,
    tm_to: Option<SocketAddr>,
) {
    for packet in outbox {
        let peer = ground.lock().ok().and_then(|g| g.udp_peer);
        let mut to: Vec<SocketAddr> = peer.into_iter().chain(tm_to).collect();
        to.dedup();
        let sent =
            !to.is_empty() && to.iter().all(|a| socket.send_to(&packet, a).is_ok_and(|n| n == packet.len()));
        let counter = if sent { &counters.sent } else { &counters.dropped };
        counter.fetch_add(1, Ordering::Relaxed);
    }
}

fn tcp_acceptor(
    listener: &TcpListener,
    inbox: &SyncSender<Vec<u8>>,
    counters: &LinkCounters,
    ground: &Mutex<Ground>,
    stop: &AtomicBool,
) {
    while !stop.load(Ordering::SeqCst) {
        let Ok((stream, _)) = listener.accept() else {
            std::thread::sleep(Duration::from_millis(5));
            continue;
        };
        let _ = stream.set_nodelay(true);
        let _ = stream.set_nonblocking(false);
        let _ = stream.set_read_timeout(Some(Duration::from_millis(20)));
        let (Ok(reader), Ok(mut g)) = (stream.try_clone(), ground.lock()) else { continue };
        g.tcp = Some(stream);
        drop(g);
        tcp_read(reader, inbox, counters, stop);
        if let Ok(mut g) = ground.lock() {
            g.tcp = None;
        }
    }
}

/// Reads exactly `buf.len()` bytes, retrying on read timeouts until `stop`; false at the end
/// of the stream, on an error or when stopped.
fn read_full(stream: &mut TcpStream, buf: &mut [u8], stop: &AtomicBool) -> bool {
    let mut at = 0;
    while at < buf.len() {
        if stop.load(Ordering::SeqCst) {
            return false;
        }
        match stream.read(&mut buf[at..]) {
            Ok(0) => return false,
            Ok(n) => at += n,
            Err(e) if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut) => {}
            Err(_) => return false,
        }
    }
    true
}

/// Splits the stream into packets by their primary headers. A packet longer than
/// [`MAX_TC_BYTES`] is queued cut to that length plus one byte (the gateway refuses it for its
/// length) and the rest is skipped, so the stream stays in step. Bytes that cannot start a TC
/// (the first byte of a version-1 TC with a secondary header is `0b0001_1xxx`: what a packet
/// whose length field was too short leaves behind) are skipped up to the next one that can,
/// each such run counted as one discarded packet.
fn tcp_read(mut stream: TcpStream, inbox: &SyncSender<Vec<u8>>, counters: &LinkCounters, stop: &AtomicBool) {
    let mut header = [0u8; 6];
    loop {
        let mut skipped = false;
        loop {
            if !read_full(&mut stream, &mut header[..1], stop) {
                return;
            }
            if header[0] & 0xf8 == 0x18 {
                break;
            }
            skipped = true;
        }
        if skipped {
            counters.discarded.fetch_add(1, Ordering::Relaxed);
        }
        if !read_full(&mut stream, &mut header[1..], stop) {
            return;
        }
        let len = usize::from(u16::from_be_bytes([header[4], header[5]])) + 7;
        let kept = len.min(MAX_TC_BYTES + 1);
        let mut packet = vec![0u8; kept];
        packet[..6].copy_from_slice(&header);
        if !read_full(&mut stream, &mut packet[6..], stop) {
            return;
        }
        let mut skip = vec![0u8; len - kept];
        if !read_full(&mut stream, &mut skip, stop) {
            return;
        }
        queue(inbox, counters, packet);
    }
}

fn tcp_writer(outbox: &Receiver<Vec<u8>>, counters: &LinkCounters, ground: &Mutex<Ground>) {
    for packet in outbox {
        let stream = ground.lock().ok().and_then(|g| g.tcp.as_ref().and_then(|s| s.try_clone().ok()));
        let sent = stream.is_some_and(|mut s| s.write_all(&packet).is_ok());
        let counter = if sent { &counters.sent } else { &counters.dropped };
        counter.fetch_add(1, Ordering::Relaxed);
    }
}
