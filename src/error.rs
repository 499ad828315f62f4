//! Errors: what went wrong, where, and what to do.
//!
//! Every error a user can cause carries the file it came from; errors in a scene file also carry
//! the line and column and render as a caret diagnostic (ariadne) with the source line. Imports:
//! std, ron, ariadne and strsim only, so every stage below can use it.

use std::fmt;
use std::ops::Range;
use std::path::{Path, PathBuf};

/// A located problem in a text file (a scene or a mesh), ready to be shown to the user.
#[derive(Debug, Clone, PartialEq)]
pub struct Diagnostic {
    /// The file the problem is in.
    pub path: PathBuf,
    /// 1-based line of the start of the span.
    pub line: usize,
    /// 1-based column (in characters) of the start of the span.
    pub column: usize,
    /// Byte range of the offending text in `source`.
    pub span: Range<usize>,
    /// What went wrong, in one sentence.
    pub message: String,
    /// A short label shown under the caret, e.g. "expected a value in [0, 1]".
    pub label: String,
    /// What to do about it, if we know.
    pub help: Option<String>,
    /// The whole file text (kept so the diagnostic can show the line).
    pub source: String,
    /// For a file named by `include`: where it is included from, innermost first, each as
    /// `file:line:column`. Empty for the scene file itself.
    pub included_from: Vec<String>,
}

impl Diagnostic {
    /// A diagnostic at a byte range of `source`.
    pub fn at_bytes(
        path: &Path,
        source: &str,
        span: Range<usize>,
        message: impl Into<String>,
        label: impl Into<String>,
    ) -> Diagnostic {
        // Spans from parsers may end inside a multi-byte character (`é`, `½`): widen them to
        // whole characters, as every slice of `source` (ours and ariadne's) needs.
        let mut start = span.start.min(source.len());
        while !source.is_char_boundary(start) {
            start -= 1;
        }
        let mut end = span.end.clamp(start, source.len());
        while !source.is_char_boundary(end) {
            end += 1;
        }
        let (line, column) = line_column(source, start);
        Diagnostic {
            path: path.to_path_buf(),
            line,
            column,
            span: start..end,
            message: message.into(),
            label: label.into(),
            help: None,
            source: source.to_owned(),
            included_from: Vec::new(),
        }
    }

    /// A diagnostic at 1-based (line, column in chars) positions, as ron reports them.
    pub fn at_position(
        path: &Path,
        source: &str,
        start: (usize, usize),
        end: (usize, usize),
        message: impl Into<String>,
        label: impl Into<String>,
    ) -> Diagnostic {
        let a = byte_offset(source, start.0, start.1);
        let mut b = byte_offset(source, end.0, end.1);
        if b <= a {
            // Point at one character at least, so the caret is visible.
            b = source[a..].chars().next().map_or(a, |c| a + c.len_utf8());
        }
        Diagnostic::at_bytes(path, source, a..b, message, label)
    }

    /// Adds the "what to do" line.
    #[must_use]
    pub fn with_help(mut self, help: impl Into<String>) -> Diagnostic {
        self.help = Some(help.into());
        self
    }

    /// Adds the include chain of the file the diagnostic is in.
    #[must_use]
    pub fn with_included_from(mut self, chain: Vec<String>) -> Diagnostic {
        self.included_from = chain;
        self
    }

    /// `, included from a.ron:2:14, included from scene.ron:3:5`, or empty.
    fn chain(&self) -> String {
        self.included_from
            .iter()
            .map(|at| format!(", included from {at}"))
            .collect()
    }

    /// Renders the diagnostic with the source line and a caret, without colour.
    pub fn render(&self) -> String {
        use ariadne::{Config, IndexType, Label, Report, ReportKind, Source};
        if self.spans_a_long_line() {
            return self.render_excerpt();
        }
        let id = self.path.display().to_string();
        let mut report = Report::build(ReportKind::Error, (id.clone(), self.span.clone()))
            .with_config(
                Config::default()
                    .with_color(false)
                    .with_index_type(IndexType::Byte),
            )
            .with_message(&self.message)
            .with_label(Label::new((id.clone(), self.span.clone())).with_message(&self.label));
        if let Some(help) = &self.help {
            report = report.with_help(help);
        }
        if !self.included_from.is_empty() {
            report = report.with_note(format!(
                "{}:{}:{}{}",
                self.path.display(),
                self.line,
                self.column,
                self.chain()
            ));
        }
        let mut out = Vec::new();
        let written = report
            .finish()
            .write((id.clone(), Source::from(self.source.as_str())), &mut out);
        let body = match written {
            Ok(()) => String::from_utf8_lossy(&out).into_owned(),
            Err(_) => String::new(),
        };
        // ariadne's header names file:line:column, so editors and terminals can jump to it.
        body
    }
}

