//! Diagnostics: every error a spec can produce, with a stable code, a
//! message, labelled spans and an optional hint, rendered with miette.
//!
//! Codes are a public contract: tools and documentation refer to them, so a
//! code is never reused for a different meaning.

use std::fmt;

/// A byte range in the spec source.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub struct Span {
    /// First byte.
    pub start: usize,
    /// One past the last byte.
    pub end: usize,
}

impl Span {
    /// A span from `start` to `end`.
    pub fn new(start: usize, end: usize) -> Self {
        Span { start, end }
    }

    /// The smallest span covering both.
    pub fn join(self, other: Span) -> Span {
        Span::new(self.start.min(other.start), self.end.max(other.end))
    }

    fn to_miette(self) -> miette::SourceSpan {
        (self.start, self.end.saturating_sub(self.start)).into()
    }
}

impl From<pest::Span<'_>> for Span {
    fn from(s: pest::Span<'_>) -> Self {
        Span::new(s.start(), s.end())
    }
}

macro_rules! codes {
    ($($variant:ident = $code:literal : $title:literal,)*) => {
        /// The stable code of a diagnostic.
        #[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
        pub enum Code {
            $(
                #[doc = $title]
                $variant,
            )*
        }

        impl Code {
            /// Every code, in order.
            pub const ALL: &'static [Code] = &[$(Code::$variant,)*];

            /// The code as printed, e.g. `E0201`.
            pub fn as_str(self) -> &'static str {
                match self { $(Code::$variant => $code,)* }
            }

            /// A one-line description of what the code means.
            pub fn title(self) -> &'static str {
                match self { $(Code::$variant => $title,)* }
            }
        }
    };
}

codes! {
    Syntax = "E0001": "the spec does not follow the grammar",
    NotText = "E0002": "a file that is not UTF-8 text",
    Character = "E0003": "an invisible, look-alike or other non-ASCII character outside a comment",
    UnknownName = "E0101": "a name that is not defined",
    DuplicateName = "E0102": "a name defined twice",
    MissingSection = "E0103": "a mandatory section or entry is missing",
    DuplicateSection = "E0104": "a section or entry given twice",
    UnknownKey = "E0105": "an entry that the block does not accept",
    ReservedName = "E0106": "a name reserved for built-in functions or constants",
    SystemName = "E0107": "a system name that cannot name a generated crate",
    Dimension = "E0201": "a matrix or vector has the wrong dimensions",
    RaggedMatrix = "E0202": "matrix rows of different lengths",
    NonFinite = "E0203": "a number that is infinite or not a number",
    WrongShape = "E0204": "a value of the wrong kind (scalar, vector or matrix)",
    BadTimeStep = "E0301": "a sample time that is not positive, or too small or too large for the dynamics",
    Discretization = "E0302": "a discretization that is missing, unknown or does not apply",
    Horizon = "E0401": "a horizon of zero or an absurdly long one",
    Weight = "E0402": "a cost weight that is negative, non-symmetric or not positive semidefinite",
    Modes = "E0403": "an unknown controller mode",
    Goals = "E0404": "a `goals` list that is not a list of fixed points, or whose `goal` names none",
    GoalTolerance = "E0405": "a goal tolerance that is not a positive number",
    BoundOrder = "E0501": "a lower bound above its upper bound",
    UnboundedInput = "E0502": "an input without lower and upper bounds",
    NonLinearInputConstraint = "E0503": "an input constraint that is not linear in the inputs",
    DisturbanceBound = "E0504": "a disturbance entry that is not a bound on one state, or a state bounded on one side only",
    NotEquilibrium = "E0601": "a fixed point that is not an equilibrium for any admissible input",
    FixedPointUnsafe = "E0602": "a fixed point outside the safe set or on its boundary",
    DuplicateFixedPoint = "E0603": "the same fixed point given twice",
    GoalUnsafe = "E0604": "a goal outside the safe set",
    GoalNotEquilibrium = "E0605": "a goal that is not an equilibrium for any admissible input",
    AutoPoints = "E0606": "an `auto` fixed-point entry that cannot place points (unknown form, unbounded or degenerate equilibrium manifold, polynomial dynamics without a base equilibrium)",
    NotAState = "E0701": "a safe-set polynomial that uses a name that is not a state",
    Degree = "E0702": "a polynomial of a degree that is not supported",
    NotPolynomial = "E0703": "an expression that is not a polynomial",
    BadArithmetic = "E0704": "arithmetic that has no value (division by zero, a bad argument)",
    InputNotAffine = "E0705": "dynamics that are not affine in the inputs (an input squared, a product of inputs, an input times a non-polynomial)",
    StateEquation = "E0706": "a state equation that is missing, given twice, or written for the other kind of time",
    Unsupported = "E0801": "a language feature that is reserved but not implemented",
    Scenario = "E0901": "a scenario that cannot be simulated",
    InputOnBound = "E1001": "a fixed point with an unstable mode that only inputs sitting on their bounds could move",
    Unstabilizable = "E1002": "a fixed point with an unstable mode that no input moves",
    NoInvariantSet = "E1003": "a fixed point around which the synthesis programs are infeasible",
    DisturbanceTooLarge = "E1004": "a disturbance too large for a fixed point's robust set",
    TubeTooWide = "E1005": "a tube whose last error box does not fit in the room around a fixed point",
    SolverTrouble = "E1006": "a synthesis program on which the SDP solver did not reach an answer that can be trusted",
    NotVerified = "E1007": "a synthesized set that fails the independent verification even after shrinking",
}

