//! Where the sun is, for a date, a time and a place: the Astronomical Almanac's low-precision
//! formulas for the sun (Michalsky 1988, "The Astronomical Almanac's algorithm for approximate
//! solar position (1950–2050)", Solar Energy 40(3)), accurate to about 0.01° in those years.
//! Elevations are geometric (no refraction), azimuths measured from geographic north towards
//! east. `tests` checks them against NREL's SPA (as pvlib computes it).

/// A calendar date (proleptic Gregorian).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CivilDate {
    /// The year, e.g. 2026.
    pub year: i32,
    /// 1 to 12.
    pub month: u32,
    /// 1 to the month's length.
    pub day: u32,
}

impl CivilDate {
    /// Parses `YYYY-MM-DD`, checking the day against the month's length.
    pub fn parse(text: &str) -> Result<CivilDate, String> {
        let bad = || format!("\"{text}\" is not a date of the form YYYY-MM-DD");
        let mut parts = text.trim().splitn(3, '-');
        let (Some(y), Some(m), Some(d)) = (parts.next(), parts.next(), parts.next()) else {
            return Err(bad());
        };
        let (year, month, day) = (
            y.parse::<i32>().map_err(|_| bad())?,
            m.parse::<u32>().map_err(|_| bad())?,
            d.parse::<u32>().map_err(|_| bad())?,
        );
        if y.len() != 4 || !(1..=12).contains(&month) {
            return Err(bad());
        }
        let leap = (year % 4 == 0 && year % 100 != 0) || year % 400 == 0;
        let length = match month {
            2 if leap => 29,
            2 => 28,
            4 | 6 | 9 | 11 => 30,
            _ => 31,
        };
        if !(1..=length).contains(&day) {
            return Err(format!("\"{text}\": {year}-{month:02} has {length} days"));
        }
        Ok(CivilDate { year, month, day })
    }

    /// Days since 1970-01-01 (Hinnant's `days_from_civil`).
    fn days_since_unix_epoch(self) -> i64 {
        let y = i64::from(self.year) - i64::from(self.month <= 2);
        let era = y.div_euclid(400);
        let yoe = y - era * 400;
        let m = i64::from(self.month);
        let doy = (153 * (m + if m > 2 { -3 } else { 9 }) + 2) / 5 + i64::from(self.day) - 1;
        let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
        era * 146_097 + doe - 719_468
    }
}

/// Parses a time of day `HH:MM` or `HH:MM:SS` (seconds may have a fraction) into hours.
pub fn parse_time(text: &str) -> Result<f64, String> {
    let bad = || format!("\"{text}\" is not a time of day of the form HH:MM or HH:MM:SS");
    let parts: Vec<&str> = text.trim().split(':').collect();
    if !(2..=3).contains(&parts.len()) {
        return Err(bad());
    }
    let h = parts[0].parse::<u32>().map_err(|_| bad())?;
    let m = parts[1].parse::<u32>().map_err(|_| bad())?;
    let s = match parts.get(2) {
        Some(s) => s.parse::<f64>().map_err(|_| bad())?,
        None => 0.0,
    };
    if h > 23 || m > 59 || !(0.0..60.0).contains(&s) {
        return Err(bad());
    }
    Ok(f64::from(h) + f64::from(m) / 60.0 + s / 3600.0)
}

/// The sun seen from a place at a moment: degrees.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SunPosition {
    /// Above the horizon (geometric: without refraction).
    pub elevation: f64,
    /// From geographic north towards east, in [0, 360).
    pub azimuth: f64,
}