impl Diagnostic {
    /// The text of the lines the span touches.
    fn span_lines(&self) -> &str {
        let first = self.source[..self.span.start]
            .rfind('\n')
            .map_or(0, |i| i + 1);
        let last = self.source[self.span.end..]
            .find('\n')
            .map_or(self.source.len(), |i| self.span.end + i);
        &self.source[first..last]
    }

    /// Whether echoing the span's lines whole would flood the terminal (a file of NUL bytes
    /// is one 16 MB line), or the span covers many lines.
    fn spans_a_long_line(&self) -> bool {
        let lines = self.span_lines();
        lines.len() > MAX_ECHOED_LINE || lines.matches('\n').count() > MAX_ECHOED_LINES
    }

    /// The diagnostic with a short excerpt of the line around its start, in the layout of
    /// ariadne's reports: control characters are shown as `�`, and the excerpt is cut to
    /// [`MAX_ECHOED_LINE`] characters, marked `…` where cut.
    fn render_excerpt(&self) -> String {
        let line_start = self.source[..self.span.start]
            .rfind('\n')
            .map_or(0, |i| i + 1);
        let line_end = self.source[self.span.start..]
            .find('\n')
            .map_or(self.source.len(), |i| self.span.start + i);
        let line = &self.source[line_start..line_end];
        let caret = self.source[line_start..self.span.start].chars().count();
        let half = MAX_ECHOED_LINE / 2;
        let skip = caret.saturating_sub(half);
        let shown: String = line
            .chars()
            .skip(skip)
            .take(MAX_ECHOED_LINE)
            .map(|c| {
                if c.is_control() && c != '\t' {
                    '\u{fffd}'
                } else {
                    c
                }
            })
            .collect();
        let cut_before = if skip > 0 { "…" } else { "" };
        let cut_after = if line.chars().count() > skip + MAX_ECHOED_LINE {
            "…"
        } else {
            ""
        };
        let number = self.line.to_string();
        let pad = " ".repeat(number.len());
        let mut out = format!(
            "Error: {}\n{pad} ╭─[ {}:{}:{} ]\n{pad} │\n{number} │ {cut_before}{shown}{cut_after}\n{pad} │ {}^ {}\n",
            self.message,
            self.path.display(),
            self.line,
            self.column,
            " ".repeat(caret - skip + cut_before.chars().count()),
            self.label
        );
        if let Some(help) = &self.help {
            out += &format!("{pad} │\n{pad} │ Help: {help}\n");
        }
        out += &format!("{}╯\n", "─".repeat(pad.len() + 1));
        out
    }
}

/// The longest source line a diagnostic echoes whole (bytes); longer lines are cut around the
/// error.
pub const MAX_ECHOED_LINE: usize = 160;
/// The most lines a diagnostic's span may cover before only its first line is echoed.
const MAX_ECHOED_LINES: usize = 40;

impl fmt::Display for Diagnostic {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}:{}:{}{}: {}",
            self.path.display(),
            self.line,
            self.column,
            self.chain(),
            self.message
        )
    }
}

/// 1-based line and char column of a byte offset.
pub fn line_column(source: &str, offset: usize) -> (usize, usize) {
    let before = &source[..offset.min(source.len())];
    let line = before.matches('\n').count() + 1;
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    (line, before[line_start..].chars().count() + 1)
}

/// Byte offset of a 1-based (line, char column) position; clamps to the text.
pub fn byte_offset(source: &str, line: usize, column: usize) -> usize {
    let mut offset = 0;
    for (i, text) in source.split_inclusive('\n').enumerate() {
        if i + 1 == line {
            return offset
                + text
                    .char_indices()
                    .nth(column.saturating_sub(1))
                    .map_or(text.trim_end_matches('\n').len(), |(b, _)| b);
        }
        offset += text.len();
    }
    source.len()
}

/// Reads a whole input file as bytes, refusing what is not a regular file (a FIFO would block
/// forever, `/dev/zero` never ends) and files over `max_bytes`, both before reading. `what`
/// names the file in messages ("scene file", "MTL file", ...).
pub fn read_input_file(path: &Path, what: &str, max_bytes: u64) -> Result<Vec<u8>> {
    use std::io::Read;
    let file_error = |message: String| Error::File {
        path: path.to_path_buf(),
        message,
    };
    let io_error = |e: std::io::Error| file_error(format!("cannot read the {what}: {e}"));
    // Look before opening: opening a FIFO blocks until something writes to it.
    let regular = |meta: &std::fs::Metadata| meta.is_file();
    let not_regular = || {
        file_error(format!(
            "the {what} is not a regular file (a folder, device or FIFO cannot be read as one)"
        ))
    };
    if !regular(&std::fs::metadata(path).map_err(io_error)?) {
        return Err(not_regular());
    }
    let file = std::fs::File::open(path).map_err(io_error)?;
    let meta = file.metadata().map_err(io_error)?;
    if !regular(&meta) {
        return Err(not_regular());
    }
    if meta.len() > max_bytes {
        return Err(file_error(format!(
            "the {what} is {} bytes, more than the {max_bytes} bytes feny reads",
            meta.len()
        )));
    }
    // The file may grow while we read: read at most one byte past the cap to notice.
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    file.take(max_bytes + 1)
        .read_to_end(&mut bytes)
        .map_err(io_error)?;
    if bytes.len() as u64 > max_bytes {
        return Err(file_error(format!(
            "the {what} grew past the {max_bytes} bytes feny reads while it was read"
        )));
    }
    Ok(bytes)
}

