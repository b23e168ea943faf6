//! The live view's proxy: the public WebSocket port, in front of the
//! Foxglove SDK's server on a loopback port, so that every Foxglove client
//! gets a session (`viewing::handshake` rewrites the upgrade's subprotocol
//! headers) and every channel it subscribes to (`viewing::resubscribe`
//! asks again for a subscription the SDK's server refused in a race).
//! After the handshake the messages pass as they are, each way; only a
//! refusal that is asked again is held back.
//!
//! It is also the view's door: with a lab it speaks TLS (`wss://`, the
//! lab's view certificate), and each client is admitted or refused by
//! [`handshake::admit`] (its origin, the lab's token) before the SDK's
//! server sees it; a refused client gets an HTTP answer that says why.

use std::io;
use std::sync::Arc;
use std::time::Duration;

use futures_util::{SinkExt, StreamExt};
use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tokio_tungstenite::tungstenite::protocol::{Role, WebSocketConfig};
use tokio_tungstenite::tungstenite::{Error as WsError, Message};
use tokio_tungstenite::WebSocketStream;
use viewing::handshake::{self, Gate, MAX_HEAD};
use viewing::resubscribe::{FromServer, Resubscribe};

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
    let (answer, server_rest) = read_head(&mut server).await?;
    let upgraded = answer.starts_with("HTTP/1.1 101");
    let answer = handshake::answer(&answer, request.legacy.as_deref());
    client.write_all(answer.as_bytes()).await?;
    if !upgraded {
        // The server's own refusal (its body follows): bytes as they come.
        server.write_all(&rest).await?;
        client.write_all(&server_rest).await?;
        tokio::io::copy_bidirectional(&mut client, &mut server).await?;
        return Ok(());
    }
    messages(client, rest, server, server_rest).await
}

/// A session's messages, each way, as they come; a subscription the server
/// refused in its advertising race is asked again in the client's place.
async fn messages<S>(
    client: S,
    client_rest: Vec<u8>,
    server: TcpStream,
    server_rest: Vec<u8>,
) -> io::Result<()>
where
    S: AsyncRead + AsyncWrite + Unpin,
{
    // The client is held to tungstenite's limits; the SDK's server on
    // loopback is not (a camera image may be one large message).
    let from_server = WebSocketConfig::default()
        .max_message_size(None)
        .max_frame_size(None);
    let mut client =
        WebSocketStream::from_partially_read(client, client_rest, Role::Server, None).await;
    let mut server =
        WebSocketStream::from_partially_read(server, server_rest, Role::Client, Some(from_server))
            .await;
    let (again_tx, mut again) = tokio::sync::mpsc::unbounded_channel::<String>();
    let mut mend = Resubscribe::new();
    let closed = |e: WsError| io::Error::other(e.to_string());
    loop {
        tokio::select! {
            m = client.next() => match m {
                Some(Ok(Message::Text(t))) => {
                    mend.from_client(t.as_str());
                    server.send(Message::Text(t)).await.map_err(closed)?;
                }
                Some(Ok(m @ Message::Binary(_))) => server.send(m).await.map_err(closed)?,
                // Pings are answered by each side's own socket.
                Some(Ok(Message::Ping(_) | Message::Pong(_) | Message::Frame(_))) => {}
                end => return finish(&mut client, &mut server, end).await,
            },
            m = server.next() => match m {
                Some(Ok(Message::Text(t))) => match mend.from_server(t.as_str()) {
                    FromServer::Forward => client.send(Message::Text(t)).await.map_err(closed)?,
                    FromServer::Retry { subscribe, after } => {
                        tracing::debug!("view: a subscription refused in the SDK's race, asked again: {subscribe}");
                        let again_tx = again_tx.clone();
                        tokio::spawn(async move {
                            tokio::time::sleep(after).await;
                            let _ = again_tx.send(subscribe);
                        });
                    }
                },
                Some(Ok(m @ Message::Binary(_))) => client.send(m).await.map_err(closed)?,
                Some(Ok(Message::Ping(_) | Message::Pong(_) | Message::Frame(_))) => {}
                end => return finish(&mut server, &mut client, end).await,
            },
            Some(subscribe) = again.recv() => {
                server.send(Message::Text(subscribe.into())).await.map_err(closed)?;
            }
        }
    }
}

/// How long the proxy waits for the other side's answer to a close it
/// passed on.
const CLOSE_TIMEOUT: Duration = Duration::from_secs(1);

