//! The WebSocket subprotocol names of the Foxglove protocol, reconciled
//! between clients and the SDK's server, as pure text rewrites of the
//! HTTP upgrade's header blocks (the live view's proxy does the I/O).
//!
//! The SDK's server (foxglove 0.30) accepts only `foxglove.sdk.v1` and
//! `foxglove.sdk.v1.1`, and answers HTTP 400 to a client that offers only
//! the protocol's older name, `foxglove.websocket.v1`: Foxglove Studio,
//! Lichtblick up to 1.21 and `@foxglove/ws-protocol` clients. That name and
//! `foxglove.sdk.v1` are the same wire protocol (`foxglove.sdk.v1.1`
//! advertises its schemas in a table the old clients cannot read). So a
//! request that offers the old name and neither SDK name is passed on
//! offering `foxglove.sdk.v1`, and the server's answer is given back with
//! the client's own name; every other request and answer pass unchanged.
//! `Sec-WebSocket-Accept` depends only on the client's key, so the
//! handshake stays valid.

/// The protocol's older name, which the SDK's server does not accept.
pub const LEGACY: &str = "foxglove.websocket.v1";

/// The SDK's name for the same wire protocol.
pub const SDK_V1: &str = "foxglove.sdk.v1";

/// The names the SDK's server accepts.
pub const SDK_NAMES: [&str; 2] = [SDK_V1, "foxglove.sdk.v1.1"];

/// The largest request or answer head the proxy reads, bytes (a browser's
/// upgrade request is well under 4 KiB).
pub const MAX_HEAD: usize = 16 * 1024;

/// A request head as passed on to the server.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Request {
    /// The head to send the server.
    pub head: String,
    /// The client's name for the protocol when it was mapped (the answer
    /// must carry it back).
    pub legacy: Option<String>,
}

/// Where an HTTP head (request line or status line and headers) ends in
/// `bytes`: the index just past its blank line.
pub fn head_end(bytes: &[u8]) -> Option<usize> {
    bytes
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .map(|i| i + 4)
}

/// The subprotocols a head offers or names (every `Sec-WebSocket-Protocol`
/// header, comma-separated, trimmed).
pub fn subprotocols(head: &str) -> Vec<String> {
    head.split("\r\n")
        .filter_map(header)
        .filter(|(name, _)| name.eq_ignore_ascii_case("sec-websocket-protocol"))
        .flat_map(|(_, value)| value.split(',').map(|p| p.trim().to_string()))
        .filter(|p| !p.is_empty())
        .collect()
}

/// A client's upgrade request head, for the SDK's server.
pub fn request(head: &str) -> Request {
    let offered = subprotocols(head);
    let legacy = offered.iter().find(|p| p.as_str() == LEGACY).cloned();
    let sdk = offered.iter().any(|p| SDK_NAMES.contains(&p.as_str()));
    match legacy {
        Some(name) if !sdk => Request {
            head: with_subprotocol(head, SDK_V1),
            legacy: Some(name),
        },
        _ => Request {
            head: head.to_string(),
            legacy: None,
        },
    }
}

/// The server's answer head, for a client whose request was mapped
/// (`legacy`: its own name), or unchanged.
pub fn answer(head: &str, legacy: Option<&str>) -> String {
    match legacy {
        Some(name) if subprotocols(head).iter().any(|p| p == SDK_V1) => {
            with_subprotocol(head, name)
        }
        _ => head.to_string(),
    }
}

/// `head` with its `Sec-WebSocket-Protocol` headers replaced by one that
/// names `protocol` (in the first one's place).
fn with_subprotocol(head: &str, protocol: &str) -> String {
    let mut out = Vec::new();
    let mut done = false;
    for line in head.split("\r\n") {
        let is_protocol = header(line)
            .is_some_and(|(name, _)| name.eq_ignore_ascii_case("sec-websocket-protocol"));
        if !is_protocol {
            out.push(line.to_string());
        } else if !done {
            out.push(format!("Sec-WebSocket-Protocol: {protocol}"));
            done = true;
        }
    }
    out.join("\r\n")
}