/// Bytes as UTF-8 text; invalid UTF-8 is a located error at the first invalid byte.
pub fn utf8_text(path: &Path, bytes: Vec<u8>, what: &str) -> Result<String> {
    match String::from_utf8(bytes) {
        Ok(text) => Ok(text),
        Err(e) => {
            let at = e.utf8_error().valid_up_to();
            let bad = e.as_bytes()[at];
            // The valid prefix is unchanged by the lossy conversion, so `at` stays valid.
            let shown = String::from_utf8_lossy(e.as_bytes()).into_owned();
            Err(Diagnostic::at_bytes(
                path,
                &shown,
                at..at + 1,
                format!("the {what} is not UTF-8 text: byte 0x{bad:02x} at offset {at}"),
                "not UTF-8",
            )
            .with_help("save the file as UTF-8")
            .into())
        }
    }
}

/// Everything that can go wrong in feny, by stage.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A problem in a scene or mesh file, with its location.
    #[error("{0}")]
    Located(Box<Diagnostic>),
    /// A file could not be read or written.
    #[error("{path}: {action}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What we were doing ("cannot read the scene file", ...).
        action: &'static str,
        /// The operating system's reason.
        source: std::io::Error,
    },
    /// A problem with a file as a whole (no single location), e.g. a missing camera.
    #[error("{path}: {message}")]
    File {
        /// The file.
        path: PathBuf,
        /// What is wrong and what to do.
        message: String,
    },
    /// A bad command-line value or combination.
    #[error("{0}")]
    Usage(String),
}

impl Error {
    /// The full text to print for this error: caret diagnostics for located errors.
    pub fn report(&self) -> String {
        match self {
            Error::Located(d) => d.render(),
            other => format!("error: {other}\n"),
        }
    }

    /// Wraps an I/O error with the file and what we were doing.
    pub fn io(path: &Path, action: &'static str, source: std::io::Error) -> Error {
        Error::Io {
            path: path.to_path_buf(),
            action,
            source,
        }
    }
}

impl From<Diagnostic> for Error {
    fn from(d: Diagnostic) -> Error {
        Error::Located(Box::new(d))
    }
}

/// The result type of feny's library functions.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// The closest of `candidates` to `word` by edit distance, if it is close enough to be a likely
/// typo (at most a third of the word's length, and at least one edit allowed). The distance is
/// the optimal string alignment one (Levenshtein plus adjacent transpositions, so `rde` is one
/// edit from `red`), compared case-insensitively.
pub fn nearest<'a>(word: &str, candidates: impl IntoIterator<Item = &'a str>) -> Option<&'a str> {
    let limit = (word.chars().count() / 3).max(1);
    candidates
        .into_iter()
        .map(|c| {
            (
                strsim::osa_distance(&word.to_lowercase(), &c.to_lowercase()),
                c,
            )
        })
        .filter(|(d, _)| *d <= limit)
        .min_by_key(|(d, _)| *d)
        .map(|(_, c)| c)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn positions_round_trip_with_multibyte_text() {
        let src = "ab\né x\nlast";
        let off = byte_offset(src, 2, 3);
        assert_eq!(&src[off..off + 1], "x");
        assert_eq!(line_column(src, off), (2, 3));
    }

    #[test]
    fn nearest_name_suggests_typos_only() {
        let names = ["shininess", "specular", "diffuse"];
        assert_eq!(nearest("shinyness", names), Some("shininess"));
        assert_eq!(nearest("difuse", names), Some("diffuse"));
        assert_eq!(nearest("radius", names), None);
        assert_eq!(nearest("rde", ["red", "gold"]), Some("red"));
    }

    #[test]
    fn rendered_diagnostic_names_file_line_and_shows_caret() {
        let src = "(\n  width: -3,\n)";
        let d = Diagnostic::at_position(Path::new("s.ron"), src, (2, 10), (2, 12), "bad", "here");
        let text = d.render();
        assert!(text.contains("s.ron:2:10"), "{text}");
        assert!(text.contains("bad"), "{text}");
        assert!(text.contains("width: -3"), "{text}");
        assert!(text.contains("here"), "{text}");
    }
}
