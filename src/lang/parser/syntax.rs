//! Readable syntax errors: what the grammar wanted where it failed, in
//! words, at the token it found.

use super::expr::is_layout_space;
use super::Rule;
use crate::lang::{Diagnostic, Span};
use pest::error::{ErrorVariant, InputLocation};

/// What the grammar wanted where it failed, in words.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
enum Wanted {
    /// A statement keyword or the end of the file.
    Statement,
    /// The start of an expression.
    Expression,
    /// An identifier.
    Name,
    /// A keyword or punctuation rule (in grammar order), see [`token_word`].
    Token(Rule),
    /// A `.x`-style component: a possible continuation, shown only alone.
    Component,
}

impl Wanted {
    /// The word for a rule pest reports, if it has one.
    fn of(rule: Rule) -> Option<Wanted> {
        use Rule as R;
        Some(match rule {
            R::program
            | R::EOI
            | R::kw_bounds
            | R::kw_let
            | R::kw_fn
            | R::kw_blobs
            | R::kw_surface
            | R::kw_lipschitz
            | R::kw_camera
            | R::kw_light
            | R::kw_color
            | R::kw_background
            | R::kw_seed
            | R::kw_param
            | R::kw_shadows
            | R::kw_occlusion
            | R::kw_part => Wanted::Statement,
            R::expr | R::number | R::call | R::vector | R::paren | R::neg => Wanted::Expression,
            R::ident => Wanted::Name,
            R::component => Wanted::Component,
            other => {
                token_word(other)?;
                Wanted::Token(other)
            }
        })
    }

    /// The description used in the message.
    fn describe(self) -> &'static str {
        match self {
            Wanted::Statement => "a statement",
            Wanted::Expression => "an expression",
            Wanted::Name => "a name",
            Wanted::Token(rule) => token_word(rule).unwrap_or("a token"),
            Wanted::Component => "`.x`, `.y`, `.z` or two or three of them (`.xz`, `.zxy`)",
        }
    }
}

/// The quoted spelling of a keyword or punctuation rule.
fn token_word(rule: Rule) -> Option<&'static str> {
    use Rule as R;
    Some(match rule {
        R::t_semi => "`;`",
        R::t_comma => "`,`",
        R::t_eq => "`=`",
        R::t_dotdot => "`..`",
        R::t_lparen => "`(`",
        R::t_rparen => "`)`",
        R::t_lbracket => "`[`",
        R::t_rbracket => "`]`",
        R::t_lbrace => "`{`",
        R::t_rbrace => "`}`",
        R::kw_kernel => "`kernel`",
        R::kw_blob => "`blob`",
        R::kw_radius => "`radius`",
        R::kw_strength => "`strength`",
        R::kw_eye => "`eye`",
        R::kw_target => "`target`",
        R::kw_fov => "`fov`",
        R::kw_up => "`up`",
        R::kw_ortho => "`ortho`",
        R::kw_hard => "`hard`",
        R::kw_soft => "`soft`",
        R::kw_specular => "`specular`",
        R::kw_color => "`color`",
        R::kw_in => "`in`",
        _ => return None,
    })
}

/// What was wanted at the failure, cleaned up: a name is implied by an
/// expression, and a possible `.x` continuation only matters when nothing
/// else fits or when `found` looks like a component (`.w`).
fn wanted_set(positives: &[Rule], found: &str) -> Vec<Wanted> {
    let mut wanted: Vec<Wanted> = positives.iter().filter_map(|&r| Wanted::of(r)).collect();
    if positives.contains(&Rule::kw_specular) {
        // Inside a `part`, where `color` continues the statement instead
        // of starting one.
        wanted.retain(|w| *w != Wanted::Statement);
        wanted.push(Wanted::Token(Rule::kw_color));
    }
    wanted.sort();
    wanted.dedup();
    if wanted.contains(&Wanted::Expression) {
        wanted.retain(|w| *w != Wanted::Name);
    }
    let looks_like_component = found.starts_with("`.")
        && found
            .get(2..)
            .is_some_and(|rest| rest.starts_with(|c: char| c.is_ascii_alphabetic() || c == '_'));
    if looks_like_component && wanted.contains(&Wanted::Component) {
        wanted = vec![Wanted::Component];
    } else if wanted.len() > 1 {
        wanted.retain(|w| *w != Wanted::Component);
    }
    wanted
}

/// `a`, `a or b`, `a, b or c`.
fn join_or(words: &[&str]) -> String {
    match words {
        [] => String::new(),
        [one] => (*one).to_string(),
        [init @ .., last] => format!("{} or {last}", init.join(", ")),
    }
}

