//! A loopback fault proxy (after Toxiproxy): a TCP proxy between one worker and the server,
//! whose link the caller breaks and heals at will. Modes ([`Mode`]):
//!
//! * `Pass`: bytes are forwarded both ways as they come;
//! * `Cut`: every open connection is closed at once, and each new one is reset as soon as it
//!   is accepted (the worker sees a refused or reset connection);
//! * `Delay(d)`: each chunk from the server is held `d` before it is forwarded (a latency, not
//!   a throughput limit: chunks in flight are delayed side by side, not one after the other);
//!   requests go through at once;
//! * `Drop`: a half-open link: connections are accepted and what the worker sends is read and
//!   discarded, but nothing ever comes back (open connections go silent the same way).
//!
//! Leaving `Drop` or entering `Cut` closes the open connections (a connection whose bytes were
//! discarded is broken for HTTP). Everything is bounded: at most [`MAX_CONNECTIONS`] at once
//! (more are reset), chunks of [`CHUNK`] bytes, [`QUEUE`] chunks held per connection; every
//! thread wakes at least every [`TICK`] to see a mode change or the shutdown, and
//! [`Proxy::shutdown`] (or dropping the proxy) joins them all.

use std::io::{ErrorKind, Read, Write};
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, sync_channel};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Connections open at once through one proxy; more are reset.
pub const MAX_CONNECTIONS: usize = 64;
/// Largest chunk read and forwarded at once.
pub const CHUNK: usize = 16 * 1024;
/// Chunks from the server held (delayed) per connection; the reader waits when it is full.
pub const QUEUE: usize = 64;
/// How often every thread of the proxy looks at the mode and the shutdown flag.
pub const TICK: Duration = Duration::from_millis(20);
/// How long connecting to the server may take.
const CONNECT_TIMEOUT: Duration = Duration::from_secs(1);
/// Request lines remembered ([`Proxy::requests_after`]).
pub const REQUEST_LOG: usize = 256;
/// How long a connection reset on a cut link is read first (for its request line).
const CUT_READ: Duration = Duration::from_millis(200);

/// What the proxy does to the link.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    Pass,
    Cut,
    Delay(Duration),
    Drop,
}

/// What went through a proxy since it started.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ProxyStats {
    /// Connections accepted and forwarded to the server.
    pub forwarded: u64,
    /// Connections reset at once (cut link, or too many open).
    pub refused: u64,
    /// Connections accepted while half-open (never answered).
    pub black_holed: u64,
    /// Connections the client closed itself (gave up waiting) while the link was half-open:
    /// each is a request that timed out on the worker's side.
    pub abandoned: u64,
    pub bytes_to_server: u64,
    pub bytes_to_client: u64,
}

#[derive(Default)]
struct Counters {
    forwarded: AtomicU64,
    refused: AtomicU64,
    black_holed: AtomicU64,
    abandoned: AtomicU64,
    bytes_to_server: AtomicU64,
    bytes_to_client: AtomicU64,
}

struct Shared {
    upstream: SocketAddr,
    mode: Mutex<Mode>,
    shutdown: AtomicBool,
    conns: Mutex<Vec<Arc<Conn>>>,
    counters: Counters,
    /// The request lines the workers sent (forwarded or not): how many in all, the last
    /// [`REQUEST_LOG`].
    requests: Mutex<(u64, std::collections::VecDeque<String>)>,
    /// Threads of this proxy alive (the acceptor included).
    threads: AtomicUsize,
}

impl Shared {
    /// Remembers the request line at the start of `chunk`, if it starts one.
    fn note_request(&self, chunk: &[u8]) {
        const METHODS: [&[u8]; 4] = [b"GET ", b"POST ", b"PUT ", b"DELETE "];
        if !METHODS.iter().any(|m| chunk.starts_with(m)) {
            return;
        }
        let end = chunk
            .iter()
            .position(|&b| b == b'\r' || b == b'\n')
            .unwrap_or(chunk.len())
            .min(200);
        let line = String::from_utf8_lossy(&chunk[..end]).into_owned();
        let mut r = self.requests.lock().unwrap_or_else(|p| p.into_inner());
        r.0 += 1;
        if r.1.len() == REQUEST_LOG {
            r.1.pop_front();
        }
        r.1.push_back(line);
    }

    fn mode(&self) -> Mode {
        *self.mode.lock().unwrap_or_else(|p| p.into_inner())
    }