impl fmt::Display for Code {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A labelled place in the source.
#[derive(Debug, Clone, PartialEq)]
pub struct Label {
    /// Where.
    pub span: Span,
    /// What to say there.
    pub message: String,
}

/// One error in a spec.
#[derive(Debug, Clone, PartialEq)]
pub struct Diagnostic {
    /// Its stable code.
    pub code: Code,
    /// The headline.
    pub message: String,
    /// Where it is; the first label is the primary one.
    pub labels: Vec<Label>,
    /// What to do about it.
    pub hint: Option<String>,
}

impl Diagnostic {
    /// A new diagnostic with a primary label.
    pub fn new(
        code: Code,
        message: impl Into<String>,
        span: Span,
        label: impl Into<String>,
    ) -> Self {
        Diagnostic {
            code,
            message: message.into(),
            labels: vec![Label {
                span,
                message: label.into(),
            }],
            hint: None,
        }
    }

    /// Adds a hint.
    pub fn hint(mut self, hint: impl Into<String>) -> Self {
        self.hint = Some(hint.into());
        self
    }

    /// Adds a secondary label.
    pub fn label(mut self, span: Span, message: impl Into<String>) -> Self {
        self.labels.push(Label {
            span,
            message: message.into(),
        });
        self
    }

    /// The primary span.
    pub fn span(&self) -> Span {
        self.labels.first().map(|l| l.span).unwrap_or_default()
    }
}

/// All the errors found in one spec, in source order.
#[derive(Debug, Clone, PartialEq)]
pub struct Diagnostics {
    /// The file name shown in rendered messages.
    pub file: String,
    /// The spec text the spans refer to.
    pub source: String,
    /// The errors.
    pub errors: Vec<Diagnostic>,
}

impl Diagnostics {
    /// The codes of all errors, in order.
    pub fn codes(&self) -> Vec<Code> {
        self.errors.iter().map(|d| d.code).collect()
    }

    /// Renders every error as plain text (no colour), each with its
    /// `file:line:col`, the source line with the span marked, and the hint.
    pub fn render_plain(&self) -> String {
        self.render_with(miette::GraphicalTheme::unicode_nocolor())
    }

    /// Renders every error for a terminal, with colour.
    pub fn render_color(&self) -> String {
        self.render_with(miette::GraphicalTheme::unicode())
    }