/// The diagnostic for a pest error.
pub(super) fn syntax_error(src: &str, err: &pest::error::Error<Rule>) -> Diagnostic {
    let pos = match err.location {
        InputLocation::Pos(p) => p,
        InputLocation::Span((s, _)) => s,
    }
    .min(src.len());
    match &err.variant {
        ErrorVariant::ParsingError { positives, .. } => expected_error(src, pos, positives),
        ErrorVariant::CustomError { message } => {
            // pest's own guards: native stack or call budget exhausted.
            Diagnostic::new(
                Span::new(pos, pos),
                format!("input too deeply nested for the parser ({message})"),
            )
        }
    }
}

/// "expected X, found Y", at Y, or just after the previous token when Y is
/// the end of the file or a missing `;` is followed by a line break or a `}`.
fn expected_error(src: &str, pos: usize, positives: &[Rule]) -> Diagnostic {
    let (found, len) = found_token(src, pos);
    let wanted = wanted_set(positives, &found);
    let words: Vec<&str> = wanted.iter().map(|w| w.describe()).collect();
    let expected = if words.is_empty() {
        "unexpected input".to_string()
    } else {
        format!("expected {}", join_or(&words))
    };
    let message = format!("{expected}, found {found}");
    let prev_end = previous_token_end(src, pos);
    // A `;` wanted before a line break or a block's `}` is what is missing;
    // before more on the same line, that may be the mistake.
    let missing_semi = wanted.contains(&Wanted::Token(Rule::t_semi))
        && (src.get(prev_end..pos).is_some_and(|gap| gap.contains('\n'))
            || src.get(pos..).is_some_and(|rest| rest.starts_with('}')));
    if pos >= src.len() || missing_semi {
        Diagnostic::new(Span::new(prev_end, prev_end), message)
    } else {
        Diagnostic::new(Span::new(pos, pos + len), message)
    }
}

/// The words of the grammar that cannot be names.
const RESERVED: &[&str] = &[
    "bounds",
    "let",
    "fn",
    "blobs",
    "blob",
    "kernel",
    "surface",
    "lipschitz",
    "camera",
    "light",
    "color",
    "background",
    "seed",
    "param",
];

/// Describes the token at `pos` ("`foo`", "keyword `let`", "end of file")
/// and gives its length in bytes.
fn found_token(src: &str, pos: usize) -> (String, usize) {
    let Some(rest) = src.get(pos..) else {
        return ("end of file".to_string(), 0);
    };
    let Some(c) = rest.chars().next() else {
        return ("end of file".to_string(), 0);
    };
    let word_len =
        |skip: usize, pred: fn(char) -> bool| rest[skip..].find(|ch: char| !pred(ch)).map_or(rest.len(), |n| n + skip);
    let after_dot = rest[c.len_utf8()..].chars().next();
    let word = |ch: char| ch.is_ascii_alphanumeric() || ch == '_';
    let number = |ch: char| ch.is_ascii_alphanumeric() || ch == '.';
    let len = match c {
        'a'..='z' | 'A'..='Z' | '_' => word_len(0, word),
        '0'..='9' => word_len(0, number),
        '.' if after_dot.is_some_and(|d| d.is_ascii_digit()) => word_len(1, number),
        '.' if after_dot.is_some_and(word) => word_len(1, word),
        _ => c.len_utf8(),
    };
    let token = &rest[..len];
    if RESERVED.contains(&token) {
        (format!("keyword `{token}`"), len)
    } else {
        // Control characters escaped (a tab shows as `\t`), the rest as typed:
        // `"` stays `"`.
        let shown: String = token
            .chars()
            .map(|c| match c.is_control() {
                true => c.escape_debug().to_string(),
                false => c.to_string(),
            })
            .collect();
        (format!("`{shown}`"), len)
    }
}

/// The end of the last token before `pos`, skipping back over whitespace
/// and comments (a `#` always starts a comment: the language has no
/// strings).
fn previous_token_end(src: &str, pos: usize) -> usize {
    let mut end = pos.min(src.len());
    while !src.is_char_boundary(end) {
        end -= 1;
    }
    loop {
        let line_start = src[..end].rfind('\n').map_or(0, |i| i + 1);
        let line = &src[line_start..end];
        let code = line.split('#').next().unwrap_or("");
        let code = code.trim_end_matches(|c: char| c.is_ascii() && is_layout_space(c as u8));
        if !code.is_empty() || line_start == 0 {
            return line_start + code.len();
        }
        end = line_start - 1;
    }
}
