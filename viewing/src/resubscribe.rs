//! A subscription the SDK's server refused in a race, asked again for the
//! client, so that no Foxglove client misses a channel.
//!
//! The Foxglove SDK's server (0.30.3, `ConnectedClient::advertise_channels`)
//! queues a channel's `advertise` to a client *before* it records the
//! channel as advertised to that client. A client that subscribes at once,
//! as `@foxglove/ws-protocol`'s `FoxgloveClient` does (the protocol
//! library of Foxglove's own tools; Foxglove Studio itself not checked),
//! can be answered `Unknown channel ID: N` (an error `status`) for a channel
//! the server has just advertised; such a client does not ask again and
//! shows nothing of that channel for the whole session. On a busy machine
//! this happened to the live view's `/floor/scene`.
//!
//! [`Resubscribe`] sits in the view's proxy, between client and server, and
//! reads the text messages of both ways. When the server refuses a
//! subscription to a channel it advertised to this client, the proxy sends
//! the same subscription again after [`delay`] (10 ms, doubling) and does
//! not pass the refusal on; after [`TRIES`] refusals in a row it passes the
//! last one on, so a client that subscribes to a channel that is truly gone
//! is told so. Nothing else is changed or held back.
//!
//! The shell owns the clock and the sockets: it hands each text message to
//! [`Resubscribe::from_client`] or [`Resubscribe::from_server`] and does
//! what the answer says.

use std::collections::{BTreeMap, BTreeSet};
use std::time::Duration;

use serde_json::Value;

/// Refusals of one subscription asked again before the last is passed on.
pub const TRIES: u32 = 5;

/// The refusal's text before the channel's id (the SDK's, 0.30.3).
const UNKNOWN_CHANNEL: &str = "Unknown channel ID: ";

/// How long to wait before asking again after the `n`-th refusal (1-based):
/// 10 ms, 20, 40, 80, 160 (310 ms for all [`TRIES`]).
pub fn delay(n: u32) -> Duration {
    Duration::from_millis(10u64 << n.saturating_sub(1).min(10))
}

/// What to do with a message from the server.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum FromServer {
    /// Pass it on to the client.
    Forward,
    /// Do not pass it on; send `subscribe` (a message for the server)
    /// after `after`.
    Retry {
        /// The client's own subscription, asked again.
        subscribe: String,
        /// How long to wait first.
        after: Duration,
    },
}

/// A client's subscription, as it asked for it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Asked {
    /// The client's subscription id.
    id: u64,
    /// Refusals since the client asked.
    refused: u32,
}

/// One client's session, as far as subscriptions go.
#[derive(Debug, Default)]
pub struct Resubscribe {
    /// Channels the server advertised to this client and has not withdrawn.
    advertised: BTreeSet<u64>,
    /// The client's subscriptions by channel id.
    asked: BTreeMap<u64, Asked>,
}

impl Resubscribe {
    /// A session with nothing advertised or asked yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Reads a text message the client sends the server (passed on as it
    /// is): its subscriptions and unsubscriptions. Anything else, or text
    /// that is not JSON, is ignored.
    pub fn from_client(&mut self, text: &str) {
        let Ok(v) = serde_json::from_str::<Value>(text) else {
            return;
        };
        match v["op"].as_str() {
            Some("subscribe") => {
                for s in v["subscriptions"].as_array().into_iter().flatten() {
                    if let (Some(id), Some(channel)) = (s["id"].as_u64(), s["channelId"].as_u64()) {
                        self.asked.insert(channel, Asked { id, refused: 0 });
                    }
                }
            }
            Some("unsubscribe") => {
                let gone: BTreeSet<u64> = v["subscriptionIds"]
                    .as_array()
                    .into_iter()
                    .flatten()
                    .filter_map(Value::as_u64)
                    .collect();
                self.asked.retain(|_, a| !gone.contains(&a.id));
            }
            _ => {}
        }
    }

    /// Reads a text message the server sends the client, and says whether
    /// to pass it on or to ask again in the client's place.
    pub fn from_server(&mut self, text: &str) -> FromServer {
        let Ok(v) = serde_json::from_str::<Value>(text) else {
            return FromServer::Forward;
        };
        match v["op"].as_str() {
            Some("advertise") => {
                for c in v["channels"].as_array().into_iter().flatten() {
                    if let Some(id) = c["id"].as_u64() {
                        self.advertised.insert(id);
                    }
                }
                FromServer::Forward
            }
            Some("unadvertise") => {
                for id in v["channelIds"]
                    .as_array()
                    .into_iter()
                    .flatten()
                    .filter_map(Value::as_u64)
                {
                    self.advertised.remove(&id);
                    self.asked.remove(&id);
                }
                FromServer::Forward
            }
            Some("status") => self.refusal(&v),
            _ => FromServer::Forward,
        }
    }