    fn spawn(
        self: &Arc<Self>,
        f: impl FnOnce() + Send + 'static,
    ) -> std::io::Result<JoinHandle<()>> {
        self.threads.fetch_add(1, Ordering::SeqCst);
        let me = Arc::clone(self);
        let spawned = std::thread::Builder::new()
            .name("fault-proxy".to_string())
            .spawn(move || {
                struct Alive(Arc<Shared>);
                impl Drop for Alive {
                    fn drop(&mut self) {
                        self.0.threads.fetch_sub(1, Ordering::SeqCst);
                    }
                }
                let _alive = Alive(me);
                f();
            });
        if spawned.is_err() {
            self.threads.fetch_sub(1, Ordering::SeqCst);
        }
        spawned
    }
}

/// One proxied connection: the worker's side and, unless black-holed, the server's.
struct Conn {
    client: TcpStream,
    server: Option<TcpStream>,
    closed: AtomicBool,
}

impl Conn {
    fn is_closed(&self) -> bool {
        self.closed.load(Ordering::SeqCst)
    }

    /// Closes both sides (the threads holding clones of the sockets notice within a tick).
    fn close(&self) {
        if !self.closed.swap(true, Ordering::SeqCst) {
            reset_on_close(&self.client);
            let _ = self.client.shutdown(Shutdown::Both);
            if let Some(s) = &self.server {
                let _ = s.shutdown(Shutdown::Both);
            }
        }
    }
}

/// Makes the last close of `stream` send a reset instead of a clean end (SO_LINGER 0).
fn reset_on_close(stream: &TcpStream) {
    use std::os::fd::AsRawFd;
    let linger = libc::linger {
        l_onoff: 1,
        l_linger: 0,
    };
    // SAFETY: a valid socket descriptor and a properly sized, initialized option value.
    unsafe {
        libc::setsockopt(
            stream.as_raw_fd(),
            libc::SOL_SOCKET,
            libc::SO_LINGER,
            (&linger as *const libc::linger).cast(),
            std::mem::size_of::<libc::linger>() as libc::socklen_t,
        );
    }
}

/// A fault proxy listening on a loopback port, forwarding to one server address.
pub struct Proxy {
    addr: SocketAddr,
    shared: Arc<Shared>,
    acceptor: Option<JoinHandle<()>>,
}

impl Proxy {
    /// A proxy on a free loopback port forwarding to `upstream`, in `Pass` mode.
    pub fn start(upstream: SocketAddr) -> std::io::Result<Proxy> {
        let listener = TcpListener::bind("127.0.0.1:0")?;
        listener.set_nonblocking(true)?;
        let addr = listener.local_addr()?;
        let shared = Arc::new(Shared {
            upstream,
            mode: Mutex::new(Mode::Pass),
            shutdown: AtomicBool::new(false),
            conns: Mutex::new(Vec::new()),
            counters: Counters::default(),
            requests: Mutex::new((0, std::collections::VecDeque::new())),
            threads: AtomicUsize::new(0),
        });
        let me = Arc::clone(&shared);
        let acceptor = shared.spawn(move || accept_loop(&me, listener))?;
        Ok(Proxy {
            addr,
            shared,
            acceptor: Some(acceptor),
        })
    }

    /// The address workers connect to.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// `http://` and the address.
    pub fn url(&self) -> String {
        format!("http://{}", self.addr())
    }

    /// Switches the link's mode; entering `Cut`, or leaving `Drop`, closes the open
    /// connections.
    pub fn set_mode(&self, mode: Mode) {
        let before = {
            let mut m = self.shared.mode.lock().unwrap_or_else(|p| p.into_inner());
            std::mem::replace(&mut *m, mode)
        };
        if mode == Mode::Cut || (before == Mode::Drop && mode != Mode::Drop) {
            for c in self
                .shared
                .conns
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .iter()
            {
                c.close();
            }
        }
    }

    /// Request lines seen so far (`POST /v1/batches/lease HTTP/1.1`, ...).
    pub fn request_count(&self) -> u64 {
        self.shared
            .requests
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .0
    }

    /// The request lines seen after the first `n` (those still remembered), oldest first:
    /// what a worker tried to send, whether or not the link let it through.
    pub fn requests_after(&self, n: u64) -> Vec<String> {
        let r = self
            .shared
            .requests
            .lock()
            .unwrap_or_else(|p| p.into_inner());
        let first = r.0 - r.1.len() as u64;
        r.1.iter()
            .skip(n.saturating_sub(first) as usize)
            .cloned()
            .collect()
    }

