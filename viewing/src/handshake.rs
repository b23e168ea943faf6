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
//!
//! The proxy also admits or refuses each client before the server sees it
//! ([`admit`], [`Gate`]): a browser page of an origin the view does not
//! know is refused (a page the operator happens to open must not read the
//! run: cross-site WebSocket hijacking), and in a lab the client must
//! present the lab's token, in the URL (`?token=`, what a Foxglove app's
//! connection field can carry) or as `Authorization: Bearer`.

/// The protocol's older name, which the SDK's server does not accept.
pub const LEGACY: &str = "foxglove.websocket.v1";

/// The SDK's name for the same wire protocol.
pub const SDK_V1: &str = "foxglove.sdk.v1";

/// The names the SDK's server accepts.
pub const SDK_NAMES: [&str; 2] = [SDK_V1, "foxglove.sdk.v1.1"];

/// The largest request or answer head the proxy reads, bytes (a browser's
/// upgrade request is well under 4 KiB).
pub const MAX_HEAD: usize = 16 * 1024;

/// The origins a browser page may connect from by default, beyond pages
/// served from this machine (`http(s)://localhost`, `127.0.0.1`, `[::1]`,
/// any port): the Foxglove web app, and desktop apps' local pages.
pub const DEFAULT_ORIGINS: [&str; 4] = [
    "https://app.foxglove.dev",
    "https://studio.foxglove.dev",
    "file://",
    "null",
];

/// Who the proxy lets through.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Gate {
    /// The token a client must present; `None`: no token asked.
    pub token: Option<String>,
    /// The origins allowed besides [`DEFAULT_ORIGINS`] and this machine's
    /// pages (`*`: every origin).
    pub origins: Vec<String>,
}

/// Why a client was refused.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Refusal {
    /// The view asks for a token and the client presented none.
    NoToken,
    /// The token presented is not the lab's.
    WrongToken,
    /// A browser page of an origin the view does not allow.
    Origin(String),
}

impl Refusal {
    /// The HTTP status: 401 for a token, 403 for an origin.
    pub fn status(&self) -> u16 {
        match self {
            Refusal::NoToken | Refusal::WrongToken => 401,
            Refusal::Origin(_) => 403,
        }
    }

    /// What the client is told, and the log says.
    pub fn reason(&self) -> String {
        match self {
            Refusal::NoToken => "the view asks for its lab's token: connect to \
                wss://HOST:PORT/?token=TOKEN, TOKEN the contents of the lab folder's view-token"
                .into(),
            Refusal::WrongToken => "the token is not this lab's (the lab folder's view-token)".into(),
            Refusal::Origin(o) => format!(
                "a page of origin {o} may not connect; `rendezvous view --allow-origin {o}` allows it"
            ),
        }
    }

    /// The whole HTTP answer, which closes the connection.
    pub fn response(&self) -> String {
        let (status, text) = match self.status() {
            401 => (401, "Unauthorized"),
            _ => (403, "Forbidden"),
        };
        let body = format!("{}\n", self.reason());
        let challenge = match status {
            401 => "WWW-Authenticate: Bearer realm=\"rendezvous view\"\r\n",
            _ => "",
        };
        format!(
            "HTTP/1.1 {status} {text}\r\nContent-Type: text/plain; charset=utf-8\r\n\
             Content-Length: {}\r\n{challenge}Connection: close\r\n\r\n{body}",
            body.len()
        )
    }
}

/// Admits the client of request `head`, or says why not: its `Origin`
/// first (a client without one is no browser page), then its token.
pub fn admit(head: &str, gate: &Gate) -> Result<(), Refusal> {
    if let Some(origin) = header_value(head, "origin") {
        if !origin_allowed(&origin, &gate.origins) {
            return Err(Refusal::Origin(origin));
        }
    }
    let Some(want) = &gate.token else {
        return Ok(());
    };
    match presented_token(head) {
        None => Err(Refusal::NoToken),
        Some(t) if same(t.as_bytes(), want.as_bytes()) => Ok(()),
        Some(_) => Err(Refusal::WrongToken),
    }
}

/// Whether a page of `origin` may connect: this machine's pages, the
/// defaults, `allowed` (exact, in any case, without a trailing `/`; `*`
/// for all).
pub fn origin_allowed(origin: &str, allowed: &[String]) -> bool {
    let norm = |o: &str| o.trim().trim_end_matches('/').to_ascii_lowercase();
    let origin = norm(origin);
    let local = ["http://", "https://"].iter().any(|scheme| {
        origin.strip_prefix(scheme).is_some_and(|rest| {
            ["localhost", "127.0.0.1", "[::1]"].iter().any(|host| {
                rest.strip_prefix(host)
                    .is_some_and(|port| port.is_empty() || is_port(port))
            })
        })
    });
    local
        || DEFAULT_ORIGINS.iter().any(|d| norm(d) == origin)
        || allowed.iter().any(|a| a.trim() == "*" || norm(a) == origin)
}

/// `:` and digits.
fn is_port(s: &str) -> bool {
    s.strip_prefix(':')
        .is_some_and(|p| !p.is_empty() && p.bytes().all(|b| b.is_ascii_digit()))
}

