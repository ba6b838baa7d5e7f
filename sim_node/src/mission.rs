//! Mission time: the UTC instant at which a run's simulated time starts (`--epoch`, or a
//! protocol's `epoch`). Every header stamp, `/clock`, every MCAP log and publish time and the
//! bus's source time stamps are the epoch plus the simulated time; the default epoch is the
//! Unix epoch (1970-01-01T00:00:00Z), so that a run without one stamps simulated time itself,
//! as before mission time existed.
//!
//! The epoch is kept in integer nanoseconds and added to the simulated time's nanoseconds
//! (`round(t_s · 10⁹)`), never to `t_s` as a float: 1.8·10⁹ s in an f64 would keep only
//! about 0.2 µs of resolution.
//!
//! ```
//! use sim_node::mission::MissionEpoch;
//!
//! let epoch = MissionEpoch::parse("2027-03-14T09:30:00Z").unwrap();
//! assert_eq!(epoch.unix_ns(), 1_805_016_600_000_000_000);
//! assert_eq!(epoch.stamp_ns(1.5), 1_805_016_601_500_000_000);
//! assert_eq!(epoch.to_string(), "2027-03-14T09:30:00Z");
//! assert_eq!(MissionEpoch::UNIX.stamp_ns(1.5), 1_500_000_000);
//! ```

use std::fmt;

/// Last instant a ROS 2 stamp can carry, in seconds since the Unix epoch:
/// `builtin_interfaces/Time` counts seconds in an `int32`, so stamps end at
/// 2038-01-19T03:14:07Z. An epoch (plus the run) must stay before it.
pub const LAST_STAMP_UNIX_S: i64 = i32::MAX as i64;

/// The UTC instant at which simulated time t = 0 falls, in nanoseconds since the Unix epoch.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct MissionEpoch {
    unix_ns: i64,
}

impl MissionEpoch {
    /// The Unix epoch: stamps are the simulated time itself (the default).
    pub const UNIX: MissionEpoch = MissionEpoch { unix_ns: 0 };

    /// The epoch `unix_ns` nanoseconds after 1970-01-01T00:00:00Z; `None` before it or after
    /// the last ROS 2 stamp ([`LAST_STAMP_UNIX_S`]).
    pub fn from_unix_ns(unix_ns: i64) -> Option<Self> {
        (0..(LAST_STAMP_UNIX_S + 1) * 1_000_000_000).contains(&unix_ns).then_some(MissionEpoch { unix_ns })
    }

    /// Whether mission time stays within what a ROS 2 stamp can carry for `duration_s` of
    /// simulated time from this epoch ([`LAST_STAMP_UNIX_S`]).
    pub fn covers(self, duration_s: f64) -> bool {
        duration_s.is_finite() && self.stamp_ns(duration_s) < (LAST_STAMP_UNIX_S + 1) * 1_000_000_000
    }

    /// Parses a UTC time in RFC 3339 form, `YYYY-MM-DDTHH:MM:SS[.fraction]Z` (`Z` or `+00:00`;
    /// up to nanoseconds). The error says what is wrong, in words.
    pub fn parse(text: &str) -> Result<Self, String> {
        let bad = |why: &str| format!("{text:?} is not a UTC time of the form 2027-03-14T09:30:00Z ({why})");
        let t = text.trim();
        let body = t
            .strip_suffix('Z')
            .or_else(|| t.strip_suffix('z'))
            .or_else(|| t.strip_suffix("+00:00"))
            .ok_or_else(|| bad("it must end in Z: mission time is UTC"))?;
        let (date, time) =
            body.split_once(['T', 't', ' ']).ok_or_else(|| bad("no T between date and time"))?;
        let num = |s: &str, what: &str| -> Result<i64, String> {
            if s.is_empty() || !s.bytes().all(|b| b.is_ascii_digit()) {
                return Err(bad(&format!("the {what} is not a number")));
            }
            s.parse::<i64>().map_err(|_| bad(&format!("the {what} is out of range")))
        };
        let d: Vec<&str> = date.split('-').collect();
        let [y, mo, da] = d[..] else { return Err(bad("the date is not YYYY-MM-DD")) };
        let (year, month, day) = (num(y, "year")?, num(mo, "month")?, num(da, "day")?);
        let (hms, fraction) = time.split_once('.').unwrap_or((time, ""));
        let h: Vec<&str> = hms.split(':').collect();
        let [hh, mm, ss] = h[..] else { return Err(bad("the time is not HH:MM:SS")) };
        let (hour, minute, second) = (num(hh, "hour")?, num(mm, "minute")?, num(ss, "second")?);
        if !(1970..=2038).contains(&year) {
            return Err(bad(
                "the year must be 1970 … 2038: ROS 2 stamps count int32 seconds, to 2038-01-19T03:14:07Z",
            ));
        }
        if !(1..=12).contains(&month) || day < 1 || day > days_in_month(year, month) {
            return Err(bad("no such day"));
        }
        // 60 would be a leap second, which Unix time does not count.
        if hour > 23 || minute > 59 || second > 59 {
            return Err(bad("no such time of day"));
        }
        let nanos = match fraction {
            "" if !time.contains('.') => 0,
            f if f.len() <= 9 => num(f, "fraction of a second")? * 10_i64.pow(9 - f.len() as u32),
            _ => return Err(bad("more than 9 decimals of a second")),
        };
        let seconds = days_from_civil(year, month, day) * 86_400 + hour * 3600 + minute * 60 + second;
        MissionEpoch::from_unix_ns(seconds * 1_000_000_000 + nanos)
            .ok_or_else(|| bad("after 2038-01-19T03:14:07Z, the last ROS 2 stamp (int32 seconds)"))
    }