/// The sun's position on `date` at local clock time `hours` (0 to 24) in the time zone
/// `timezone` hours ahead of UTC, seen from `latitude` (degrees, north positive) and
/// `longitude` (degrees, east positive).
pub fn sun_position(
    date: CivilDate,
    hours: f64,
    timezone: f64,
    latitude: f64,
    longitude: f64,
) -> SunPosition {
    let ut = hours - timezone;
    // Days from J2000.0 (2000-01-01 12:00 UT, Julian date 2451545.0).
    let n = (date.days_since_unix_epoch() - 10_957) as f64 + (ut - 12.0) / 24.0;
    let rad = f64::to_radians;
    // Mean longitude and mean anomaly, then the ecliptic longitude and the obliquity.
    let l = (280.460 + 0.985_647_4 * n).rem_euclid(360.0);
    let g = rad((357.528 + 0.985_600_3 * n).rem_euclid(360.0));
    let lambda = rad(l + 1.915 * g.sin() + 0.020 * (2.0 * g).sin());
    let epsilon = rad(23.439 - 0.000_000_4 * n);
    let right_ascension = (epsilon.cos() * lambda.sin()).atan2(lambda.cos());
    let declination = (epsilon.sin() * lambda.sin()).asin();
    // Greenwich mean sidereal time in hours, the local hour angle.
    let gmst = (6.697_375 + 0.065_709_824_2 * n + ut).rem_euclid(24.0);
    let lmst = gmst + longitude / 15.0;
    let hour_angle = rad(lmst * 15.0) - right_ascension;
    let phi = rad(latitude);
    let sin_el = declination.sin() * phi.sin() + declination.cos() * phi.cos() * hour_angle.cos();
    let elevation = sin_el.clamp(-1.0, 1.0).asin();
    let azimuth = (-declination.cos() * hour_angle.sin())
        .atan2(declination.sin() * phi.cos() - declination.cos() * phi.sin() * hour_angle.cos());
    SunPosition {
        elevation: elevation.to_degrees(),
        azimuth: azimuth.to_degrees().rem_euclid(360.0),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn positions_agree_with_nrel_spa() {
        // (date, local time, UTC offset, latitude, longitude) → SPA's geometric elevation and
        // azimuth (pvlib 0.16.1 `spa_python`, delta_t = 69 s).
        let cases = [
            (
                "2026-06-21",
                "12:00",
                1.0,
                48.8566,
                2.3522,
                62.5579,
                153.1765,
            ),
            ("2026-03-20", "09:30", 0.0, 45.0, 0.0, 33.0633, 130.8122),
            (
                "2026-12-21",
                "15:00",
                10.0,
                -33.8688,
                151.2093,
                48.0574,
                271.7361,
            ),
            (
                "2026-09-01",
                "07:15",
                0.0,
                64.1466,
                -21.9426,
                6.0120,
                83.5127,
            ),
            (
                "2026-06-21",
                "00:00",
                1.0,
                78.2232,
                15.6267,
                11.6584,
                0.1892,
            ),
            (
                "2026-01-15",
                "17:45",
                -5.0,
                40.7128,
                -74.0060,
                -9.7986,
                250.6786,
            ),
            ("2026-07-04", "12:00", 0.0, 0.0, 0.0, 67.1267, 2.6361),
        ];
        for (date, time, tz, lat, lon, el, az) in cases {
            let p = sun_position(
                CivilDate::parse(date).unwrap(),
                parse_time(time).unwrap(),
                tz,
                lat,
                lon,
            );
            let daz = (p.azimuth - az + 540.0).rem_euclid(360.0) - 180.0;
            eprintln!(
                "{date} {time} ({lat}, {lon}): elevation {:.4} (SPA {el}), azimuth {:.4} (SPA {az})",
                p.elevation, p.azimuth
            );
            assert!((p.elevation - el).abs() < 0.02, "{date} {time}: elevation");
            // Near the zenith azimuth is ill-conditioned; all these cases are below 70°.
            assert!(daz.abs() < 0.02, "{date} {time}: azimuth");
        }
    }

    #[test]
    fn the_calendar_and_the_clock_parse_strictly() {
        assert_eq!(
            CivilDate::parse("2024-02-29"),
            Ok(CivilDate {
                year: 2024,
                month: 2,
                day: 29
            })
        );
        assert!(CivilDate::parse("2026-02-29")
            .unwrap_err()
            .contains("28 days"));
        for bad in ["2026-13-01", "26-01-01", "2026/01/01", "2026-01", "x"] {
            assert!(CivilDate::parse(bad).is_err(), "{bad}");
        }
        assert_eq!(parse_time("14:30"), Ok(14.5));
        assert!((parse_time("06:00:36").unwrap() - 6.01).abs() < 1e-12);
        for bad in ["24:00", "12:60", "12", "12:00:60", "noon"] {
            assert!(parse_time(bad).is_err(), "{bad}");
        }
        // Days from the civil calendar across a leap day and the epoch.
        let d = |s| CivilDate::parse(s).unwrap().days_since_unix_epoch();
        assert_eq!(d("1970-01-01"), 0);
        assert_eq!(d("2000-01-01"), 10_957);
        assert_eq!(d("2024-03-01") - d("2024-02-28"), 2);
        assert_eq!(d("1969-12-31"), -1);
    }
}
