//! Optional TLS (rustls with the ring provider) on the REST and gRPC
//! listeners. Handshakes run off the accept loop, bounded in number and
//! time, so a slow or hostile client cannot hold up other connections.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use thiserror::Error;
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{Semaphore, mpsc};
use tokio_rustls::TlsAcceptor;
use tokio_rustls::rustls::ServerConfig;
use tokio_rustls::rustls::pki_types::pem::PemObject;
use tokio_rustls::rustls::pki_types::{CertificateDer, PrivateKeyDer};
use tokio_rustls::server::TlsStream;

/// The certificate chain and private key (PEM files) both listeners serve.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TlsFiles {
    /// PEM certificate chain, leaf first.
    pub cert: PathBuf,
    /// PEM private key (PKCS#8, PKCS#1 or SEC1) of the leaf.
    pub key: PathBuf,
}

/// Why the TLS settings cannot be used.
#[derive(Debug, Error)]
pub enum TlsError {
    /// The certificate file is unreadable or holds no certificate.
    #[error("TLS certificate {path}: {detail}")]
    Certificate {
        /// The file named in the settings.
        path: PathBuf,
        /// What was wrong.
        detail: String,
    },
    /// The key file is unreadable or holds no private key.
    #[error("TLS key {path}: {detail}")]
    Key {
        /// The file named in the settings.
        path: PathBuf,
        /// What was wrong.
        detail: String,
    },
    /// rustls refused the pair (e.g. the key does not match the certificate).
    #[error("TLS certificate and key: {0}")]
    Config(#[from] tokio_rustls::rustls::Error),
}

/// ALPN for the REST listener: HTTP/2 and HTTP/1.1.
pub const REST_ALPN: &[&[u8]] = &[b"h2", b"http/1.1"];
/// ALPN for the gRPC listener: HTTP/2 only.
pub const GRPC_ALPN: &[&[u8]] = &[b"h2"];

/// Longest a client may take over its handshake.
const HANDSHAKE_TIMEOUT: Duration = Duration::from_secs(10);
/// Most handshakes in progress at once per listener.
const MAX_HANDSHAKES: usize = 256;

fn certificates(path: &Path) -> Result<Vec<CertificateDer<'static>>, TlsError> {
    let bad = |detail: String| TlsError::Certificate {
        path: path.to_path_buf(),
        detail,
    };
    let chain = CertificateDer::pem_file_iter(path)
        .map_err(|e| bad(e.to_string()))?
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| bad(e.to_string()))?;
    if chain.is_empty() {
        return Err(bad("no PEM certificate in the file".into()));
    }
    Ok(chain)
}

fn private_key(path: &Path) -> Result<PrivateKeyDer<'static>, TlsError> {
    PrivateKeyDer::from_pem_file(path).map_err(|e| TlsError::Key {
        path: path.to_path_buf(),
        detail: e.to_string(),
    })
}

/// Reads the PEM files and builds a server configuration offering `alpn`.
pub fn server_config(files: &TlsFiles, alpn: &[&[u8]]) -> Result<Arc<ServerConfig>, TlsError> {
    let chain = certificates(&files.cert)?;
    let key = private_key(&files.key)?;
    // The provider is named explicitly: no process-wide default is needed.
    let mut config = ServerConfig::builder_with_provider(Arc::new(provider()))
        .with_safe_default_protocol_versions()?
        .with_no_client_auth()
        .with_single_cert(chain, key)?;
    config.alpn_protocols = alpn.iter().map(|p| p.to_vec()).collect();
    Ok(Arc::new(config))
}

/// Makes ring the process's default rustls provider, for clients (reqwest,
/// tonic) that look one up; harmless when one is already installed.
pub fn install_default_provider() {
    let _ = provider().install_default();
}

/// ring, deliberately: aws-lc-rs would add post-quantum key exchange but
/// also a large native build; rustls 0.23.48 deprecates ring's provider
/// only to point at that difference.
#[allow(deprecated)]
fn provider() -> tokio_rustls::rustls::crypto::CryptoProvider {
    tokio_rustls::rustls::crypto::ring::default_provider()
}

/// A TCP listener whose connections come out TLS-established.
pub struct TlsListener {
    established: mpsc::Receiver<(TlsStream<TcpStream>, SocketAddr)>,
    local: SocketAddr,
}

