//! The live view's handshake proxy: the public WebSocket port, in front of
//! the Foxglove SDK's server on a loopback port, so that every Foxglove
//! client gets a session (`viewing::handshake` rewrites the upgrade's
//! subprotocol headers; after the handshake the bytes pass untouched).

use std::io;
use std::time::Duration;

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use viewing::handshake::{self, MAX_HEAD};

/// How long a client may take to send its upgrade request.
const HANDSHAKE_TIMEOUT: Duration = Duration::from_secs(10);

/// Accepts clients on `listener` for ever, each relayed to the SDK's
/// server on `127.0.0.1:inner`.
pub async fn serve(listener: TcpListener, inner: u16) {
    loop {
        match listener.accept().await {
            Ok((client, peer)) => {
                tokio::spawn(async move {
                    if let Err(e) = relay(client, inner).await {
                        tracing::debug!("view: client {peer}: {e}");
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

/// One client: its request head mapped, the server's answer mapped back,
/// then both ways as they come.
async fn relay(mut client: TcpStream, inner: u16) -> io::Result<()> {
    let (head, rest) = tokio::time::timeout(HANDSHAKE_TIMEOUT, read_head(&mut client))
        .await
        .map_err(|_| io::Error::new(io::ErrorKind::TimedOut, "no upgrade request"))??;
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
async fn read_head(stream: &mut TcpStream) -> io::Result<(String, Vec<u8>)> {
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
