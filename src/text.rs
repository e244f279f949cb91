//! Numbers as gamenav's outputs print them (CSV fields, `plan.txt`, `--set` echoes).

/// Formats a number the way outputs print it: the shortest text that reads back the same.
pub fn fmt_num(x: f64) -> String {
    format!("{x}")
}
