//! The live view's handshake proxy: the public WebSocket port, in front of
//! the Foxglove SDK's server on a loopback port, so that every Foxglove
//! client gets a session (`viewing::handshake` rewrites the upgrade's
//! subprotocol headers; after the handshake the bytes pass untouched).
//!
//! It is also the view's door: with a lab it speaks TLS (`wss://`, the
//! lab's view certificate), and each client is admitted or refused by
//! [`handshake::admit`] (its origin, the lab's token) before the SDK's
//! server sees it; a refused client gets an HTTP answer that says why.

use std::io;
use std::sync::Arc;
use std::time::Duration;

use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use viewing::handshake::{self, Gate, MAX_HEAD};

/// How long a client may take to finish TLS and send its upgrade request.
const HANDSHAKE_TIMEOUT: Duration = Duration::from_secs(10);

/// The door: TLS or not, and who is let through.
pub struct Door {
    /// The TLS acceptor (`wss://`), or `None` for plain `ws://`.
    pub tls: Option<tokio_rustls::TlsAcceptor>,
    /// Who is admitted.
    pub gate: Gate,
}

/// Accepts clients on `listener` for ever, each admitted by `door` and
/// relayed to the SDK's server on `127.0.0.1:inner`.
pub async fn serve(listener: TcpListener, inner: u16, door: Arc<Door>) {
    loop {
        match listener.accept().await {
            Ok((client, peer)) => {
                let door = door.clone();
                tokio::spawn(async move {
                    if let Err(e) = accept(client, inner, &door).await {
                        match e.kind() {
                            io::ErrorKind::PermissionDenied => {
                                tracing::warn!("view: refused {peer}: {e}")
                            }
                            _ => tracing::debug!("view: client {peer}: {e}"),
                        }
                    }
                });
            }
            Err(e) => {
                tracing::warn!("view: accept: {e}");
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
        }
    }
}

/// One client, through TLS when the door has it.
async fn accept(client: TcpStream, inner: u16, door: &Door) -> io::Result<()> {
    match &door.tls {
        Some(tls) => {
            let stream = tokio::time::timeout(HANDSHAKE_TIMEOUT, tls.accept(client))
                .await
                .map_err(|_| io::Error::new(io::ErrorKind::TimedOut, "no TLS handshake"))??;
            relay(stream, inner, &door.gate).await
        }
        None => relay(client, inner, &door.gate).await,
    }
}

/// One client: admitted (or answered why not), its request head mapped,
/// the server's answer mapped back, then both ways as they come.
async fn relay<S>(mut client: S, inner: u16, gate: &Gate) -> io::Result<()>
where
    S: AsyncRead + AsyncWrite + Unpin,
{
    let (head, rest) = tokio::time::timeout(HANDSHAKE_TIMEOUT, read_head(&mut client))
        .await
        .map_err(|_| io::Error::new(io::ErrorKind::TimedOut, "no upgrade request"))??;
    if let Err(refusal) = handshake::admit(&head, gate) {
        client.write_all(refusal.response().as_bytes()).await?;
        client.shutdown().await?;
        return Err(io::Error::new(
            io::ErrorKind::PermissionDenied,
            refusal.reason(),
        ));
    }
    let request = handshake::request(&head);
    let mut server = TcpStream::connect(("127.0.0.1", inner)).await?;
    server.write_all(request.head.as_bytes()).await?;
    server.write_all(&rest).await?;
    let (answer, rest) = read_head(&mut server).await?;
    let answer = handshake::answer(&answer, request.legacy.as_deref());
    client.write_all(answer.as_bytes()).await?;
    client.write_all(&rest).await?;
    tokio::io::copy_bidirectional(&mut client, &mut server).await?;
    Ok(())
}

/// Reads an HTTP head (to its blank line) and what came after it in the
/// same reads.
async fn read_head<S: AsyncRead + Unpin>(stream: &mut S) -> io::Result<(String, Vec<u8>)> {
    let mut buf = Vec::with_capacity(1024);
    let mut chunk = [0u8; 4096];
    loop {
        if let Some(end) = handshake::head_end(&buf) {
            let head = String::from_utf8(buf[..end].to_vec())
                .map_err(|_| io::Error::new(io::ErrorKind::InvalidData, "a head not in UTF-8"))?;
            return Ok((head, buf[end..].to_vec()));
        }
        if buf.len() > MAX_HEAD {
            return Err(io::Error::new(
                io::ErrorKind::InvalidData,
                "a head over 16 KiB",
            ));
        }
        let n = stream.read(&mut chunk).await?;
        if n == 0 {
            return Err(io::ErrorKind::UnexpectedEof.into());
        }
        buf.extend_from_slice(&chunk[..n]);
    }
}

/// The TLS acceptor of the view's certificate and key (PEM).
pub fn tls(credentials: &lab::Credentials) -> anyhow::Result<tokio_rustls::TlsAcceptor> {
    use anyhow::Context as _;
    use rustls::pki_types::pem::PemObject;
    use rustls::pki_types::{CertificateDer, PrivateKeyDer};
    let certs = CertificateDer::pem_slice_iter(credentials.cert_pem.as_bytes())
        .collect::<Result<Vec<_>, _>>()
        .context("the view's certificate (certs/view.pem)")?;
    let key = PrivateKeyDer::from_pem_slice(credentials.key_pem.as_bytes())
        .context("the view's key (keys/view.key)")?;
    // ring, as the lab's Zenoh links (aws-lc-rs, with post-quantum key
    // exchange, needs CMake and a longer build).
    #[allow(deprecated)]
    let provider = Arc::new(rustls::crypto::ring::default_provider());
    let mut config = rustls::ServerConfig::builder_with_provider(provider)
        .with_safe_default_protocol_versions()
        .context("TLS versions")?
        .with_no_client_auth()
        .with_single_cert(certs, key)
        .context("the view's certificate and key")?;
    config.alpn_protocols = vec![b"http/1.1".to_vec()];
    Ok(tokio_rustls::TlsAcceptor::from(Arc::new(config)))
}