/// A session ended by one side (`end`: its close, its error or the end
/// of its stream), ended on the `other` side too. A close is passed on as
/// the closing side sent it: the closing side gets its answer (queued by
/// its socket) and the other side's answer is waited for, a second at
/// most, so that both ends see a complete closing handshake.
async fn finish<A, B>(
    closing: &mut WebSocketStream<A>,
    other: &mut WebSocketStream<B>,
    end: Option<Result<Message, WsError>>,
) -> io::Result<()>
where
    A: AsyncRead + AsyncWrite + Unpin,
    B: AsyncRead + AsyncWrite + Unpin,
{
    match end {
        Some(Ok(Message::Close(c))) => {
            let _ = closing.flush().await;
            if other.send(Message::Close(c)).await.is_ok() {
                let _ = tokio::time::timeout(CLOSE_TIMEOUT, async {
                    while let Some(Ok(m)) = other.next().await {
                        if m.is_close() {
                            break;
                        }
                    }
                })
                .await;
            }
            Ok(())
        }
        Some(Err(e)) => {
            let _ = other.close(None).await;
            Err(io::Error::other(e.to_string()))
        }
        _ => {
            let _ = other.close(None).await;
            Ok(())
        }
    }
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

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::{json, Value};
    use tokio_tungstenite::tungstenite::client::IntoClientRequest;
    use tokio_tungstenite::tungstenite::handshake::server::{Request, Response};

    /// A stand-in for the SDK's server (0.30.3) at its race: it advertises
    /// channels 3 and 4, refuses the first `refusals` subscriptions to
    /// channel 3 with its own error text, and answers a subscription it
    /// accepts with one message on it; channel 9 it never advertised, and
    /// refuses. It reports each subscription it received.
    async fn racing_server(
        listener: TcpListener,
        refusals: usize,
        seen: tokio::sync::mpsc::UnboundedSender<Value>,
    ) {
        let (tcp, _) = listener.accept().await.unwrap();
        let mut ws =
            tokio_tungstenite::accept_hdr_async(tcp, |req: &Request, mut res: Response| {
                // The proxy mapped the client's old name to the SDK's.
                let asked = req.headers()["sec-websocket-protocol"].to_str().unwrap();
                assert_eq!(asked, "foxglove.sdk.v1");
                res.headers_mut()
                    .insert("sec-websocket-protocol", "foxglove.sdk.v1".parse().unwrap());
                Ok(res)
            })
            .await
            .unwrap();
        let advertise = json!({"op": "advertise", "channels": [
            {"id": 3, "topic": "/floor/scene", "encoding": "protobuf", "schemaName": "s", "schema": ""},
            {"id": 4, "topic": "/plot/controller", "encoding": "json", "schemaName": "", "schema": ""},
        ]});
        ws.send(Message::Text(advertise.to_string().into()))
            .await
            .unwrap();
        let mut refused = 0;
        while let Some(Ok(m)) = ws.next().await {
            if let Message::Close(c) = m {
                // The client's own close, as it sent it.
                let code = c.map(|c| u16::from(c.code));
                seen.send(json!({"op": "closed", "code": code})).unwrap();
                continue;
            }
            let Message::Text(t) = m else { continue };
            let v: Value = serde_json::from_str(t.as_str()).unwrap();
            seen.send(v.clone()).unwrap();
            for s in v["subscriptions"].as_array().into_iter().flatten() {
                let (id, channel) = (s["id"].as_u64().unwrap(), s["channelId"].as_u64().unwrap());
                if channel == 9 || (channel == 3 && refused < refusals) {
                    refused += usize::from(channel == 3);
                    let status = json!({"op": "status", "level": 2, "message": format!("Unknown channel ID: {channel}")});
                    ws.send(Message::Text(status.to_string().into()))
                        .await
                        .unwrap();
                } else {
                    // Message data: opcode 1, subscription id, log time, payload.
                    let mut data = vec![1u8];
                    data.extend_from_slice(&(id as u32).to_le_bytes());
                    data.extend_from_slice(&7u64.to_le_bytes());
                    data.extend_from_slice(&[channel as u8; 3]);
                    ws.send(Message::Binary(data.into())).await.unwrap();
                }
            }
        }
    }

    /// The proxy in front of a racing server, and a client through it.
    async fn through_proxy(
        refusals: usize,
    ) -> (
        tokio_tungstenite::WebSocketStream<TcpStream>,
        tokio::sync::mpsc::UnboundedReceiver<Value>,
    ) {
        let inner = TcpListener::bind("127.0.0.1:0").await.unwrap();
        let inner_port = inner.local_addr().unwrap().port();
        let (seen_tx, seen) = tokio::sync::mpsc::unbounded_channel();
        tokio::spawn(racing_server(inner, refusals, seen_tx));
        let public = TcpListener::bind("127.0.0.1:0").await.unwrap();
        let port = public.local_addr().unwrap().port();
        let door = Arc::new(Door {
            tls: None,
            gate: Gate {
                token: None,
                origins: Vec::new(),
            },
        });
        tokio::spawn(serve(public, inner_port, door));
        let mut req = format!("ws://127.0.0.1:{port}/")
            .into_client_request()
            .unwrap();
        req.headers_mut().insert(
            "sec-websocket-protocol",
            "foxglove.websocket.v1".parse().unwrap(),
        );
        let tcp = TcpStream::connect(("127.0.0.1", port)).await.unwrap();
        let (ws, res) = tokio_tungstenite::client_async(req, tcp).await.unwrap();
        assert_eq!(
            res.headers()["sec-websocket-protocol"],
            "foxglove.websocket.v1"
        );
        (ws, seen)
    }

    async fn next(ws: &mut tokio_tungstenite::WebSocketStream<TcpStream>) -> Message {
        tokio::time::timeout(Duration::from_secs(5), ws.next())
            .await
            .expect("a message within 5 s")
            .expect("open")
            .expect("a message")
    }

    async fn subscribe(ws: &mut tokio_tungstenite::WebSocketStream<TcpStream>, subs: Value) {
        let m = json!({"op": "subscribe", "subscriptions": subs});
        ws.send(Message::Text(m.to_string().into())).await.unwrap();
    }

    #[tokio::test(flavor = "multi_thread")]
    async fn a_subscription_refused_in_the_sdks_race_is_asked_again_and_served() {
        let (mut ws, mut seen) = through_proxy(3).await;
        let Message::Text(adv) = next(&mut ws).await else {
            panic!("the advertisement first")
        };
        assert!(adv.as_str().contains("\"advertise\""));
        // As `@foxglove/ws-protocol` does: subscribe at once, once.
        subscribe(
            &mut ws,
            json!([{"id": 0, "channelId": 3}, {"id": 1, "channelId": 4}]),
        )
        .await;
        let mut data = Vec::new();
        while data.len() < 2 {
            match next(&mut ws).await {
                Message::Binary(b) => data.push(b.to_vec()),
                m => panic!("only data reaches the client, not the refusals: {m:?}"),
            }
        }
        data.sort();
        // Subscription 0 (channel 3) and 1 (channel 4), as the server sent.
        let mut want0 = vec![1, 0, 0, 0, 0];
        want0.extend_from_slice(&7u64.to_le_bytes());
        want0.extend_from_slice(&[3; 3]);
        let mut want1 = vec![1, 1, 0, 0, 0];
        want1.extend_from_slice(&7u64.to_le_bytes());
        want1.extend_from_slice(&[4; 3]);
        assert_eq!(data, vec![want0, want1]);
        // The server saw the client's subscribe, then three asked again
        // with the client's own id for channel 3 only.
        let mut got = Vec::new();
        while let Ok(v) = seen.try_recv() {
            got.push(v);
        }
        assert_eq!(got.len(), 4, "{got:?}");
        for v in &got[1..] {
            assert_eq!(v["subscriptions"], json!([{"id": 0, "channelId": 3}]));
        }
    }

    #[tokio::test(flavor = "multi_thread")]
    async fn a_refusal_that_is_no_race_reaches_the_client() {
        // Refused for ever: asked again TRIES times, then the client told.
        let (mut ws, mut seen) = through_proxy(usize::MAX).await;
        let _advertise = next(&mut ws).await;
        subscribe(&mut ws, json!([{"id": 5, "channelId": 3}])).await;
        let Message::Text(t) = next(&mut ws).await else {
            panic!("a status")
        };
        let v: Value = serde_json::from_str(t.as_str()).unwrap();
        assert_eq!(v["message"], "Unknown channel ID: 3");
        let mut asked = 0;
        while seen.try_recv().is_ok() {
            asked += 1;
        }
        assert_eq!(asked, 1 + viewing::resubscribe::TRIES);
        // A channel never advertised: told at once, never asked again.
        subscribe(&mut ws, json!([{"id": 6, "channelId": 9}])).await;
        let Message::Text(t) = next(&mut ws).await else {
            panic!("a status")
        };
        assert!(t.as_str().contains("Unknown channel ID: 9"), "{t}");
        assert_eq!(
            seen.recv().await.unwrap()["subscriptions"][0]["channelId"],
            9
        );
        assert!(seen.try_recv().is_err());
    }

    #[tokio::test(flavor = "multi_thread")]
    async fn a_clients_close_reaches_the_server_and_is_answered() {
        use tokio_tungstenite::tungstenite::protocol::frame::coding::CloseCode;
        use tokio_tungstenite::tungstenite::protocol::CloseFrame;
        let (mut ws, mut seen) = through_proxy(0).await;
        let _advertise = next(&mut ws).await;
        ws.close(Some(CloseFrame {
            code: CloseCode::Away,
            reason: "bye".into(),
        }))
        .await
        .unwrap();
        // The client's socket ends cleanly: the closing handshake's answer
        // (or the end), no error.
        match tokio::time::timeout(Duration::from_secs(5), ws.next())
            .await
            .expect("the close answered within 5 s")
        {
            Some(Ok(Message::Close(_))) | None => {}
            Some(Ok(m)) => panic!("after the close: {m:?}"),
            Some(Err(e)) => panic!("the close not answered: {e}"),
        }
        let closed = tokio::time::timeout(Duration::from_secs(5), seen.recv())
            .await
            .expect("the server told within 5 s")
            .unwrap();
        assert_eq!(closed, json!({"op": "closed", "code": 1001}));
    }
}
