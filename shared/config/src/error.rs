//! Configuration errors that name the file, the key and the offending value.

use std::fmt;

#[derive(Debug, Clone, PartialEq)]
pub enum ConfigError {
    /// The file could not be read.
    Io { file: String, message: String },
    /// TOML syntax, an unknown key or a wrong type (as reported by the parser, with line and column).
    Parse {
        file: String,
        line: usize,
        column: usize,
        message: String,
        line_text: String,
    },
    /// A value of the right type outside its allowed range, or inconsistent with another key.
    Invalid {
        file: String,
        key: String,
        value: String,
        reason: String,
    },
}

impl ConfigError {
    pub(crate) fn parse(file: &str, text: &str, e: &toml::de::Error) -> ConfigError {
        let (line, column, line_text) = match e.span() {
            Some(span) => {
                let before = &text[..span.start.min(text.len())];
                let line = before.matches('\n').count() + 1;
                let column = before
                    .rfind('\n')
                    .map_or(before.len(), |p| before.len() - p - 1)
                    + 1;
                let line_text = text.lines().nth(line - 1).unwrap_or("").trim().to_string();
                (line, column, line_text)
            }
            None => (0, 0, String::new()),
        };
        ConfigError::Parse {
            file: file.to_string(),
            line,
            column,
            message: e.message().trim().to_string(),
            line_text,
        }
    }

    pub(crate) fn invalid(
        file: &str,
        key: &str,
        value: impl fmt::Display,
        reason: &str,
    ) -> ConfigError {
        ConfigError::Invalid {
            file: file.to_string(),
            key: key.to_string(),
            value: value.to_string(),
            reason: reason.to_string(),
        }
    }
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ConfigError::Io { file, message } => write!(f, "config {file}: cannot read: {message}"),
            ConfigError::Parse {
                file,
                line,
                column,
                message,
                line_text,
            } => {
                write!(f, "config {file}:{line}:{column}: {message}")?;
                if !line_text.is_empty() {
                    write!(f, " (in `{line_text}`)")?;
                }
                Ok(())
            }
            ConfigError::Invalid {
                file,
                key,
                value,
                reason,
            } => {
                write!(f, "config {file}: key `{key}` = {value}: {reason}")
            }
        }
    }
}

impl std::error::Error for ConfigError {}
