//! How wide a line may be: `COLUMNS` if set, else the terminal's width, else 80 (issue 16: every
//! line fits the terminal). Long free text (paths, real-time settings) wraps at spaces with an
//! indent; tables are laid out to fit 80 columns in the first place.

use std::io::IsTerminal;

/// The width to fit free-form output (`inspect`, `sim`) to: `COLUMNS`, or the terminal's when
/// stdout is one; None when piped without `COLUMNS` (a script reads whole lines).
pub fn terminal_columns() -> Option<usize> {
    let env_set = std::env::var("COLUMNS")
        .ok()
        .and_then(|v| v.trim().parse::<usize>().ok())
        .is_some_and(|c| c >= 20);
    (env_set || std::io::stdout().is_terminal()).then(columns)
}

/// `text` with each line longer than the terminal continued under its indent or its value
/// column (as [`wrap_help`]); unchanged when piped without `COLUMNS`.
pub fn fit_to_terminal(text: &str) -> String {
    match terminal_columns() {
        Some(w) => wrap_help(text, w),
        None => text.to_string(),
    }
}

/// Width for output to stdout.
pub fn columns() -> usize {
    columns_of(libc::STDOUT_FILENO)
}

/// A message for stderr: wrapped to the terminal when stderr is one, else one line (a script or
/// a test reads it whole).
pub fn err_wrap(head: &str, text: &str) -> String {
    if std::io::stderr().is_terminal() {
        wrap(head, text, columns_of(libc::STDERR_FILENO), 2)
    } else {
        format!("{head}{text}\n")
    }
}

fn columns_of(fd: i32) -> usize {
    if let Some(c) = std::env::var("COLUMNS")
        .ok()
        .and_then(|v| v.trim().parse::<usize>().ok())
        .filter(|&c| c >= 20)
    {
        return c;
    }
    // SAFETY: TIOCGWINSZ fills a winsize for a terminal descriptor; nothing else is touched.
    let mut ws: libc::winsize = unsafe { std::mem::zeroed() };
    let ok = unsafe { libc::ioctl(fd, libc::TIOCGWINSZ, &mut ws) } == 0;
    if ok && ws.ws_col >= 20 {
        usize::from(ws.ws_col)
    } else {
        80
    }
}

/// Characters as a terminal shows them (every char one column: the output is ASCII plus µ, ², …).
pub fn width_of(s: &str) -> usize {
    s.chars().count()
}

/// `head` then `text`, broken at spaces into lines of at most `width` characters; continuation
/// lines are indented by `indent` spaces. A single word longer than a line stays whole.
pub fn wrap(head: &str, text: &str, width: usize, indent: usize) -> String {
    let mut out = String::new();
    let mut line = head.to_string();
    let mut line_has_word = false;
    for word in text.split(' ').filter(|w| !w.is_empty()) {
        let need = width_of(&line) + usize::from(line_has_word) + width_of(word);
        if line_has_word && need > width {
            out += &line;
            out.push('\n');
            line = " ".repeat(indent);
            line_has_word = false;
        }
        if line_has_word {
            line.push(' ');
        }
        line += word;
        line_has_word = true;
    }
    out += &line;
    out.push('\n');
    out
}

/// clap's help (or error) text with every line cut to `width` columns: a long option or subcommand
/// line continues under its description, any other line under its own indent. clap itself only
/// wraps with its `wrap_help` feature, which needs a terminal-size dependency; this does the same
/// for every command at once.
pub fn wrap_help(text: &str, width: usize) -> String {
    let mut out = String::new();
    for line in text.lines() {
        if width_of(line) <= width {
            out += line;
            out.push('\n');
            continue;
        }
        let chars: Vec<char> = line.chars().collect();
        let lead = chars.iter().take_while(|c| **c == ' ').count();
        // "  --flag <X>  description": the description starts after the first run of 2+ spaces.
        let mut hang = lead;
        let mut i = lead;
        while i + 2 < chars.len() {
            if chars[i] == ' ' && chars[i + 1] == ' ' {
                let mut k = i;
                while k < chars.len() && chars[k] == ' ' {
                    k += 1;
                }
                hang = k;
                break;
            }
            i += 1;
        }
        if hang >= width / 2 {
            hang = lead + 4;
        }
        let head: String = chars[..hang.min(chars.len())].iter().collect();
        let rest: String = chars[hang.min(chars.len())..].iter().collect();
        out += &wrap(&head, &rest, width, hang);
    }
    out
}

/// Clear the screen and home the cursor (only when stdout is a terminal).
pub fn clear_screen() -> &'static str {
    if std::io::stdout().is_terminal() {
        "\x1b[H\x1b[2J"
    } else {
        ""
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn help_lines_continue_under_their_description() {
        let long = format!("      --clock <CLOCK>  {}", "word ".repeat(30));
        let w = wrap_help(&format!("Usage: x\n{long}\n"), 80);
        let lines: Vec<&str> = w.lines().collect();
        assert_eq!(lines[0], "Usage: x");
        assert!(lines.len() > 2);
        for l in &lines[2..] {
            assert!(
                l.starts_with(&" ".repeat(23)) && !l.starts_with(&" ".repeat(24)),
                "{l:?}"
            );
        }
        assert!(lines.iter().all(|l| width_of(l) <= 80), "{w}");
        let plain = format!("    {}", "text ".repeat(40));
        for l in wrap_help(&plain, 60).lines() {
            assert!(width_of(l) <= 60 && l.starts_with("    "), "{l:?}");
        }
    }

    #[test]
    fn wrap_breaks_at_spaces_and_indents() {
        let w = wrap(
            "rt: ",
            "SCHED_FIFO 80 on CPU 1, memory locked, timer slack 1 ns",
            24,
            4,
        );
        for l in w.lines() {
            assert!(width_of(l) <= 24, "{l:?}");
        }
        assert!(w.starts_with("rt: SCHED_FIFO 80 on"), "{w}");
        assert!(w.lines().nth(1).unwrap().starts_with("    "), "{w}");
        assert_eq!(wrap("log: ", "/a/b", 80, 2), "log: /a/b\n");
        // A word longer than the line stays whole on its own line.
        let long = "x".repeat(30);
        assert_eq!(wrap("p: ", &long, 10, 2), format!("p: {long}\n"));
    }
}
