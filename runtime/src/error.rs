//! Zenoh errors as `anyhow` causes that keep their chain.
//!
//! `zenoh::Error` is a boxed error whose text ends in ` at /path/to/file.rs:LINE.`: useful to
//! zenoh's developers, noise to a user reading one error line. [`ZenohError`] shows the text
//! without those locations and keeps the error's own causes as its `source()`, so `{:#}` prints
//! the whole chain once. [`ZenohContext::zenoh_context`] is the one way services attach what
//! they were doing to a zenoh error (never `map_err(|e| anyhow!("{e}"))`, which drops the chain).

use std::error::Error as StdError;
use std::fmt;

/// A zenoh error, its text cleaned of source locations, its causes kept.
#[derive(Debug)]
pub struct ZenohError {
    text: String,
    inner: zenoh::Error,
}

impl ZenohError {
    /// Wrap `inner`.
    pub fn new(inner: zenoh::Error) -> Self {
        Self {
            text: without_source_locations(&inner.to_string()),
            inner,
        }
    }

    /// The original zenoh error.
    pub fn inner(&self) -> &(dyn StdError + Send + Sync + 'static) {
        &*self.inner
    }
}

impl fmt::Display for ZenohError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.text)
    }
}

impl StdError for ZenohError {
    fn source(&self) -> Option<&(dyn StdError + 'static)> {
        self.inner.source()
    }
}

/// Attach context to a zenoh result.
pub trait ZenohContext<T> {
    /// The error becomes a [`ZenohError`] cause under `context`.
    fn zenoh_context<C>(self, context: impl FnOnce() -> C) -> anyhow::Result<T>
    where
        C: fmt::Display + Send + Sync + 'static;
}

impl<T> ZenohContext<T> for Result<T, zenoh::Error> {
    fn zenoh_context<C>(self, context: impl FnOnce() -> C) -> anyhow::Result<T>
    where
        C: fmt::Display + Send + Sync + 'static,
    {
        self.map_err(|e| anyhow::Error::new(ZenohError::new(e)).context(context()))
    }
}

/// Remove every ` at <path>.rs:<line>` (and a following `.`) from `text`.
pub fn without_source_locations(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut rest = text;
    while let Some(i) = rest.find(" at ") {
        let after = &rest[i + 4..];
        // `<path>.rs:<digits>` then an optional `.`
        let word_end = after.find(char::is_whitespace).unwrap_or(after.len());
        let location_end = after[..word_end].find(".rs:").and_then(|p| {
            let digits = after[p + 4..].len()
                - after[p + 4..]
                    .trim_start_matches(|c: char| c.is_ascii_digit())
                    .len();
            (digits > 0).then_some(p + 4 + digits)
        });
        if let Some(mut end) = location_end {
            if after[end..].starts_with('.') {
                end += 1;
            }
            out.push_str(&rest[..i]);
            rest = &after[end..];
        } else {
            out.push_str(&rest[..i + 4]);
            rest = after;
        }
    }
    out.push_str(rest);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zenoh_source_locations_are_removed() {
        let raw = "Can not bind [127.0.0.1:1: in use at /r/zenoh-link/src/tcp.rs:61.] at /r/x/unicast.rs:338.";
        assert_eq!(
            without_source_locations(raw),
            "Can not bind [127.0.0.1:1: in use]"
        );
        assert_eq!(without_source_locations("look at me"), "look at me");
        assert_eq!(
            without_source_locations(r#"msg: "bad: foo at /r/e.rs:615.", x"#),
            r#"msg: "bad: foo", x"#
        );
    }

    #[derive(Debug)]
    struct Root;
    impl fmt::Display for Root {
        fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
            f.write_str("the root cause")
        }
    }
    impl StdError for Root {}

    #[derive(Debug)]
    struct Outer(Root);
    impl fmt::Display for Outer {
        fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
            f.write_str("declare failed at /r/session.rs:12.")
        }
    }
    impl StdError for Outer {
        fn source(&self) -> Option<&(dyn StdError + 'static)> {
            Some(&self.0)
        }
    }

    #[test]
    fn context_keeps_the_whole_chain_once() {
        let r: Result<(), zenoh::Error> = Err(Box::new(Outer(Root)));
        let err = r
            .zenoh_context(|| "cannot declare publisher on cpe/r1/raw")
            .expect_err("err");
        assert_eq!(
            format!("{err:#}"),
            "cannot declare publisher on cpe/r1/raw: declare failed: the root cause"
        );
        assert_eq!(err.chain().count(), 3);
    }
}
