//! Source spans and the error messages that point at them.

use std::fmt;

/// A byte range `start..end` of the source text.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub struct Span {
    /// First byte.
    pub start: usize,
    /// One past the last byte.
    pub end: usize,
}

impl Span {
    /// The span `start..end`.
    pub fn new(start: usize, end: usize) -> Self {
        Span { start, end }
    }

    /// The smallest span covering both.
    pub fn to(self, other: Span) -> Span {
        Span::new(self.start.min(other.start), self.end.max(other.end))
    }
}

/// An error found in a source text, before it is tied to a file name.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{message}")]
pub struct Diagnostic {
    /// What is wrong, in one line.
    pub message: String,
    /// Where.
    pub span: Span,
}

impl Diagnostic {
    /// A diagnostic at `span`.
    pub fn new(span: Span, message: impl Into<String>) -> Self {
        Diagnostic {
            message: message.into(),
            span,
        }
    }

    /// Ties the diagnostic to its file, computing line and column.
    pub fn locate(&self, file: &str, source: &str) -> SourceError {
        let loc = Location::of(source, self.span.start);
        SourceError {
            file: file.to_string(),
            line: loc.line,
            column: loc.column,
            line_text: loc.text.to_string(),
            caret_len: {
                // The characters starting within the span (it may end inside one).
                let len = self.span.end.saturating_sub(self.span.start);
                loc.text[loc.byte_in_line..]
                    .char_indices()
                    .take_while(|&(i, _)| i < len)
                    .count()
                    .max(1)
            },
            message: self.message.clone(),
        }
    }
}

/// The text of a source file read as `bytes`, without the byte-order mark
/// some editors write first; not UTF-8 text is an error at the first byte
/// that is not.
pub fn decode_source(file: &str, bytes: Vec<u8>) -> Result<String, SourceError> {
    match String::from_utf8(bytes) {
        Ok(mut text) => {
            if text.starts_with('\u{feff}') {
                text.drain(..'\u{feff}'.len_utf8());
            }
            Ok(text)
        }
        Err(e) => {
            let at = e.utf8_error().valid_up_to();
            let shown = String::from_utf8_lossy(e.as_bytes());
            Err(Diagnostic::new(Span::new(at, at + 1), "not UTF-8 text").locate(file, &shown))
        }
    }
}

/// Whether `b` ends a line: `\n`, or a `\r` not followed by `\n` (old Mac
/// files); of `\r\n`, the `\n`.
fn ends_line(source: &[u8], i: usize) -> bool {
    source[i] == b'\n' || (source[i] == b'\r' && source.get(i + 1) != Some(&b'\n'))
}

/// Line, column and text of the line holding a byte offset.
struct Location<'a> {
    line: usize,
    column: usize,
    byte_in_line: usize,
    text: &'a str,
}

impl<'a> Location<'a> {
    fn of(source: &'a str, offset: usize) -> Self {
        let mut offset = offset.min(source.len());
        while !source.is_char_boundary(offset) {
            offset -= 1;
        }
        let bytes = source.as_bytes();
        let line_start = (0..offset).rev().find(|&i| ends_line(bytes, i)).map_or(0, |i| i + 1);
        let line_end = (offset..bytes.len())
            .find(|&i| ends_line(bytes, i))
            .unwrap_or(bytes.len());
        let text = source[line_start..line_end].trim_end_matches('\r');
        let byte_in_line = (offset - line_start).min(text.len());
        Location {
            line: (0..line_start).filter(|&i| ends_line(bytes, i)).count() + 1,
            column: text[..byte_in_line].chars().count() + 1,
            byte_in_line,
            text,
        }
    }
}

/// An error in a named source file, printed as `file:line:col: message`,
/// then the source line and a caret under the culprit.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub struct SourceError {
    /// File name as given by the user (`-` for stdin).
    pub file: String,
    /// 1-based line.
    pub line: usize,
    /// 1-based column, in characters.
    pub column: usize,
    /// The text of the line.
    pub line_text: String,
    /// How many characters the caret underlines.
    pub caret_len: usize,
    /// What is wrong.
    pub message: String,
}

impl fmt::Display for SourceError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "{}:{}:{}: error: {}",
            self.file, self.line, self.column, self.message
        )?;
        // Long generated lines are cut around the caret so the message stays readable.
        let chars: Vec<char> = self.line_text.chars().collect();
        let col = self.column - 1;
        let first = col.saturating_sub(60);
        let last = (col + 60).min(chars.len());
        let shown: String = chars[first..last].iter().collect();
        let prefix = if first > 0 { "..." } else { "" };
        writeln!(f, "  | {prefix}{shown}")?;
        // Tabs stay tabs under the line, so the caret lines up as it is shown.
        let pad: String = " ".repeat(prefix.len())
            + &chars[first..col.min(chars.len())]
                .iter()
                .map(|&c| if c == '\t' { '\t' } else { ' ' })
                .collect::<String>();
        let carets = "^".repeat(self.caret_len.min(last.saturating_sub(col)).max(1));
        write!(f, "  | {pad}{carets}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn locates_line_column_and_caret() {
        let src = "let a = 1;\nsurface foo + 1;\n";
        let at = src.find("foo").unwrap();
        let e = Diagnostic::new(Span::new(at, at + 3), "unknown name `foo`").locate("t.imp", src);
        assert_eq!((e.line, e.column, e.caret_len), (2, 9, 3));
        let text = e.to_string();
        assert!(text.starts_with("t.imp:2:9: error: unknown name `foo`"), "{text}");
        assert!(text.contains("  | surface foo + 1;\n  |         ^^^"), "{text}");
    }

    #[test]
    fn carets_line_up_under_tabs_and_lines_end_any_way() {
        let src = "\tsurface\tx +\t;";
        let at = src.find(';').unwrap();
        let e = Diagnostic::new(Span::new(at, at + 1), "expected an expression").locate("t.imp", src);
        assert_eq!((e.line, e.column), (1, 14));
        assert!(
            e.to_string().ends_with("  | \tsurface\tx +\t;\n  | \t       \t   \t^"),
            "{e}"
        );
        for src in [
            "let a = 1;\nsurface q;\n",
            "let a = 1;\r\nsurface q;\r\n",
            "let a = 1;\rsurface q;\r",
        ] {
            let at = src.find('q').unwrap();
            let e = Diagnostic::new(Span::new(at, at + 1), "unknown name").locate("t.imp", src);
            assert_eq!(
                (e.line, e.column, e.line_text.as_str()),
                (2, 9, "surface q;"),
                "{src:?}"
            );
        }
    }

    #[test]
    fn sources_are_utf8_without_a_byte_order_mark() {
        assert_eq!(
            decode_source("t.imp", b"\xef\xbb\xbfsurface x;".to_vec()).unwrap(),
            "surface x;"
        );
        let e = decode_source("t.imp", b"# ok\n# caf\xe9\nsurface x;".to_vec()).unwrap_err();
        assert_eq!((e.line, e.column, e.message.as_str()), (2, 6, "not UTF-8 text"));
    }

    #[test]
    fn end_of_file_offsets_are_located() {
        let src = "surface x";
        let e = Diagnostic::new(Span::new(9, 9), "expected `;`").locate("t.imp", src);
        assert_eq!((e.line, e.column), (1, 10));
        assert!(e.to_string().ends_with("         ^"));
    }
}