    /// The epoch of an instrument whose clock is off by `offset_ns` (a clock jump): its
    /// stamps are this epoch's plus the offset. Only for stamping; it may lie outside the
    /// range [`MissionEpoch::parse`] accepts.
    pub fn shifted(self, offset_ns: i64) -> MissionEpoch {
        MissionEpoch { unix_ns: self.unix_ns.saturating_add(offset_ns) }
    }

    /// Nanoseconds since the Unix epoch.
    pub fn unix_ns(self) -> i64 {
        self.unix_ns
    }

    /// Whether this is the Unix epoch (stamps are simulated time).
    pub fn is_unix(self) -> bool {
        self.unix_ns == 0
    }

    /// Mission time of simulated time `t_s`, in nanoseconds since the Unix epoch: the epoch
    /// plus `round(t_s · 10⁹)` (saturating).
    pub fn stamp_ns(self, t_s: f64) -> i64 {
        self.unix_ns.saturating_add((t_s * 1e9).round() as i64)
    }
}

impl fmt::Display for MissionEpoch {
    /// RFC 3339 in UTC, with as many decimals as the nanoseconds need (none for whole seconds).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let secs = self.unix_ns.div_euclid(1_000_000_000);
        let nanos = self.unix_ns.rem_euclid(1_000_000_000);
        let (days, sod) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
        let (y, m, d) = civil_from_days(days);
        write!(f, "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}", sod / 3600, sod / 60 % 60, sod % 60)?;
        if nanos > 0 {
            let digits = format!("{nanos:09}");
            write!(f, ".{}", digits.trim_end_matches('0'))?;
        }
        f.write_str("Z")
    }
}

fn is_leap(y: i64) -> bool {
    (y % 4 == 0 && y % 100 != 0) || y % 400 == 0
}

fn days_in_month(y: i64, m: i64) -> i64 {
    match m {
        2 if is_leap(y) => 29,
        2 => 28,
        4 | 6 | 9 | 11 => 30,
        _ => 31,
    }
}

/// Days since 1970-01-01 of a proleptic Gregorian date (H. Hinnant's `days_from_civil`).
fn days_from_civil(y: i64, m: i64, d: i64) -> i64 {
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let mp = (m + 9) % 12;
    let doy = (153 * mp + 2) / 5 + d - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// The date of a day count since 1970-01-01 (H. Hinnant's `civil_from_days`).
fn civil_from_days(z: i64) -> (i64, i64, i64) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    (if m <= 2 { yoe + era * 400 + 1 } else { yoe + era * 400 }, m, d)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_instants_round_trip() {
        for (text, unix_s) in [
            ("1970-01-01T00:00:00Z", 0_i64),
            ("2000-03-01T00:00:00Z", 951_868_800),
            ("2027-03-14T09:30:00Z", 1_805_016_600),
            ("2024-02-29T23:59:59Z", 1_709_251_199),
        ] {
            let e = MissionEpoch::parse(text).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(e.unix_ns(), unix_s * 1_000_000_000, "{text}");
            assert_eq!(e.to_string(), text);
        }
        let e = MissionEpoch::parse("2027-03-14T09:30:00.25+00:00").unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(e.to_string(), "2027-03-14T09:30:00.25Z");
        assert_eq!(e.stamp_ns(0.5), (1_805_016_600 * 1_000_000_000) + 750_000_000);
    }

    #[test]
    fn bad_times_say_why() {
        for (text, why) in [
            ("2027-03-14T09:30:00", "end in Z"),
            ("2027-03-14T09:30:00+01:00", "end in Z"),
            ("2027-02-29T00:00:00Z", "no such day"),
            ("2027-03-14T24:00:00Z", "no such time"),
            ("1969-12-31T23:59:59Z", "1970"),
            ("9999-01-01T00:00:00Z", "1970"),
            ("2038-01-19T03:14:08Z", "last ROS 2 stamp"),
            ("2038-01-20T00:00:00Z", "last ROS 2 stamp"),
            ("2027-3-14", "end in Z"),
            ("2027/03/14T09:30:00Z", "YYYY-MM-DD"),
            ("2027-03-14T09:30:00.1234567891Z", "9 decimals"),
            ("2027-03-14T09:3a:00Z", "minute"),
        ] {
            let e = MissionEpoch::parse(text).err().unwrap_or_else(|| panic!("{text} accepted"));
            assert!(e.contains(why), "{text}: {e}");
        }
    }

    #[test]
    fn a_run_must_end_before_the_last_ros_stamp() {
        let e = MissionEpoch::parse("2038-01-19T03:14:00Z").unwrap_or_else(|e| panic!("{e}"));
        assert!(e.covers(7.0));
        assert!(!e.covers(8.0));
        assert!(!e.covers(f64::INFINITY));
        assert!(MissionEpoch::UNIX.covers(1e6));
    }

    #[test]
    fn the_default_is_the_unix_epoch() {
        assert!(MissionEpoch::default().is_unix());
        assert_eq!(MissionEpoch::UNIX.stamp_ns(0.001), 1_000_000);
        assert_eq!(MissionEpoch::UNIX.to_string(), "1970-01-01T00:00:00Z");
    }
}
