//! Reading and writing configuration files.
//!
//! Format (plain text, whitespace separated): first line `N L` (sphere count, cube edge in
//! units of b, `L = 0` for an unbounded fluid), then exactly N lines `x y z` (centres in units
//! of b). Blank lines after the last sphere are ignored. Numbers are written in Rust's shortest
//! round-trip form, so reading a file back gives the same f64 bits.
use std::fmt::Write as _;
use std::path::Path;

use crate::config::Config;
use crate::error::ConfigError;

/// The file text of a configuration.
pub fn format_config(config: &Config) -> String {
    let mut s = String::with_capacity(64 * (config.n() + 1));
    // Display of f64 is the shortest string that parses back to the same bits.
    let _ = writeln!(s, "{} {}", config.n(), config.box_length);
    for p in &config.positions {
        let _ = writeln!(s, "{} {} {}", p[0], p[1], p[2]);
    }
    s
}

/// Writes a configuration file (see the module docs for the format).
pub fn write_config(path: &Path, config: &Config) -> Result<(), ConfigError> {
    std::fs::write(path, format_config(config)).map_err(|source| ConfigError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Reads and validates a configuration file: format, counts, finite numbers, box edge, and no
/// overlaps beyond [`crate::OVERLAP_TOLERANCE`].
pub fn read_config(path: &Path) -> Result<Config, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_config(&text, &path.display().to_string())
}

/// Parses and validates configuration text; `source_name` labels errors.
pub fn parse_config(text: &str, source_name: &str) -> Result<Config, ConfigError> {
    let bad = |line: usize, message: String| ConfigError::Malformed {
        source_name: source_name.to_string(),
        line,
        message,
    };
    let mut lines = text.lines().enumerate().map(|(i, s)| (i + 1, s));
    let (_, header) = lines
        .next()
        .ok_or_else(|| bad(0, "empty file: expected a first line `N L`".into()))?;
    let fields: Vec<&str> = header.split_whitespace().collect();
    if fields.len() != 2 {
        return Err(bad(
            1,
            format!("expected `N L` (sphere count, box edge), found {header:?}"),
        ));
    }
    let n: usize = fields[0].parse().map_err(|_| {
        bad(
            1,
            format!("sphere count {:?} is not a non-negative integer", fields[0]),
        )
    })?;
    if n == 0 {
        return Err(bad(
            1,
            "sphere count is 0: a configuration needs at least one sphere".into(),
        ));
    }
    let l = parse_number(fields[1]).map_err(|m| bad(1, format!("box edge: {m}")))?;
    if l < 0.0 {
        return Err(bad(
            1,
            format!("box edge {l} is negative (use 0 for an unbounded fluid)"),
        ));
    }
    let mut positions = Vec::with_capacity(n);
    for (line_no, line) in lines.by_ref() {
        let fields: Vec<&str> = line.split_whitespace().collect();
        if fields.is_empty() {
            if positions.len() < n {
                return Err(bad(
                    line_no,
                    format!(
                        "blank line where sphere {} of {n} was expected",
                        positions.len() + 1
                    ),
                ));
            }
            continue;
        }
        if positions.len() == n {
            return Err(bad(
                line_no,
                format!("more sphere lines than the N = {n} in the first line"),
            ));
        }
        if fields.len() != 3 {
            return Err(bad(
                line_no,
                format!("expected three coordinates `x y z`, found {line:?}"),
            ));
        }
        let mut p = [0.0; 3];
        for (k, f) in fields.iter().enumerate() {
            p[k] =
                parse_number(f).map_err(|m| bad(line_no, format!("coordinate {}: {m}", k + 1)))?;
        }
        positions.push(p);
    }
    if positions.len() < n {
        return Err(bad(
            0,
            format!(
                "the first line says N = {n} but only {} sphere lines follow",
                positions.len()
            ),
        ));
    }
    let config = Config {
        box_length: l,
        positions,
    };
    config.check(source_name)?;
    Ok(config)
}

fn parse_number(s: &str) -> Result<f64, String> {
    let x: f64 = s.parse().map_err(|_| format!("{s:?} is not a number"))?;
    if !x.is_finite() {
        return Err(format!("{s:?} is not finite"));
    }
    Ok(x)
}
