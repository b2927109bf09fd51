//! Command-line flags that several services share, besides the Zenoh ones.

use std::time::Duration;

/// `--status-interval-s`: how often a service publishes `cpe/<robot>/status`.
#[derive(Debug, Clone, Copy, PartialEq, clap::Args)]
pub struct StatusArgs {
    /// Seconds between two `cpe/<robot>/status` messages.
    #[arg(
        long = "status-interval-s",
        value_name = "S",
        default_value = "1",
        value_parser = positive_seconds,
        allow_negative_numbers = true
    )]
    pub status_interval: Duration,
}

impl Default for StatusArgs {
    fn default() -> Self {
        Self {
            status_interval: Duration::from_secs(1),
        }
    }
}

/// Parse a positive, finite number of seconds.
pub fn positive_seconds(text: &str) -> Result<Duration, String> {
    let s: f64 = text
        .parse()
        .map_err(|_| format!("{text:?} is not a number of seconds"))?;
    Duration::try_from_secs_f64(s)
        .ok()
        .filter(|d| !d.is_zero())
        .ok_or_else(|| format!("must be a positive number of seconds, got {text}"))
}

/// Parse a finite number of seconds, zero or more (zero: "none").
pub fn non_negative_seconds(text: &str) -> Result<Duration, String> {
    let s: f64 = text
        .parse()
        .map_err(|_| format!("{text:?} is not a number of seconds"))?;
    Duration::try_from_secs_f64(s)
        .map_err(|_| format!("must be zero or a positive number of seconds, got {text}"))
}

/// Parse a positive, finite number (a speed factor, a size).
pub fn positive_number(text: &str) -> Result<f64, String> {
    let x: f64 = text
        .parse()
        .map_err(|_| format!("{text:?} is not a number"))?;
    if x.is_finite() && x > 0.0 {
        Ok(x)
    } else {
        Err(format!("must be a positive number, got {text}"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Debug, Parser)]
    struct Cli {
        #[command(flatten)]
        status: StatusArgs,
    }

    #[test]
    fn the_interval_is_positive_seconds_and_negative_values_are_explained() {
        let cli = Cli::try_parse_from(["x", "--status-interval-s", "0.5"]).expect("parse");
        assert_eq!(cli.status.status_interval, Duration::from_millis(500));
        let default = Cli::try_parse_from(["x"]).expect("parse");
        assert_eq!(default.status, StatusArgs::default());
        for bad in ["-1", "0", "nan", "soon"] {
            let err = Cli::try_parse_from(["x", "--status-interval-s", bad])
                .expect_err(bad)
                .to_string();
            assert!(!err.contains("unexpected argument"), "{bad}: {err}");
            assert!(err.contains("seconds"), "{bad}: {err}");
        }
    }

    #[test]
    fn non_negative_seconds_take_zero_but_not_negatives() {
        assert_eq!(non_negative_seconds("0"), Ok(Duration::ZERO));
        assert_eq!(non_negative_seconds("2.5"), Ok(Duration::from_millis(2500)));
        for bad in ["-1", "x", "inf", "NaN"] {
            assert!(non_negative_seconds(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn positive_numbers() {
        assert_eq!(positive_number("2.5"), Ok(2.5));
        assert!(positive_number("-1").is_err());
        assert!(positive_number("inf").is_err());
    }
}
