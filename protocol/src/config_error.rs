//! The one shape of a configuration or file problem, for every crate
//! that reads one (the camera's, the controller's, a robot profile, the
//! world's setup, a scenario): the text does not parse, or one value is
//! wrong, named by its dotted field with what to do about it.

use thiserror::Error;

/// A configuration problem: the field and what to do about it.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum ConfigError {
    /// The text does not parse, or has an unknown key or a wrong type
    /// (the parser's message, which names the key and the line).
    #[error("{0}")]
    Syntax(String),
    /// A value is out of range or inconsistent.
    #[error("{field}: {problem}")]
    Invalid {
        /// Dotted path of the field, e.g. `camera.fps`.
        field: &'static str,
        /// What is wrong and how to fix it.
        problem: String,
    },
}

impl ConfigError {
    /// A wrong value of `field`.
    pub fn invalid(field: &'static str, problem: impl Into<String>) -> Self {
        Self::Invalid {
            field,
            problem: problem.into(),
        }
    }

    /// The field a wrong value is in (`None` for a syntax error).
    pub fn field(&self) -> Option<&'static str> {
        match self {
            Self::Syntax(_) => None,
            Self::Invalid { field, .. } => Some(field),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_problem_names_its_field() {
        let e = ConfigError::invalid("camera.fps", "must be positive, e.g. 30");
        assert_eq!(e.to_string(), "camera.fps: must be positive, e.g. 30");
        assert_eq!(e.field(), Some("camera.fps"));
        let s = ConfigError::Syntax("unknown field `fsp` at line 3".into());
        assert_eq!(
            (s.to_string().as_str(), s.field()),
            ("unknown field `fsp` at line 3", None)
        );
    }
}
