//! The one place messages are encoded and decoded: a version byte, a
//! message-kind byte, then the postcard body. Decoding is strict: an empty or
//! truncated buffer, another version, another kind, bytes left over, or a
//! non-finite number where one is not allowed is an error, never a panic.

use serde::de::DeserializeOwned;
use serde::Serialize;
use thiserror::Error;

/// The wire version this build speaks.
/// Version 2: typed node details and robot command states.
pub const PROTOCOL_VERSION: u8 = 8;

/// Why bytes are not a valid message.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum DecodeError {
    /// Fewer than the two header bytes.
    #[error("message too short ({0} bytes)")]
    TooShort(usize),
    /// Another protocol version.
    #[error("protocol version {got}, this build speaks {PROTOCOL_VERSION}")]
    UnknownVersion {
        /// The version byte received.
        got: u8,
    },
    /// Another message kind than the key carries.
    #[error("expected a {expected} (kind {expected_kind}), got kind {got}")]
    WrongKind {
        /// The expected message name.
        expected: &'static str,
        /// Its kind byte.
        expected_kind: u8,
        /// The kind byte received.
        got: u8,
    },
    /// The body does not decode (truncated or garbage).
    #[error("{message}: malformed body: {reason}")]
    Malformed {
        /// The message name.
        message: &'static str,
        /// Postcard's reason.
        reason: String,
    },
    /// Bytes after the body.
    #[error("{message}: {count} trailing byte(s)")]
    TrailingBytes {
        /// The message name.
        message: &'static str,
        /// How many.
        count: usize,
    },
    /// A number is NaN or infinite.
    #[error("{0}: non-finite number")]
    NonFinite(&'static str),
    /// The content violates the message's rules.
    #[error("{message}: {reason}")]
    Invalid {
        /// The message name.
        message: &'static str,
        /// What is wrong.
        reason: String,
    },
}

/// A wire message: a kind byte and its content rules.
pub trait Message: Serialize + DeserializeOwned {
    /// The kind byte that follows the version byte.
    const KIND: u8;
    /// Its name, for errors and logs.
    const NAME: &'static str;
    /// Checks the decoded content (finite numbers and the like).
    fn validate(&self) -> Result<(), DecodeError>;
}

/// Ok when every number is finite.
pub(crate) fn all_finite(
    message: &'static str,
    values: impl IntoIterator<Item = f64>,
) -> Result<(), DecodeError> {
    if values.into_iter().all(f64::is_finite) {
        Ok(())
    } else {
        Err(DecodeError::NonFinite(message))
    }
}

/// Encodes a message: `[version, kind, postcard body...]`.
pub fn encode<M: Message>(message: &M) -> Vec<u8> {
    let mut out = vec![PROTOCOL_VERSION, M::KIND];
    // Serialising our own types into a Vec cannot fail.
    let body = postcard::to_stdvec(message).expect("postcard serialises plain data");
    out.extend_from_slice(&body);
    out
}

/// Decodes a message, strictly.
pub fn decode<M: Message>(bytes: &[u8]) -> Result<M, DecodeError> {
    let [version, kind, body @ ..] = bytes else {
        return Err(DecodeError::TooShort(bytes.len()));
    };
    if *version != PROTOCOL_VERSION {
        return Err(DecodeError::UnknownVersion { got: *version });
    }
    if *kind != M::KIND {
        return Err(DecodeError::WrongKind {
            expected: M::NAME,
            expected_kind: M::KIND,
            got: *kind,
        });
    }
    let (message, rest) =
        postcard::take_from_bytes::<M>(body).map_err(|e| DecodeError::Malformed {
            message: M::NAME,
            reason: e.to_string(),
        })?;
    if !rest.is_empty() {
        return Err(DecodeError::TrailingBytes {
            message: M::NAME,
            count: rest.len(),
        });
    }
    message.validate()?;
    Ok(message)
}
