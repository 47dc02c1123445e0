//! rustdds's and ros2-client's own log records (the `log` crate) on stderr, for
//! when discovery or DDS Security does not do what it should:
//! `QUAD_DDS_LOG=warn` (or `error`, `info`, `debug`, `trace`) before starting a
//! node. Unset (the default), they are not printed: the nodes say what matters
//! on /rosout, and rustdds logs routine events (a peer's own announcements
//! coming back, a retried key exchange) at warn and error level.

use std::sync::OnceLock;

use anyhow::bail;

/// The environment variable that turns the records on.
pub const ENV: &str = "QUAD_DDS_LOG";

struct Stderr;

impl log::Log for Stderr {
    fn enabled(&self, metadata: &log::Metadata) -> bool {
        let target = metadata.target();
        target.starts_with("rustdds") || target.starts_with("ros2_client")
    }

    fn log(&self, record: &log::Record) {
        if self.enabled(record.metadata()) {
            eprintln!("[{}] {}: {}", record.level(), record.target(), record.args());
        }
    }

    fn flush(&self) {}
}

static LOGGER: Stderr = Stderr;
static INSTALLED: OnceLock<()> = OnceLock::new();

/// The level `value` names (`None`: `off`).
pub fn parse_level(value: &str) -> anyhow::Result<Option<log::LevelFilter>> {
    let level = match value.trim().to_ascii_lowercase().as_str() {
        "off" | "" => return Ok(None),
        "error" => log::LevelFilter::Error,
        "warn" => log::LevelFilter::Warn,
        "info" => log::LevelFilter::Info,
        "debug" => log::LevelFilter::Debug,
        "trace" => log::LevelFilter::Trace,
        other => bail!("{ENV}={other}: expected off, error, warn, info, debug or trace"),
    };
    Ok(Some(level))
}

/// Installs the stderr logger at the level of [`ENV`], if it is set (once per
/// process; later calls do nothing).
pub fn init_from_env() -> anyhow::Result<()> {
    let Ok(value) = std::env::var(ENV) else {
        return Ok(());
    };
    let Some(level) = parse_level(&value)? else {
        return Ok(());
    };
    if INSTALLED.set(()).is_ok() {
        // Another logger already installed (an embedding program's) wins.
        if log::set_logger(&LOGGER).is_ok() {
            log::set_max_level(level);
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn levels_parse_and_a_typo_is_refused_naming_the_variable() {
        assert_eq!(parse_level("warn").expect("warn"), Some(log::LevelFilter::Warn));
        assert_eq!(parse_level(" DEBUG ").expect("debug"), Some(log::LevelFilter::Debug));
        assert_eq!(parse_level("off").expect("off"), None);
        let e = parse_level("verbose").expect_err("a typo");
        assert!(e.to_string().contains("QUAD_DDS_LOG=verbose"), "{e}");
    }
}