    pub fn stats(&self) -> ProxyStats {
        let c = &self.shared.counters;
        let get = |a: &AtomicU64| a.load(Ordering::SeqCst);
        ProxyStats {
            forwarded: get(&c.forwarded),
            refused: get(&c.refused),
            black_holed: get(&c.black_holed),
            abandoned: get(&c.abandoned),
            bytes_to_server: get(&c.bytes_to_server),
            bytes_to_client: get(&c.bytes_to_client),
        }
    }

    /// Closes every connection, stops listening and joins every thread.
    pub fn shutdown(mut self) {
        self.stop();
    }

    fn stop(&mut self) {
        self.shared.shutdown.store(true, Ordering::SeqCst);
        if let Some(h) = self.acceptor.take() {
            let _ = h.join();
        }
    }
}

impl Drop for Proxy {
    fn drop(&mut self) {
        self.stop();
    }
}

fn accept_loop(shared: &Arc<Shared>, listener: TcpListener) {
    let mut handles: Vec<JoinHandle<()>> = Vec::new();
    while !shared.shutdown.load(Ordering::SeqCst) {
        match listener.accept() {
            Ok((stream, _)) => admit(shared, stream, &mut handles),
            Err(e) if e.kind() == ErrorKind::WouldBlock => std::thread::sleep(TICK / 4),
            Err(_) => std::thread::sleep(TICK),
        }
        // Reap what ended: finished threads and closed connections.
        let (done, running): (Vec<_>, Vec<_>) = handles.drain(..).partition(|h| h.is_finished());
        handles = running;
        for h in done {
            let _ = h.join();
        }
        shared
            .conns
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .retain(|c| !c.is_closed());
    }
    drop(listener);
    for c in shared
        .conns
        .lock()
        .unwrap_or_else(|p| p.into_inner())
        .drain(..)
    {
        c.close();
    }
    for h in handles {
        let _ = h.join();
    }
}

/// Takes a new connection according to the mode.
fn admit(shared: &Arc<Shared>, client: TcpStream, handles: &mut Vec<JoinHandle<()>>) {
    let counters = &shared.counters;
    let open = shared.conns.lock().unwrap_or_else(|p| p.into_inner()).len();
    let mode = shared.mode();
    if open >= MAX_CONNECTIONS || client.set_nonblocking(false).is_err() {
        counters.refused.fetch_add(1, Ordering::SeqCst);
        reset_on_close(&client);
        return;
    }
    let _ = client.set_nodelay(true);
    let _ = client.set_read_timeout(Some(TICK));
    if mode == Mode::Cut {
        // Read the request line (so that the caller sees what was tried), then reset.
        counters.refused.fetch_add(1, Ordering::SeqCst);
        reset_on_close(&client);
        let me = Arc::clone(shared);
        if let Ok(h) = shared.spawn(move || read_then_reset(&me, client)) {
            handles.push(h);
        }
        return;
    }
    if mode == Mode::Drop {
        counters.black_holed.fetch_add(1, Ordering::SeqCst);
        let Ok(reader) = client.try_clone() else {
            return;
        };
        let conn = Arc::new(Conn {
            client,
            server: None,
            closed: AtomicBool::new(false),
        });
        register(shared, &conn);
        let me = Arc::clone(shared);
        if let Ok(h) = shared.spawn(move || black_hole(&me, &conn, reader)) {
            handles.push(h);
        }
        return;
    }
    let Ok(server) = TcpStream::connect_timeout(&shared.upstream, CONNECT_TIMEOUT) else {
        counters.refused.fetch_add(1, Ordering::SeqCst);
        reset_on_close(&client);
        return;
    };
    let _ = server.set_nodelay(true);
    let _ = server.set_read_timeout(Some(TICK));
    let (Ok(c_read), Ok(c_write), Ok(s_read), Ok(s_write)) = (
        client.try_clone(),
        client.try_clone(),
        server.try_clone(),
        server.try_clone(),
    ) else {
        reset_on_close(&client);
        return;
    };
    counters.forwarded.fetch_add(1, Ordering::SeqCst);
    let conn = Arc::new(Conn {
        client,
        server: Some(server),
        closed: AtomicBool::new(false),
    });
    register(shared, &conn);
    let (tx, rx) = sync_channel(QUEUE);
    let spawned = [
        {
            let (me, conn) = (Arc::clone(shared), Arc::clone(&conn));
            shared.spawn(move || to_server(&me, &conn, c_read, s_write))
        },
        {
            let (me, conn) = (Arc::clone(shared), Arc::clone(&conn));
            shared.spawn(move || from_server(&me, &conn, s_read, tx))
        },
        {
            let (me, conn) = (Arc::clone(shared), Arc::clone(&conn));
            shared.spawn(move || to_client(&me, &conn, rx, c_write))
        },
    ];
    for h in spawned {
        match h {
            Ok(h) => handles.push(h),
            Err(_) => conn.close(),
        }
    }
}