    fn render_with(&self, theme: miette::GraphicalTheme) -> String {
        let handler = miette::GraphicalReportHandler::new_themed(theme)
            .with_width(100)
            .with_context_lines(1)
            .without_cause_chain();
        let mut out = String::new();
        for d in &self.errors {
            let report = Report {
                d,
                file: &self.file,
                source: &self.source,
                located: self.locate(d.span()),
            };
            // Rendering into a String cannot fail; if miette ever reports an
            // error we fall back to the headline so the error is never lost.
            if handler.render_report(&mut out, &report).is_err() {
                out.push_str(&format!("error[{}]: {}\n", d.code, d.message));
            }
            out.push('\n');
        }
        let n = self.errors.len();
        out.push_str(&format!(
            "{}: {n} error{} found\n",
            self.file,
            if n == 1 { "" } else { "s" }
        ));
        out
    }

    /// `file:line:col` of a byte offset, 1-based.
    pub fn locate(&self, span: Span) -> String {
        let (line, col) = line_col(&self.source, span.start);
        format!("{}:{line}:{col}", self.file)
    }
}

impl fmt::Display for Diagnostics {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.render_plain())
    }
}

impl std::error::Error for Diagnostics {}

/// 1-based line and column (in characters) of a byte offset.
pub fn line_col(source: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(source.len());
    let before = &source[..floor_char_boundary(source, offset)];
    let line = before.matches('\n').count() + 1;
    let col = before
        .rsplit('\n')
        .next()
        .map(|l| l.chars().count())
        .unwrap_or(0)
        + 1;
    (line, col)
}

/// The span of 1-based line `line`, without its indentation and newline
/// (empty at the end of the source if there is no such line).
pub fn line_span(source: &str, line: usize) -> Span {
    let mut start = 0;
    for _ in 1..line {
        match source[start..].find('\n') {
            Some(i) => start += i + 1,
            None => return Span::new(source.len(), source.len()),
        }
    }
    let end = source[start..]
        .find('\n')
        .map_or(source.len(), |i| start + i);
    let text = &source[start..end];
    let indent = text.len() - text.trim_start().len();
    Span::new(start + indent, start + text.trim_end().len())
}

fn floor_char_boundary(s: &str, mut i: usize) -> usize {
    while i > 0 && !s.is_char_boundary(i) {
        i -= 1;
    }
    i
}

/// The adapter between our diagnostic and miette's renderer.
struct Report<'a> {
    d: &'a Diagnostic,
    file: &'a str,
    source: &'a str,
    located: String,
}

impl fmt::Debug for Report<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.d.message)
    }
}

impl fmt::Display for Report<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        // The location leads the headline so it can be copied into an editor
        // even when the source excerpt is not shown (e.g. in cargo:warning).
        write!(f, "{}: {}", self.located, self.d.message)
    }
}

impl std::error::Error for Report<'_> {}

impl miette::Diagnostic for Report<'_> {
    fn code<'b>(&'b self) -> Option<Box<dyn fmt::Display + 'b>> {
        Some(Box::new(self.d.code.as_str()))
    }

    fn help<'b>(&'b self) -> Option<Box<dyn fmt::Display + 'b>> {
        self.d
            .hint
            .as_ref()
            .map(|h| Box::new(h.as_str()) as Box<dyn fmt::Display>)
    }

    fn source_code(&self) -> Option<&dyn miette::SourceCode> {
        Some(self)
    }

    fn labels(&self) -> Option<Box<dyn Iterator<Item = miette::LabeledSpan> + '_>> {
        let len = self.source.len();
        Some(Box::new(self.d.labels.iter().map(move |l| {
            let start = l.span.start.min(len);
            let end = l.span.end.clamp(start, len);
            miette::LabeledSpan::new_with_span(
                Some(l.message.clone()),
                Span::new(start, end).to_miette(),
            )
        })))
    }
}

impl miette::SourceCode for Report<'_> {
    fn read_span<'b>(
        &'b self,
        span: &miette::SourceSpan,
        context_lines_before: usize,
        context_lines_after: usize,
    ) -> Result<Box<dyn miette::SpanContents<'b> + 'b>, miette::MietteError> {
        let inner = self
            .source
            .read_span(span, context_lines_before, context_lines_after)?;
        Ok(Box::new(miette::MietteSpanContents::new_named(
            self.file.to_string(),
            inner.data(),
            *inner.span(),
            inner.line(),
            inner.column(),
            inner.line_count(),
        )))
    }
}