/// The token a request presents: `token=` in the request line's query,
/// else an `Authorization: Bearer` header.
pub fn presented_token(head: &str) -> Option<String> {
    let target = head.split("\r\n").next()?.split(' ').nth(1)?;
    let from_query = target.split_once('?').and_then(|(_, query)| {
        query
            .split('&')
            .find_map(|pair| pair.strip_prefix("token="))
            .map(str::to_string)
    });
    from_query.or_else(|| {
        let value = header_value(head, "authorization")?;
        let (scheme, token) = value.split_once(' ')?;
        scheme
            .eq_ignore_ascii_case("bearer")
            .then(|| token.trim().to_string())
    })
}

/// The value of `head`'s first header called `name` (in any case).
fn header_value(head: &str, name: &str) -> Option<String> {
    head.split("\r\n")
        .filter_map(header)
        .find(|(n, _)| n.eq_ignore_ascii_case(name))
        .map(|(_, v)| v.to_string())
}

/// Equal bytes, in a time that does not depend on where they differ.
fn same(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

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

    fn with_headers(target: &str, headers: &[&str]) -> String {
        let mut h = format!("GET {target} HTTP/1.1\r\nHost: 127.0.0.1:8765\r\n");
        for x in headers {
            h.push_str(x);
            h.push_str("\r\n");
        }
        h.push_str("\r\n");
        h
    }

    /// The token in the URL or as a bearer, compared whole; none asked:
    /// every client without an origin passes.
    #[test]
    fn the_token_is_read_from_the_url_or_the_authorization() {
        let token = "ab".repeat(32);
        let gate = Gate {
            token: Some(token.clone()),
            origins: vec![],
        };
        let url = format!("/?token={token}");
        assert_eq!(admit(&with_headers(&url, &[]), &gate), Ok(()));
        let both = format!("/live?x=1&token={token}&y=2");
        assert_eq!(admit(&with_headers(&both, &[]), &gate), Ok(()));
        let bearer = format!("Authorization: bearer {token}");
        assert_eq!(admit(&with_headers("/", &[&bearer]), &gate), Ok(()));
        assert_eq!(admit(&with_headers("/", &[]), &gate), Err(Refusal::NoToken));
        let short = format!("/?token={}", &token[..63]);
        assert_eq!(
            admit(&with_headers(&short, &[]), &gate),
            Err(Refusal::WrongToken)
        );
        let other = format!("/?token={}", "ac".repeat(32));
        assert_eq!(
            admit(&with_headers(&other, &[]), &gate),
            Err(Refusal::WrongToken)
        );
        assert_eq!(
            admit(&with_headers("/", &["Authorization: Basic abc"]), &gate),
            Err(Refusal::NoToken)
        );
        let open = Gate {
            token: None,
            origins: vec![],
        };
        assert_eq!(admit(&with_headers("/", &[]), &open), Ok(()));
    }

    /// This machine's pages and the Foxglove app pass, an unknown site is
    /// refused before its token is looked at, `--allow-origin` adds one.
    #[test]
    fn origins_are_checked_before_the_token() {
        let open = Gate {
            token: None,
            origins: vec![],
        };
        for ok in [
            "https://app.foxglove.dev",
            "https://APP.foxglove.dev/",
            "http://localhost:8080",
            "http://127.0.0.1",
            "https://[::1]:3000",
            "file://",
            "null",
        ] {
            let head = with_headers("/", &[&format!("Origin: {ok}")]);
            assert_eq!(admit(&head, &open), Ok(()), "{ok}");
        }
        for bad in [
            "https://evil.example",
            "http://localhost.evil.example",
            "http://127.0.0.1.nip.io",
            "http://localhost:80x",
            "https://app.foxglove.dev.evil.example",
        ] {
            let head = with_headers("/", &[&format!("Origin: {bad}")]);
            let refusal = admit(&head, &open).unwrap_err();
            assert_eq!(refusal, Refusal::Origin(bad.to_string()), "{bad}");
            assert_eq!(refusal.status(), 403);
            assert!(refusal.reason().contains(&format!("--allow-origin {bad}")));
        }
        let lab = Gate {
            token: Some("00".repeat(32)),
            origins: vec!["https://lichtblick.example/".into()],
        };
        let head = with_headers("/", &["Origin: https://evil.example"]);
        assert!(matches!(admit(&head, &lab), Err(Refusal::Origin(_))));
        let head = with_headers(
            &format!("/?token={}", "00".repeat(32)),
            &["Origin: https://lichtblick.example"],
        );
        assert_eq!(admit(&head, &lab), Ok(()));
        let all = Gate {
            token: None,
            origins: vec!["*".into()],
        };
        let head = with_headers("/", &["Origin: https://evil.example"]);
        assert_eq!(admit(&head, &all), Ok(()));
    }

    /// The refusal is a whole HTTP answer whose length is its body's.
    #[test]
    fn a_refusal_is_a_complete_http_answer() {
        for r in [
            Refusal::NoToken,
            Refusal::WrongToken,
            Refusal::Origin("https://x".into()),
        ] {
            let text = r.response();
            let end = head_end(text.as_bytes()).unwrap();
            let body = &text[end..];
            assert!(text.starts_with(&format!("HTTP/1.1 {} ", r.status())));
            assert!(text.contains(&format!("Content-Length: {}\r\n", body.len())));
            assert_eq!(body, format!("{}\n", r.reason()));
            assert_eq!(text.contains("WWW-Authenticate: Bearer"), r.status() == 401);
        }
    }

    #[test]
    fn the_head_ends_at_its_blank_line() {
        assert_eq!(head_end(b"GET / HTTP/1.1\r\nA: b\r\n\r\nrest"), Some(24));
        assert_eq!(head_end(b"GET / HTTP/1.1\r\nA: b\r\n"), None);
    }
}