impl TlsListener {
    /// Starts accepting on `tcp`; the accept task ends when this is dropped.
    pub fn new(tcp: TcpListener, config: Arc<ServerConfig>) -> std::io::Result<Self> {
        let local = tcp.local_addr()?;
        let (tx, established) = mpsc::channel(64);
        tokio::spawn(accept_loop(tcp, TlsAcceptor::from(config), tx));
        Ok(Self { established, local })
    }

    /// The connections as a stream, as tonic's `serve_with_incoming` takes.
    pub fn into_stream(
        self,
    ) -> impl tokio_stream::Stream<Item = std::io::Result<TlsStream<TcpStream>>> {
        tokio_stream::StreamExt::map(
            tokio_stream::wrappers::ReceiverStream::new(self.established),
            |(stream, _)| Ok(stream),
        )
    }
}

async fn accept_loop(
    tcp: TcpListener,
    acceptor: TlsAcceptor,
    tx: mpsc::Sender<(TlsStream<TcpStream>, SocketAddr)>,
) {
    let handshakes = Arc::new(Semaphore::new(MAX_HANDSHAKES));
    loop {
        let accepted = tokio::select! {
            accepted = tcp.accept() => accepted,
            _ = tx.closed() => return,
        };
        let (stream, peer) = match accepted {
            Ok(connection) => connection,
            Err(e) => {
                // Out of descriptors and the like: back off, do not spin.
                tracing::warn!(error = %e, "accepting a TLS connection failed");
                tokio::time::sleep(Duration::from_millis(50)).await;
                continue;
            }
        };
        if let Err(e) = stream.set_nodelay(true) {
            tracing::debug!(error = %e, "TCP_NODELAY not set");
        }
        let Ok(permit) = handshakes.clone().acquire_owned().await else {
            return;
        };
        let (acceptor, tx) = (acceptor.clone(), tx.clone());
        tokio::spawn(async move {
            let _permit = permit;
            match tokio::time::timeout(HANDSHAKE_TIMEOUT, acceptor.accept(stream)).await {
                Ok(Ok(tls)) => {
                    let _ = tx.send((tls, peer)).await;
                }
                Ok(Err(e)) => tracing::debug!(%peer, error = %e, "TLS handshake failed"),
                Err(_) => tracing::debug!(%peer, "TLS handshake timed out"),
            }
        });
    }
}

impl axum::serve::Listener for TlsListener {
    type Io = TlsStream<TcpStream>;
    type Addr = SocketAddr;

    /// The next established connection; pending forever once the accept
    /// task has gone (only after this listener's owner stopped).
    async fn accept(&mut self) -> (Self::Io, Self::Addr) {
        match self.established.recv().await {
            Some(connection) => connection,
            None => std::future::pending().await,
        }
    }

    fn local_addr(&self) -> std::io::Result<Self::Addr> {
        Ok(self.local)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fixture(name: &str) -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("tests/fixtures/tls")
            .join(name)
    }

    #[test]
    fn the_fixture_pair_builds_a_configuration_with_the_asked_alpn() {
        let files = TlsFiles {
            cert: fixture("server.pem"),
            key: fixture("server.key"),
        };
        let config = server_config(&files, GRPC_ALPN).unwrap();
        assert_eq!(config.alpn_protocols, vec![b"h2".to_vec()]);
    }

    #[test]
    fn a_key_given_as_certificate_and_a_mismatched_pair_are_refused_by_file() {
        let swapped = TlsFiles {
            cert: fixture("server.key"),
            key: fixture("server.pem"),
        };
        let e = server_config(&swapped, REST_ALPN).unwrap_err();
        assert!(
            matches!(&e, TlsError::Certificate { path, .. } if path.ends_with("server.key")),
            "{e}"
        );
        // The CA's certificate with the server's key: the pair does not match.
        let mismatched = TlsFiles {
            cert: fixture("ca.pem"),
            key: fixture("server.key"),
        };
        let e = server_config(&mismatched, REST_ALPN).unwrap_err();
        assert!(matches!(e, TlsError::Config(_)), "{e}");
        let missing = TlsFiles {
            cert: fixture("absent.pem"),
            key: fixture("server.key"),
        };
        let e = server_config(&missing, REST_ALPN).unwrap_err().to_string();
        assert!(e.contains("absent.pem"), "{e}");
    }
}
