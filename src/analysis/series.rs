//! Sampled time series: validation, the running (prefix) trapezoid integral shared by the filter and
//! eq. (11), and readers for the plain-text files of `fvp ci`.

use super::AnalysisError;

/// A sampled series: strictly increasing times `t` (s) and the values `p` at those times.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct Series {
    /// Sample times (s), strictly increasing.
    pub t: Vec<f64>,
    /// Values at the sample times (for pressure: Pa).
    pub p: Vec<f64>,
}

/// Checks that `t` and `p` have the same length, hold only finite numbers and that `t` increases
/// strictly. Used by every function that takes a series.
pub fn check_series(t: &[f64], p: &[f64]) -> Result<(), AnalysisError> {
    if t.len() != p.len() {
        return Err(AnalysisError::LengthMismatch {
            t: t.len(),
            p: p.len(),
        });
    }
    check_finite("time", t)?;
    check_finite("value", p)?;
    for i in 1..t.len() {
        if t[i] <= t[i - 1] {
            return Err(AnalysisError::NonMonotonicTime {
                index: i,
                previous: t[i - 1],
                value: t[i],
            });
        }
    }
    Ok(())
}

/// Checks that every element of `x` is finite; the error names `what` and the index.
pub fn check_finite(what: &'static str, x: &[f64]) -> Result<(), AnalysisError> {
    match x.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(AnalysisError::NonFinite {
            what,
            index,
            value: x[index],
        }),
        None => Ok(()),
    }
}

/// The running integral of the piecewise-linear interpolant of a series (trapezoid rule), so that the
/// integral over any [a, b] inside the data costs O(1) once the segment holding each end is known.
///
/// Values are integrated relative to `offset` (the series mean) to keep the prefix sums small and the
/// differences of nearby prefix values accurate; `integral` adds the offset back.
pub(crate) struct RunningIntegral<'a> {
    t: &'a [f64],
    p: &'a [f64],
    offset: f64,
    /// `cum[k]` = integral of (p - offset) from t[0] to t[k].
    cum: Vec<f64>,
}

impl<'a> RunningIntegral<'a> {
    /// Builds the prefix integral in O(n). The series must have passed [`check_series`] and hold at
    /// least one sample.
    pub(crate) fn new(t: &'a [f64], p: &'a [f64]) -> Self {
        let offset = p.iter().sum::<f64>() / p.len().max(1) as f64;
        let mut cum = Vec::with_capacity(t.len());
        let mut acc = 0.0;
        cum.push(0.0);
        for k in 1..t.len() {
            acc += 0.5 * (t[k] - t[k - 1]) * ((p[k] - offset) + (p[k - 1] - offset));
            cum.push(acc);
        }
        RunningIntegral { t, p, offset, cum }
    }

    /// Moves `k` so that t[k] <= x < t[k+1] (or k = n-2 at the last sample), starting from the given
    /// `k`: amortised O(1) when successive `x` increase, as in the two-pointer sweeps of the filter.
    pub(crate) fn locate(&self, x: f64, mut k: usize) -> usize {
        let last_segment = self.t.len().saturating_sub(2);
        k = k.min(last_segment);
        while k < last_segment && self.t[k + 1] <= x {
            k += 1;
        }
        while k > 0 && self.t[k] > x {
            k -= 1;
        }
        k
    }

    /// The integral of (p - offset) from t[0] to x, with x in segment `k` (see [`Self::locate`]):
    /// the prefix value plus the trapezoid from t[k] to x under the linear interpolant.
    pub(crate) fn primitive(&self, x: f64, k: usize) -> f64 {
        if self.t.len() < 2 {
            return 0.0;
        }
        let (t0, t1) = (self.t[k], self.t[k + 1]);
        let (p0, p1) = (self.p[k] - self.offset, self.p[k + 1] - self.offset);
        let px = p0 + (p1 - p0) * (x - t0) / (t1 - t0);
        self.cum[k] + 0.5 * (x - t0) * (p0 + px)
    }

    /// The integral of p over [a, b] given the segments holding a and b.
    pub(crate) fn integral(&self, a: f64, ka: usize, b: f64, kb: usize) -> f64 {
        self.primitive(b, kb) - self.primitive(a, ka) + self.offset * (b - a)
    }
}

/// Splits a data line into numbers: fields separated by whitespace and/or commas (and semicolons).
fn fields(line: &str) -> impl Iterator<Item = &str> {
    line.split(|c: char| c.is_whitespace() || c == ',' || c == ';')
        .filter(|s| !s.is_empty())
}

/// Strips a `#` comment and surrounding blanks; `None` for a line with nothing left.
fn content(line: &str) -> Option<&str> {
    let s = match line.find('#') {
        Some(i) => &line[..i],
        None => line,
    };
    let s = s.trim();
    (!s.is_empty()).then_some(s)
}