fn register(shared: &Shared, conn: &Arc<Conn>) {
    shared
        .conns
        .lock()
        .unwrap_or_else(|p| p.into_inner())
        .push(Arc::clone(conn));
}

/// Whether a connection's threads should end.
fn over(shared: &Shared, conn: &Conn) -> bool {
    conn.is_closed() || shared.shutdown.load(Ordering::SeqCst)
}

/// Reads one chunk: `Some(n)` (0 at the end of the stream), `None` on a tick without data.
fn read_chunk(stream: &mut TcpStream, buf: &mut [u8]) -> Option<std::io::Result<usize>> {
    match stream.read(buf) {
        Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => None,
        Err(e) if e.kind() == ErrorKind::Interrupted => None,
        other => Some(other),
    }
}

/// A connection on a cut link: its first chunk noted, then reset (the socket is dropped).
fn read_then_reset(shared: &Shared, mut client: TcpStream) {
    let mut buf = vec![0u8; CHUNK];
    let end = Instant::now() + CUT_READ;
    while Instant::now() < end && !shared.shutdown.load(Ordering::SeqCst) {
        match read_chunk(&mut client, &mut buf) {
            None => {}
            Some(Ok(n @ 1..)) => {
                shared.note_request(&buf[..n]);
                break;
            }
            Some(_) => break,
        }
    }
}

/// A half-open connection: reads and discards until the client gives up or the mode changes.
fn black_hole(shared: &Shared, conn: &Conn, mut client: TcpStream) {
    let mut buf = vec![0u8; CHUNK];
    while !over(shared, conn) {
        match read_chunk(&mut client, &mut buf) {
            None => {}
            Some(Ok(n @ 1..)) => shared.note_request(&buf[..n]),
            Some(Ok(0)) | Some(Err(_)) => {
                if !over(shared, conn) && shared.mode() == Mode::Drop {
                    shared.counters.abandoned.fetch_add(1, Ordering::SeqCst);
                }
                break;
            }
        }
    }
    conn.close();
}

/// The worker's bytes to the server, at once (discarded while half-open).
fn to_server(shared: &Shared, conn: &Conn, mut client: TcpStream, mut server: TcpStream) {
    let mut buf = vec![0u8; CHUNK];
    while !over(shared, conn) {
        let n = match read_chunk(&mut client, &mut buf) {
            None => continue,
            Some(Ok(0)) | Some(Err(_)) => {
                if !over(shared, conn) && shared.mode() == Mode::Drop {
                    shared.counters.abandoned.fetch_add(1, Ordering::SeqCst);
                }
                break;
            }
            Some(Ok(n)) => n,
        };
        shared.note_request(&buf[..n]);
        match shared.mode() {
            Mode::Cut => break,
            Mode::Drop => continue,
            Mode::Pass | Mode::Delay(_) => {
                // Counted before it is written, so that it is counted when an answer comes.
                shared
                    .counters
                    .bytes_to_server
                    .fetch_add(n as u64, Ordering::SeqCst);
                if server.write_all(&buf[..n]).is_err() {
                    break;
                }
            }
        }
    }
    conn.close();
}

/// A chunk from the server and when it may go on to the worker.
type Held = (Instant, Vec<u8>);

/// Reads the server's bytes and queues each chunk with its release instant.
fn from_server(shared: &Shared, conn: &Conn, mut server: TcpStream, queue: SyncSender<Held>) {
    let mut buf = vec![0u8; CHUNK];
    while !over(shared, conn) {
        let n = match read_chunk(&mut server, &mut buf) {
            None => continue,
            Some(Ok(0)) | Some(Err(_)) => break,
            Some(Ok(n)) => n,
        };
        let due = match shared.mode() {
            Mode::Cut => break,
            Mode::Drop => continue,
            Mode::Pass => Instant::now(),
            Mode::Delay(d) => Instant::now() + d,
        };
        // Blocks while QUEUE chunks are held; the writer ends (and this send fails) when the
        // connection closes.
        if queue.send((due, buf[..n].to_vec())).is_err() {
            break;
        }
    }
    // The queue is dropped here: the writer forwards what is held, then closes.
}

