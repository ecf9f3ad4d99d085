//! A TCP proxy on loopback between a process and a server it talks to,
//! whose link a test can cut (nothing passes either way while the
//! connections stay open, as in a network partition), at once or at the
//! moment the client sends given bytes (a query's text, say), slow down,
//! and restore (what was held is delivered, in order, as TCP would once
//! the partition heals).

use std::net::SocketAddr;
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Duration;

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::tcp::{OwnedReadHalf, OwnedWriteHalf};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::watch;
use tokio::task::JoinSet;

/// What passes the link now.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
struct Link {
    /// Nothing passes.
    cut: bool,
    /// Added to every chunk's way.
    delay: Duration,
}

/// What the client-to-server side watches for: bytes that cut the link
/// before they pass.
type Trigger = Arc<Mutex<Option<Vec<u8>>>>;

/// A running proxy; dropping it closes every connection through it.
pub struct FaultProxy {
    /// Where clients connect instead of the server.
    pub addr: SocketAddr,
    link: Arc<watch::Sender<Link>>,
    trigger: Trigger,
    accepting: tokio::task::JoinHandle<()>,
}

impl FaultProxy {
    /// A proxy to `upstream` on a free loopback port, its link open.
    pub async fn start(upstream: SocketAddr) -> Self {
        let listener = TcpListener::bind("127.0.0.1:0")
            .await
            .expect("binds a loopback port");
        let addr = listener.local_addr().expect("a bound address");
        let link = Arc::new(watch::Sender::new(Link::default()));
        let trigger: Trigger = Arc::default();
        let (cutter, armed) = (link.clone(), trigger.clone());
        let accepting = tokio::spawn(async move {
            // Held here, so that stopping the accept loop ends every pump.
            let mut pumps = JoinSet::new();
            while let Ok((client, _)) = listener.accept().await {
                let Ok(server) = TcpStream::connect(upstream).await else {
                    continue;
                };
                let (client_read, client_write) = client.into_split();
                let (server_read, server_write) = server.into_split();
                let upward = Some((cutter.clone(), armed.clone()));
                pumps.spawn(pump(client_read, server_write, cutter.subscribe(), upward));
                pumps.spawn(pump(server_read, client_write, cutter.subscribe(), None));
            }
        });
        Self {
            addr,
            link,
            trigger,
            accepting,
        }
    }

    /// Cuts the link the moment the client sends a chunk holding
    /// `pattern` (that chunk is held with the rest); once.
    pub fn cut_when_sent(&self, pattern: &[u8]) {
        *self.trigger.lock().unwrap_or_else(PoisonError::into_inner) = Some(pattern.to_vec());
    }

    /// Forgets a [`FaultProxy::cut_when_sent`] that has not fired.
    pub fn disarm(&self) {
        *self.trigger.lock().unwrap_or_else(PoisonError::into_inner) = None;
    }

    /// Whether the link is cut now.
    pub fn is_cut(&self) -> bool {
        self.link.borrow().cut
    }

    /// Stops everything from passing, both ways, on every connection
    /// (new ones are accepted and held the same way).
    pub fn cut(&self) {
        self.link.send_modify(|l| l.cut = true);
    }

    /// Lets everything pass again, what was held first.
    pub fn restore(&self) {
        self.link.send_modify(|l| l.cut = false);
    }

    /// Delays every chunk by `delay` from now on (zero: none).
    pub fn delay(&self, delay: Duration) {
        self.link.send_modify(|l| l.delay = delay);
    }
}

impl Drop for FaultProxy {
    fn drop(&mut self) {
        self.accepting.abort();
    }
}

/// Copies `from` to `to`, each chunk held while the link is cut; on the
/// client's side (`upward`), a chunk holding the armed pattern cuts it.
async fn pump(
    mut from: OwnedReadHalf,
    mut to: OwnedWriteHalf,
    mut link: watch::Receiver<Link>,
    upward: Option<(Arc<watch::Sender<Link>>, Trigger)>,
) {
    let mut chunk = vec![0u8; 64 << 10];
    loop {
        let n = match from.read(&mut chunk).await {
            Ok(0) | Err(_) => break,
            Ok(n) => n,
        };
        if let Some((cutter, trigger)) = &upward {
            let mut armed = trigger.lock().unwrap_or_else(PoisonError::into_inner);
            if armed
                .as_ref()
                .is_some_and(|p| chunk[..n].windows(p.len()).any(|w| w == p.as_slice()))
            {
                *armed = None;
                cutter.send_modify(|l| l.cut = true);
            }
        }
        let delay = match link.wait_for(|l| !l.cut).await {
            Ok(open) => open.delay,
            Err(_) => break,
        };
        if !delay.is_zero() {
            tokio::time::sleep(delay).await;
        }
        if to.write_all(&chunk[..n]).await.is_err() {
            break;
        }
    }
    let _ = to.shutdown().await;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn a_cut_link_holds_the_bytes_and_a_restored_one_delivers_them_in_order() {
        let echo = TcpListener::bind("127.0.0.1:0").await.unwrap();
        let upstream = echo.local_addr().unwrap();
        tokio::spawn(async move {
            let (mut s, _) = echo.accept().await.unwrap();
            let mut buf = [0u8; 64];
            loop {
                let n = s.read(&mut buf).await.unwrap();
                if n == 0 {
                    return;
                }
                s.write_all(&buf[..n]).await.unwrap();
            }
        });
        let proxy = FaultProxy::start(upstream).await;
        let mut client = TcpStream::connect(proxy.addr).await.unwrap();
        let mut answer = [0u8; 5];
        client.write_all(b"hello").await.unwrap();
        client.read_exact(&mut answer).await.unwrap();
        assert_eq!(&answer, b"hello");

        proxy.cut();
        client.write_all(b"held1").await.unwrap();
        client.write_all(b"held2").await.unwrap();
        let mut held = [0u8; 10];
        let waited =
            tokio::time::timeout(Duration::from_millis(300), client.read_exact(&mut held)).await;
        assert!(waited.is_err(), "nothing passes a cut link");
        proxy.restore();
        tokio::time::timeout(Duration::from_secs(5), client.read_exact(&mut held))
            .await
            .expect("the held bytes arrive once restored")
            .unwrap();
        assert_eq!(&held, b"held1held2");

        proxy.cut_when_sent(b"held3");
        client.write_all(b"pass!").await.unwrap();
        client.read_exact(&mut answer).await.unwrap();
        assert_eq!(&answer, b"pass!");
        client.write_all(b"held3").await.unwrap();
        let mut held = [0u8; 5];
        let waited =
            tokio::time::timeout(Duration::from_millis(300), client.read_exact(&mut held)).await;
        assert!(
            waited.is_err() && proxy.is_cut(),
            "the pattern cut the link"
        );
        proxy.restore();
        client.read_exact(&mut held).await.unwrap();
        assert_eq!(&held, b"held3");

        proxy.delay(Duration::from_millis(200));
        let started = std::time::Instant::now();
        client.write_all(b"late!").await.unwrap();
        client.read_exact(&mut answer).await.unwrap();
        assert_eq!(&answer, b"late!");
        // Each way is delayed: there and back.
        assert!(started.elapsed() >= Duration::from_millis(400));
    }
}