/// A header line's name and value (None for the request or status line
/// and the blank line).
fn header(line: &str) -> Option<(&str, &str)> {
    let (name, value) = line.split_once(':')?;
    (!name.contains(' ') && !name.is_empty()).then(|| (name.trim(), value.trim()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn upgrade(protocols: &[&str]) -> String {
        let mut h = String::from(
            "GET / HTTP/1.1\r\nHost: 127.0.0.1:8765\r\nUpgrade: websocket\r\n\
             Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n\
             Sec-WebSocket-Version: 13\r\n",
        );
        for p in protocols {
            h.push_str(&format!("Sec-WebSocket-Protocol: {p}\r\n"));
        }
        h.push_str("\r\n");
        h
    }

    /// Only the old name: passed on as `foxglove.sdk.v1`, the rest of the
    /// head byte for byte; the answer carries the old name back.
    #[test]
    fn the_old_name_alone_is_mapped_both_ways() {
        let r = request(&upgrade(&["foxglove.websocket.v1"]));
        assert_eq!(r.legacy.as_deref(), Some(LEGACY));
        assert_eq!(r.head, upgrade(&["foxglove.sdk.v1"]));
        let answer_head = "HTTP/1.1 101 Switching Protocols\r\nUpgrade: websocket\r\n\
            Connection: Upgrade\r\nSec-WebSocket-Accept: s3pPLMBiTxaQ9kYGzzhZRbK+xOo=\r\n\
            sec-websocket-protocol: foxglove.sdk.v1\r\n\r\n";
        let back = answer(answer_head, r.legacy.as_deref());
        assert_eq!(
            back,
            answer_head.replace(
                "sec-websocket-protocol: foxglove.sdk.v1",
                "Sec-WebSocket-Protocol: foxglove.websocket.v1"
            )
        );
        assert_eq!(subprotocols(&back), vec![LEGACY.to_string()]);
    }

    /// A client that offers an SDK name (alone, or beside the old one, in
    /// one header or several) passes unchanged, and so does its answer.
    #[test]
    fn clients_offering_an_sdk_name_pass_unchanged() {
        for offer in [
            vec!["foxglove.sdk.v1"],
            vec!["foxglove.sdk.v1.1"],
            vec!["foxglove.websocket.v1, foxglove.sdk.v1"],
            vec!["foxglove.websocket.v1", "foxglove.sdk.v1.1"],
            vec!["foxglove.sdk.v1, foxglove.sdk.v1.1"],
        ] {
            let head = upgrade(&offer);
            let r = request(&head);
            assert_eq!(
                r,
                Request {
                    head: head.clone(),
                    legacy: None
                },
                "{offer:?}"
            );
            let a = "HTTP/1.1 101 Switching Protocols\r\nSec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n";
            assert_eq!(answer(a, None), a);
        }
        // Nothing the server knows: passed on, for it to refuse.
        let head = upgrade(&["graphql-ws"]);
        assert_eq!(request(&head).head, head);
        assert_eq!(request(&upgrade(&[])).legacy, None);
    }

    /// The old name in a list of several headers, in any case of the
    /// header's name: one header in the first one's place.
    #[test]
    fn several_protocol_headers_become_one() {
        let head = "GET / HTTP/1.1\r\nSEC-WEBSOCKET-PROTOCOL: x-other\r\nHost: a\r\n\
                    Sec-WebSocket-Protocol: foxglove.websocket.v1\r\n\r\n";
        let r = request(head);
        assert_eq!(
            r.head,
            "GET / HTTP/1.1\r\nSec-WebSocket-Protocol: foxglove.sdk.v1\r\nHost: a\r\n\r\n"
        );
        assert_eq!(
            subprotocols(head),
            vec!["x-other".to_string(), LEGACY.to_string()]
        );
    }

    #[test]
    fn the_head_ends_at_its_blank_line() {
        assert_eq!(head_end(b"GET / HTTP/1.1\r\nA: b\r\n\r\nrest"), Some(24));
        assert_eq!(head_end(b"GET / HTTP/1.1\r\nA: b\r\n"), None);
    }
}
