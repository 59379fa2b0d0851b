//! `trace.csv` (SPEC §9, a public interface): one row per vehicle per simulation step,
//! header `t,id,x,y,heading,speed,length,width` (SI units, radians; id 0 is the ego; x, y the
//! rectangle's centre), then our extra columns `accel,target_lane,status` (the ego's commanded
//! acceleration, the planner's target lane and plan status; the cars' acceleration, the other
//! two empty). Numbers are written in Rust's shortest round-trip form, so a trace is
//! byte-identical for the same scenario and seed on the same build.

use std::fmt::Write as _;

/// The header line (without newline).
pub const HEADER: &str = "t,id,x,y,heading,speed,length,width,accel,target_lane,status";

/// One row.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Row<'a> {
    /// Time \[s\].
    pub t: f64,
    /// Vehicle id (0 = ego).
    pub id: u64,
    /// Rectangle centre x \[m\].
    pub x: f64,
    /// Rectangle centre y \[m\].
    pub y: f64,
    /// Heading \[rad\].
    pub heading: f64,
    /// Speed \[m/s\].
    pub speed: f64,
    /// Length \[m\].
    pub length: f64,
    /// Width \[m\].
    pub width: f64,
    /// Acceleration \[m/s²\].
    pub accel: f64,
    /// The planner's target lane (ego rows).
    pub target_lane: Option<usize>,
    /// The plan's status (ego rows).
    pub status: Option<&'a str>,
}

impl Row<'_> {
    /// The row of traffic car `c` at time `t` (no target lane or status: those are the ego's).
    pub fn traffic(t: f64, c: &crate::sim::traffic::Car) -> Self {
        Row {
            t,
            id: c.id,
            x: c.x,
            y: c.y,
            heading: c.heading(),
            speed: c.speed,
            length: c.length,
            width: c.width,
            accel: c.accel,
            target_lane: None,
            status: None,
        }
    }
}

/// A trace kept in memory and written atomically at the end.
#[derive(Debug, Clone, Default)]
pub struct Trace {
    text: String,
    rows: usize,
}

impl Trace {
    /// An empty trace with its header.
    pub fn new() -> Self {
        let mut text = String::with_capacity(1 << 20);
        text.push_str(HEADER);
        text.push('\n');
        Self { text, rows: 0 }
    }

    /// Appends one row.
    pub fn push(&mut self, r: &Row<'_>) {
        // Times are multiples of the step: print them rounded to the microsecond so that
        // accumulated steps read cleanly.
        let t = (r.t * 1e6).round() / 1e6;
        let _ = write!(
            self.text,
            "{t},{},{},{},{},{},{},{},{},",
            r.id, r.x, r.y, r.heading, r.speed, r.length, r.width, r.accel
        );
        if let Some(l) = r.target_lane {
            let _ = write!(self.text, "{l}");
        }
        self.text.push(',');
        if let Some(s) = r.status {
            self.text.push_str(s);
        }
        self.text.push('\n');
        self.rows += 1;
    }

    /// Rows so far.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// The CSV text.
    pub fn as_str(&self) -> &str {
        &self.text
    }

    /// Writes the file atomically.
    pub fn write(&self, path: &std::path::Path) -> std::io::Result<()> {
        crate::io::write_atomic(path, self.text.as_bytes())
    }
}

/// One parsed row of a trace (the SPEC §9 columns).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TraceRecord {
    /// Time \[s\].
    pub t: f64,
    /// Vehicle id.
    pub id: u64,
    /// Centre x.
    pub x: f64,
    /// Centre y.
    pub y: f64,
    /// Heading.
    pub heading: f64,
    /// Speed.
    pub speed: f64,
    /// Length.
    pub length: f64,
    /// Width.
    pub width: f64,
}

/// A trace [`parse`] cannot read; each names the line (and column).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TraceError {
    /// No header line.
    #[error("empty trace")]
    Empty,
    /// The header does not start with SPEC §9's columns.
    #[error("unexpected header {0:?}")]
    Header(String),
    /// A line with fewer than the eight SPEC §9 columns.
    #[error("line {line}: {columns} columns")]
    Columns {
        /// Line number (1 is the header).
        line: usize,
        /// Columns found.
        columns: usize,
    },
    /// A value that is not a number.
    #[error("line {line}, column {column}: {message}")]
    Value {
        /// Line number (1 is the header).
        line: usize,
        /// Column number, from 1.
        column: usize,
        /// The parser's complaint.
        message: String,
    },
}

/// Reads the SPEC §9 columns of a trace (extra columns are ignored); errors name the line.
pub fn parse(text: &str) -> Result<Vec<TraceRecord>, TraceError> {
    let mut lines = text.lines();
    let header = lines.next().ok_or(TraceError::Empty)?;
    if !header.starts_with("t,id,x,y,heading,speed,length,width") {
        return Err(TraceError::Header(header.to_string()));
    }
    let mut out = Vec::new();
    for (i, line) in lines.enumerate() {
        let f: Vec<&str> = line.split(',').collect();
        if f.len() < 8 {
            return Err(TraceError::Columns {
                line: i + 2,
                columns: f.len(),
            });
        }
        let value = |column: usize, e: &dyn std::fmt::Display| TraceError::Value {
            line: i + 2,
            column,
            message: e.to_string(),
        };
        let num = |k: usize| f[k].parse::<f64>().map_err(|e| value(k + 1, &e));
        out.push(TraceRecord {
            t: num(0)?,
            id: f[1].parse().map_err(|e| value(2, &e))?,
            x: num(2)?,
            y: num(3)?,
            heading: num(4)?,
            speed: num(5)?,
            length: num(6)?,
            width: num(7)?,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_read_back_exactly() {
        let mut tr = Trace::new();
        let row = Row {
            t: 0.30000000000000004,
            id: 0,
            x: 1.0 / 3.0,
            y: 2.0,
            heading: -0.001,
            speed: 29.999999999,
            length: 4.8,
            width: 1.875,
            accel: -0.5,
            target_lane: Some(1),
            status: Some("optimal"),
        };
        tr.push(&row);
        tr.push(&Row {
            id: 7,
            target_lane: None,
            status: None,
            ..row
        });
        let text = tr.as_str();
        assert!(text.starts_with("t,id,x,y,heading,speed,length,width,"));
        assert!(text.lines().nth(1).unwrap().starts_with("0.3,0,"));
        assert!(text.lines().nth(2).unwrap().ends_with(",-0.5,,"));
        let back = parse(text).unwrap();
        assert_eq!(back.len(), 2);
        assert_eq!(back[0].x, 1.0 / 3.0);
        assert_eq!(back[1].id, 7);
        assert_eq!(back[0].speed, 29.999999999);
        assert!(parse("t,id\n").is_err());
        assert!(parse(&format!("{HEADER}\n1,2,3\n"))
            .unwrap_err()
            .to_string()
            .contains("line 2"));
    }
}
