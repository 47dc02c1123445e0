//! The participant lease the nodes announce: `QUAD_DDS_LEASE_S=<seconds>`
//! before starting a node (our patch of rustdds 0.15.1,
//! `set_participant_lease_duration`). Unset, rustdds's 50 s: the other
//! participants drop a node whose announcements stopped 50 s ago, with its
//! readers and writers. A node that is to be stopped for longer (a debugger at a
//! breakpoint, SIGSTOP) and still be matched when it continues needs a longer
//! one; a lease below 20 s is raised to 20 s. The middleware setting that Fast
//! DDS takes from its XML profile (`leaseDuration`) and Cyclone DDS from
//! `CYCLONEDDS_URI` (`LeaseDuration`).

use std::time::Duration;

use anyhow::bail;

/// The environment variable that sets the lease, in seconds.
pub const ENV: &str = "QUAD_DDS_LEASE_S";

/// The lease `value` names: a number of seconds above zero and below a year
/// (a typo such as `900ms` or `-1` is refused, not ignored).
pub fn parse_lease(value: &str) -> anyhow::Result<Duration> {
    let trimmed = value.trim();
    let Ok(seconds) = trimmed.parse::<f64>() else {
        bail!("{ENV}={value}: expected a number of seconds, such as 900");
    };
    const YEAR_S: f64 = 365.0 * 24.0 * 3600.0;
    if !(seconds > 0.0 && seconds <= YEAR_S) {
        bail!("{ENV}={value}: expected a number of seconds above 0 and at most {YEAR_S}");
    }
    Ok(Duration::from_secs_f64(seconds))
}

/// Sets the lease from [`ENV`], if it is set; the lease then announced (the
/// default when unset).
pub fn init_from_env() -> anyhow::Result<Duration> {
    if let Ok(value) = std::env::var(ENV) {
        ros2_client::dds::rustdds::set_participant_lease_duration(parse_lease(&value)?);
    }
    Ok(ros2_client::dds::rustdds::participant_lease_duration())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seconds_parse_and_a_typo_or_a_non_positive_lease_is_refused_naming_the_variable() {
        assert_eq!(parse_lease(" 900 ").expect("900"), Duration::from_secs(900));
        assert_eq!(parse_lease("2.5").expect("2.5"), Duration::from_millis(2500));
        for bad in ["900ms", "", "0", "-1", "NaN", "inf", "1e12"] {
            let error = parse_lease(bad).expect_err(bad).to_string();
            assert!(error.starts_with(&format!("{ENV}={bad}:")), "{error}");
        }
    }
}
