//! Errors for parameters and configuration that fail validation.

use thiserror::Error;

/// A configuration value that was refused, with the dotted path of the field that is wrong.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("invalid value for `{field}`: {reason}")]
pub struct ConfigError {
    /// Dotted path of the offending field, e.g. `vehicle.mass`.
    pub field: String,
    /// What is wrong with it, in words a user can act on.
    pub reason: String,
}

impl ConfigError {
    pub fn new(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self {
            field: field.into(),
            reason: reason.into(),
        }
    }

    /// Prefix the field path with the name of the struct that holds it (`mass` -> `vehicle.mass`).
    pub fn within(mut self, parent: &str) -> Self {
        self.field = if self.field.is_empty() {
            parent.to_string()
        } else {
            format!("{parent}.{}", self.field)
        };
        self
    }
}

/// Validation helpers that name the field they check.
pub mod check {
    use super::ConfigError;

    pub fn finite(field: &str, value: f64) -> Result<(), ConfigError> {
        if value.is_finite() {
            Ok(())
        } else {
            Err(ConfigError::new(
                field,
                format!("must be a finite number, got {value}"),
            ))
        }
    }

    pub fn positive(field: &str, value: f64) -> Result<(), ConfigError> {
        finite(field, value)?;
        if value > 0.0 {
            Ok(())
        } else {
            Err(ConfigError::new(field, format!("must be > 0, got {value}")))
        }
    }

    pub fn non_negative(field: &str, value: f64) -> Result<(), ConfigError> {
        finite(field, value)?;
        if value >= 0.0 {
            Ok(())
        } else {
            Err(ConfigError::new(field, format!("must be >= 0, got {value}")))
        }
    }

    /// Friction coefficients are accepted in (0, 2].
    pub fn friction(field: &str, value: f64) -> Result<(), ConfigError> {
        finite(field, value)?;
        if value > 0.0 && value <= 2.0 {
            Ok(())
        } else {
            Err(ConfigError::new(
                field,
                format!("friction coefficient must be in (0, 2], got {value}"),
            ))
        }
    }

    pub fn in_range(field: &str, value: f64, lo: f64, hi: f64) -> Result<(), ConfigError> {
        finite(field, value)?;
        if (lo..=hi).contains(&value) {
            Ok(())
        } else {
            Err(ConfigError::new(
                field,
                format!("must be in [{lo}, {hi}], got {value}"),
            ))
        }
    }
}