fn parse_number(field: &str, line: usize) -> Result<f64, AnalysisError> {
    let v: f64 = field.parse().map_err(|_| AnalysisError::Parse {
        line,
        message: format!("{field:?} is not a number"),
    })?;
    if !v.is_finite() {
        return Err(AnalysisError::Parse {
            line,
            message: format!("{field:?} is not a finite number"),
        });
    }
    Ok(v)
}

/// Reads a two-column time series (t in s, then the value): fields separated by whitespace or commas,
/// `#` starts a comment, blank lines are skipped, and a first non-comment line with no numeric field is
/// taken as a column header. Times must increase strictly (checked by [`check_series`]).
pub fn read_series(text: &str) -> Result<Series, AnalysisError> {
    let mut cols = parse_table(text, 2, "a time series", |found| {
        format!(
            "expected two columns (time, value), found {found}; separate them by blanks or a comma"
        )
    })?
    .into_iter();
    let (t, p) = (
        cols.next().unwrap_or_default(),
        cols.next().unwrap_or_default(),
    );
    Ok(Series { t, p })
}

/// Reads a table of `columns` numeric columns (the first is time, strictly increasing) in the format of
/// [`read_series`].
pub fn read_columns(text: &str, columns: usize) -> Result<Vec<Vec<f64>>, AnalysisError> {
    parse_table(text, columns, "a table", |found| {
        format!("expected {columns} columns, found {found}")
    })
}

/// The one reader behind [`read_series`] and [`read_columns`]: `columns` numbers per data line, the
/// first column strictly increasing and every column finite; `mismatch` words the error for a line with
/// another number of fields.
fn parse_table(
    text: &str,
    columns: usize,
    what: &'static str,
    mismatch: impl Fn(usize) -> String,
) -> Result<Vec<Vec<f64>>, AnalysisError> {
    let mut out = vec![Vec::new(); columns];
    let mut seen_content = false;
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let Some(c) = content(raw) else { continue };
        let f: Vec<&str> = fields(c).collect();
        let header = !seen_content && f.iter().all(|x| x.parse::<f64>().is_err());
        seen_content = true;
        if header {
            continue;
        }
        if f.len() != columns {
            return Err(AnalysisError::Parse {
                line,
                message: mismatch(f.len()),
            });
        }
        for (col, field) in out.iter_mut().zip(&f) {
            col.push(parse_number(field, line)?);
        }
    }
    if out[0].len() < 2 {
        return Err(AnalysisError::TooFewSamples {
            what,
            needed: 2,
            got: out[0].len(),
        });
    }
    for col in &out[1..] {
        check_series(&out[0], col)?;
    }
    Ok(out)
}

/// Reads one value per line (`#` comments and blank lines skipped; several values on a line separated
/// by blanks or commas are also accepted).
pub fn read_values(text: &str) -> Result<Vec<f64>, AnalysisError> {
    let mut v = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        if let Some(c) = content(raw) {
            for f in fields(c) {
                v.push(parse_number(f, i + 1)?);
            }
        }
    }
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn series_reader_accepts_header_comments_commas_and_blanks() {
        let s = read_series("# trial 3\ntime,pressure\n0.0, 1.5\n\n0.1\t2.5 # peak\n0.2 3.0\n")
            .unwrap();
        assert_eq!(s.t, vec![0.0, 0.1, 0.2]);
        assert_eq!(s.p, vec![1.5, 2.5, 3.0]);
    }

    #[test]
    fn series_reader_names_the_bad_line() {
        let e = read_series("0 1\n0.1 x\n").unwrap_err();
        assert_eq!(
            e,
            AnalysisError::Parse {
                line: 2,
                message: "\"x\" is not a number".into()
            }
        );
        let e = read_series("0 1\n0.1 2 3\n").unwrap_err();
        assert!(
            e.to_string().contains("line 2: expected two columns"),
            "{e}"
        );
        let e = read_series("0 1\n0 2\n").unwrap_err();
        assert!(
            matches!(e, AnalysisError::NonMonotonicTime { index: 1, .. }),
            "{e}"
        );
    }

    #[test]
    fn values_reader_reads_one_per_line() {
        assert_eq!(
            read_values("1\n# c\n2.5\n\n-3e-1\n").unwrap(),
            vec![1.0, 2.5, -0.3]
        );
        assert!(read_values("1\nnan\n")
            .unwrap_err()
            .to_string()
            .contains("line 2"));
    }

    #[test]
    fn check_series_rejects_bad_input() {
        assert!(matches!(
            check_series(&[0.0, 1.0], &[1.0]),
            Err(AnalysisError::LengthMismatch { t: 2, p: 1 })
        ));
        assert!(matches!(
            check_series(&[0.0, 1.0], &[1.0, f64::NAN]),
            Err(AnalysisError::NonFinite {
                what: "value",
                index: 1,
                ..
            })
        ));
        assert!(matches!(
            check_series(&[0.0, 2.0, 1.0], &[1.0; 3]),
            Err(AnalysisError::NonMonotonicTime { index: 2, .. })
        ));
    }
}