    /// An error status refusing a subscription to an advertised channel
    /// the client asked for, and not yet refused [`TRIES`] times: ask again.
    fn refusal(&mut self, v: &Value) -> FromServer {
        // Level 2 is an error (the protocol's `StatusLevel`).
        if v["level"].as_u64() != Some(2) {
            return FromServer::Forward;
        }
        let Some(channel) = v["message"]
            .as_str()
            .and_then(|m| m.strip_prefix(UNKNOWN_CHANNEL))
            .and_then(|n| n.trim().parse::<u64>().ok())
        else {
            return FromServer::Forward;
        };
        if !self.advertised.contains(&channel) {
            return FromServer::Forward;
        }
        let Some(asked) = self.asked.get_mut(&channel) else {
            return FromServer::Forward;
        };
        asked.refused += 1;
        if asked.refused > TRIES {
            self.asked.remove(&channel);
            return FromServer::Forward;
        }
        let subscribe = serde_json::json!({
            "op": "subscribe",
            "subscriptions": [{"id": asked.id, "channelId": channel}],
        })
        .to_string();
        FromServer::Retry {
            subscribe,
            after: delay(asked.refused),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The SDK's own texts (`Status::error`, level 2; its advertise).
    fn refused(channel: u64) -> String {
        format!(r#"{{"op":"status","level":2,"message":"Unknown channel ID: {channel}"}}"#)
    }

    fn advertise(ids: &[u64]) -> String {
        let channels: Vec<Value> = ids
            .iter()
            .map(|id| serde_json::json!({"id": id, "topic": format!("/t{id}"), "encoding": "json", "schemaName": "", "schema": ""}))
            .collect();
        serde_json::json!({"op": "advertise", "channels": channels}).to_string()
    }

    fn session() -> Resubscribe {
        let mut r = Resubscribe::new();
        assert_eq!(r.from_server(&advertise(&[1, 2, 7])), FromServer::Forward);
        r.from_client(
            r#"{"op":"subscribe","subscriptions":[{"id":0,"channelId":2},{"id":1,"channelId":7}]}"#,
        );
        r
    }

    #[test]
    fn a_refused_subscription_is_asked_again_with_the_clients_own_id() {
        let mut r = session();
        let FromServer::Retry { subscribe, after } = r.from_server(&refused(7)) else {
            panic!("asked again")
        };
        assert_eq!(after, Duration::from_millis(10));
        let v: Value = serde_json::from_str(&subscribe).unwrap();
        assert_eq!(
            v,
            serde_json::json!({"op": "subscribe", "subscriptions": [{"id": 1, "channelId": 7}]})
        );
    }

    #[test]
    fn refusals_in_a_row_wait_longer_and_the_last_is_passed_on() {
        let mut r = session();
        let mut waits = Vec::new();
        for _ in 0..TRIES {
            match r.from_server(&refused(2)) {
                FromServer::Retry { after, .. } => waits.push(after.as_millis()),
                FromServer::Forward => panic!("passed on too early"),
            }
        }
        assert_eq!(waits, vec![10, 20, 40, 80, 160]);
        assert_eq!(r.from_server(&refused(2)), FromServer::Forward);
        // Forgotten then: a later refusal is the client's to see.
        assert_eq!(r.from_server(&refused(2)), FromServer::Forward);
        // The client asking again starts over.
        r.from_client(r#"{"op":"subscribe","subscriptions":[{"id":5,"channelId":2}]}"#);
        assert!(matches!(
            r.from_server(&refused(2)),
            FromServer::Retry { after, .. } if after == Duration::from_millis(10)
        ));
    }

    #[test]
    fn what_is_not_a_race_is_passed_on() {
        let mut r = session();
        // Advertised but not asked for.
        assert_eq!(r.from_server(&refused(1)), FromServer::Forward);
        // Asked for but never advertised.
        r.from_client(r#"{"op":"subscribe","subscriptions":[{"id":9,"channelId":40}]}"#);
        assert_eq!(r.from_server(&refused(40)), FromServer::Forward);
        // A warning, another error, text that is not JSON, data.
        let warning = r#"{"op":"status","level":1,"message":"Unknown channel ID: 7"}"#;
        assert_eq!(r.from_server(warning), FromServer::Forward);
        let other = r#"{"op":"status","level":2,"message":"Unknown subscription ID: 7"}"#;
        assert_eq!(r.from_server(other), FromServer::Forward);
        assert_eq!(r.from_server("not json {"), FromServer::Forward);
        assert_eq!(
            r.from_server(r#"{"op":"serverInfo","name":"x"}"#),
            FromServer::Forward
        );
        r.from_client("not json either");
        r.from_client(r#"{"op":"subscribe","subscriptions":"bad"}"#);
    }

    #[test]
    fn unsubscribed_or_withdrawn_channels_are_not_asked_again() {
        let mut r = session();
        r.from_client(r#"{"op":"unsubscribe","subscriptionIds":[1]}"#);
        assert_eq!(r.from_server(&refused(7)), FromServer::Forward);
        assert!(matches!(
            r.from_server(&refused(2)),
            FromServer::Retry { .. }
        ));
        assert_eq!(
            r.from_server(r#"{"op":"unadvertise","channelIds":[2]}"#),
            FromServer::Forward
        );
        assert_eq!(r.from_server(&refused(2)), FromServer::Forward);
    }
}
