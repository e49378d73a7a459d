//! Where a results document comes from: the commit, the date and the machine.

use std::process::Command;

/// The facts a generated document is dated by.
#[derive(Debug, Clone, PartialEq)]
pub struct Provenance {
    /// The short commit hash, with " + uncommitted changes" when the tree is dirty, or "unknown"
    /// outside a git checkout.
    pub commit: String,
    /// The UTC date, YYYY-MM-DD.
    pub date: String,
    /// The CPU cores rayon runs on.
    pub cores: usize,
}

impl Provenance {
    /// Reads them from git, the clock and the machine.
    pub fn here() -> Self {
        let git = |args: &[&str]| {
            Command::new("git")
                .args(args)
                .output()
                .ok()
                .filter(|out| out.status.success())
                .map(|out| String::from_utf8_lossy(&out.stdout).trim().to_string())
        };
        let commit = match git(&["rev-parse", "--short", "HEAD"]) {
            Some(hash) => match git(&["status", "--porcelain", "--untracked-files=no"]) {
                Some(changes) if !changes.is_empty() => format!("{hash} + uncommitted changes"),
                _ => hash,
            },
            None => "unknown".to_string(),
        };
        let days = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_secs() / 86_400)
            .unwrap_or(0);
        Self {
            commit,
            date: civil_date(days as i64),
            cores: rayon::current_num_threads(),
        }
    }
}

/// The proleptic Gregorian date `days` after 1970-01-01, as YYYY-MM-DD (Howard Hinnant's
/// days-to-civil algorithm).
pub fn civil_date(days: i64) -> String {
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!("{year:04}-{month:02}-{day:02}")
}

#[cfg(test)]
mod tests {
    use super::civil_date;

    #[test]
    fn civil_dates_match_the_calendar() {
        assert_eq!(civil_date(0), "1970-01-01");
        assert_eq!(civil_date(59), "1970-03-01");
        assert_eq!(civil_date(11_016), "2000-02-29");
        assert_eq!(civil_date(20_803), "2026-12-16");
        assert_eq!(civil_date(-1), "1969-12-31");
    }
}