/// Forwards the held chunks to the worker, each at its instant.
fn to_client(shared: &Shared, conn: &Conn, queue: Receiver<Held>, mut client: TcpStream) {
    loop {
        if over(shared, conn) {
            break;
        }
        let (due, chunk) = match queue.recv_timeout(TICK) {
            Ok(held) => held,
            Err(RecvTimeoutError::Timeout) => continue,
            Err(RecvTimeoutError::Disconnected) => break,
        };
        while Instant::now() < due && !over(shared, conn) {
            std::thread::sleep((due - Instant::now()).min(TICK));
        }
        if over(shared, conn) || shared.mode() == Mode::Drop {
            continue;
        }
        shared
            .counters
            .bytes_to_client
            .fetch_add(chunk.len() as u64, Ordering::SeqCst);
        if client.write_all(&chunk).is_err() {
            break;
        }
    }
    conn.close();
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A server answering each chunk it reads with the same bytes.
    fn echo_server() -> SocketAddr {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let addr = listener.local_addr().unwrap();
        std::thread::spawn(move || {
            for stream in listener.incoming() {
                let Ok(mut s) = stream else { continue };
                std::thread::spawn(move || {
                    let mut buf = [0u8; 1024];
                    while let Ok(n @ 1..) = s.read(&mut buf) {
                        if s.write_all(&buf[..n]).is_err() {
                            break;
                        }
                    }
                });
            }
        });
        addr
    }

    fn connect(proxy: &Proxy) -> TcpStream {
        let s = TcpStream::connect(proxy.addr()).unwrap();
        s.set_read_timeout(Some(Duration::from_secs(2))).unwrap();
        s
    }

    /// Sends `msg` and reads the answer: `Ok(bytes)`, or the error (or end of stream).
    fn round_trip(s: &mut TcpStream, msg: &[u8]) -> std::io::Result<Vec<u8>> {
        s.write_all(msg)?;
        let mut got = Vec::new();
        let mut buf = [0u8; 64];
        while got.len() < msg.len() {
            match s.read(&mut buf)? {
                0 => return Err(ErrorKind::UnexpectedEof.into()),
                n => got.extend_from_slice(&buf[..n]),
            }
        }
        Ok(got)
    }

    #[test]
    fn passes_bytes_both_ways() {
        let proxy = Proxy::start(echo_server()).unwrap();
        let mut s = connect(&proxy);
        assert_eq!(round_trip(&mut s, b"ping").unwrap(), b"ping");
        assert_eq!(round_trip(&mut s, b"again").unwrap(), b"again");
        let st = proxy.stats();
        assert_eq!(
            (st.forwarded, st.bytes_to_server, st.bytes_to_client),
            (1, 9, 9)
        );
    }

    #[test]
    fn delays_each_answer_without_adding_up() {
        let proxy = Proxy::start(echo_server()).unwrap();
        let mut s = connect(&proxy);
        let d = Duration::from_millis(200);
        proxy.set_mode(Mode::Delay(d));
        let t = Instant::now();
        assert_eq!(round_trip(&mut s, b"slow").unwrap(), b"slow");
        let took = t.elapsed();
        assert!(took >= d && took < d * 3, "{took:?}");
        // Two chunks sent 50 ms apart arrive about d after each: held side by side.
        let t = Instant::now();
        s.write_all(b"a").unwrap();
        std::thread::sleep(Duration::from_millis(50));
        s.write_all(b"b").unwrap();
        let mut got = Vec::new();
        let mut buf = [0u8; 8];
        while got.len() < 2 {
            let n = s.read(&mut buf).unwrap();
            got.extend_from_slice(&buf[..n]);
        }
        assert_eq!(got, b"ab");
        let took = t.elapsed();
        assert!(took >= d && took < d * 2, "{took:?}");
        proxy.set_mode(Mode::Pass);
        let t = Instant::now();
        assert_eq!(round_trip(&mut s, b"fast").unwrap(), b"fast");
        assert!(t.elapsed() < d, "{:?}", t.elapsed());
    }

    #[test]
    fn a_cut_closes_open_connections_and_resets_new_ones_until_healed() {
        let proxy = Proxy::start(echo_server()).unwrap();
        let mut open = connect(&proxy);
        assert_eq!(round_trip(&mut open, b"x").unwrap(), b"x");
        proxy.set_mode(Mode::Cut);
        assert!(round_trip(&mut open, b"y").is_err());
        let t = Instant::now();
        let mut fresh = connect(&proxy);
        let seen = proxy.request_count();
        assert!(round_trip(&mut fresh, b"GET /z HTTP/1.1\r\n\r\n").is_err());
        assert!(t.elapsed() < Duration::from_secs(1), "{:?}", t.elapsed());
        assert!(proxy.stats().refused >= 1);
        // What was tried on the cut link is noted.
        let t = Instant::now();
        while proxy.request_count() == seen && t.elapsed() < Duration::from_secs(1) {
            std::thread::sleep(TICK);
        }
        assert_eq!(proxy.requests_after(seen), ["GET /z HTTP/1.1"]);
        proxy.set_mode(Mode::Pass);
        let mut healed = connect(&proxy);
        assert_eq!(round_trip(&mut healed, b"back").unwrap(), b"back");
    }

    #[test]
    fn half_open_accepts_but_never_answers() {
        let proxy = Proxy::start(echo_server()).unwrap();
        let mut open = connect(&proxy);
        assert_eq!(round_trip(&mut open, b"x").unwrap(), b"x");
        proxy.set_mode(Mode::Drop);
        // The open connection goes silent, and so does a new one (accepted, never answered).
        open.set_read_timeout(Some(Duration::from_millis(300)))
            .unwrap();
        let e = round_trip(&mut open, b"y").unwrap_err();
        assert!(
            matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut),
            "{e}"
        );
        let mut silent = connect(&proxy);
        silent
            .set_read_timeout(Some(Duration::from_millis(300)))
            .unwrap();
        let e = round_trip(&mut silent, b"hello?").unwrap_err();
        assert!(
            matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut),
            "{e}"
        );
        // The client gives up: counted as abandoned.
        drop(silent);
        let t = Instant::now();
        while proxy.stats().abandoned == 0 && t.elapsed() < Duration::from_secs(2) {
            std::thread::sleep(TICK);
        }
        assert_eq!(proxy.stats().black_holed, 1);
        assert_eq!(proxy.stats().abandoned, 1);
        // Healing closes the silent connections; new ones pass again.
        proxy.set_mode(Mode::Pass);
        let mut healed = connect(&proxy);
        assert_eq!(round_trip(&mut healed, b"back").unwrap(), b"back");
    }

    #[test]
    fn shutdown_joins_every_thread() {
        let proxy = Proxy::start(echo_server()).unwrap();
        let addr = proxy.addr();
        let mut conns: Vec<TcpStream> = (0..5).map(|_| connect(&proxy)).collect();
        for c in &mut conns {
            assert_eq!(round_trip(c, b"x").unwrap(), b"x");
        }
        proxy.set_mode(Mode::Delay(Duration::from_secs(30)));
        conns[0].write_all(b"held").unwrap();
        std::thread::sleep(Duration::from_millis(100));
        let shared = Arc::clone(&proxy.shared);
        assert!(shared.threads.load(Ordering::SeqCst) >= 16);
        let t = Instant::now();
        proxy.shutdown();
        assert!(t.elapsed() < Duration::from_secs(1), "{:?}", t.elapsed());
        assert_eq!(shared.threads.load(Ordering::SeqCst), 0);
        assert!(shared.conns.lock().unwrap().is_empty());
        // No one listens any more.
        assert!(TcpStream::connect_timeout(&addr, Duration::from_millis(200)).is_err());
        // The clients see their connections closed.
        let mut buf = [0u8; 4];
        assert!(matches!(conns[1].read(&mut buf), Ok(0) | Err(_)));
    }

    #[test]
    fn too_many_connections_are_reset() {
        let proxy = Proxy::start(echo_server()).unwrap();
        let mut conns: Vec<TcpStream> = (0..MAX_CONNECTIONS).map(|_| connect(&proxy)).collect();
        for c in &mut conns {
            assert_eq!(round_trip(c, b"x").unwrap(), b"x");
        }
        let mut extra = connect(&proxy);
        assert!(round_trip(&mut extra, b"y").is_err());
        assert_eq!(proxy.stats().refused, 1);
    }
}
