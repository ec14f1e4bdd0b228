//! UTC civil time from the system clock, without a date crate: run-folder timestamps
//! and the manifest's RFC 3339 stamps.

use std::time::{SystemTime, UNIX_EPOCH};

/// (year, month, day, seconds into the day) of `t` in UTC.
fn civil(t: SystemTime) -> (i64, i64, i64, u64) {
    let secs = t
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let (days, rem) = ((secs / 86_400) as i64, secs % 86_400);
    // Civil date from days since 1970-01-01 (proleptic Gregorian, 400-year eras).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    (year, month, day, rem)
}

/// UTC time as RFC 3339, e.g. `2024-06-01T12:00:00Z`.
pub(crate) fn utc_rfc3339(t: SystemTime) -> String {
    let (y, m, d, rem) = civil(t);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

/// UTC time as `YYYYMMDD-HHMMSS` (sorts by time; safe in folder names).
pub fn utc_compact(t: SystemTime) -> String {
    let (y, m, d, rem) = civil(t);
    format!(
        "{y:04}{m:02}{d:02}-{:02}{:02}{:02}",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn known_instants_format_in_both_styles() {
        let t = UNIX_EPOCH + Duration::from_secs(1_717_243_200 + 3661);
        assert_eq!(utc_rfc3339(t), "2024-06-01T13:01:01Z");
        assert_eq!(utc_compact(t), "20240601-130101");
        assert_eq!(utc_rfc3339(UNIX_EPOCH), "1970-01-01T00:00:00Z");
    }
}
