//! The syntax tree of a spec, exactly as written, with a byte span on every
//! node so that every later diagnostic can point at its source.

use crate::diag::Span;

/// A name with the place it was written.
#[derive(Debug, Clone, PartialEq)]
pub struct Ident {
    /// The name itself.
    pub name: String,
    /// Where it was written.
    pub span: Span,
}

/// A binary arithmetic operator.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BinOp {
    /// `+`
    Add,
    /// `-`
    Sub,
    /// `*`
    Mul,
    /// `/`
    Div,
}

/// An arithmetic expression, before any evaluation.
#[derive(Debug, Clone, PartialEq)]
pub struct Expr {
    /// What kind of expression this is.
    pub kind: ExprKind,
    /// The source it covers.
    pub span: Span,
}

/// The forms an expression can take.
#[derive(Debug, Clone, PartialEq)]
pub enum ExprKind {
    /// A numeric literal, as written.
    Number(String),
    /// A state, input, constant or built-in name.
    Name(String),
    /// Unary minus.
    Neg(Box<Expr>),
    /// `a op b op c …` with `+ -` or `* /`, left-associative: evaluated
    /// left to right, in the order of the left-nested tree it stands for.
    /// Kept flat, so that a long sum costs no recursion (to build, to
    /// evaluate or to drop) and only the spec's size bounds it.
    Chain(Box<Expr>, Vec<(BinOp, Expr)>),
    /// `base ^ exponent`.
    Pow(Box<Expr>, Box<Expr>),
    /// A call of a built-in function such as `sqrt`.
    Call(Ident, Vec<Expr>),
}

/// The right-hand side of `key = value`.
#[derive(Debug, Clone, PartialEq)]
pub struct Value {
    /// What kind of value.
    pub kind: ValueKind,
    /// The source it covers.
    pub span: Span,
}

/// The shapes a value can have.
#[derive(Debug, Clone, PartialEq)]
pub enum ValueKind {
    /// A single expression (a scalar, or a name).
    Expr(Expr),
    /// `[a, b, c]`.
    Vector(Vec<Expr>),
    /// `[[a, b], [c, d]]`: rows, each with its own span.
    Matrix(Vec<(Vec<Expr>, Span)>),
    /// `diag(a, b, c)`.
    Diag(Vec<Expr>),
}

/// `key = value` inside a block.
#[derive(Debug, Clone, PartialEq)]
pub struct Assign {
    /// The key.
    pub key: Ident,
    /// The value.
    pub value: Value,
    /// The whole entry.
    pub span: Span,
}

/// A comparison operator; strict comparisons are not part of the language
/// because the numerics cannot tell them apart from non-strict ones.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Cmp {
    /// `<=` or `≤`
    Le,
    /// `>=` or `≥`
    Ge,
}

/// `a <= b` or the chain `a <= b <= c`.
#[derive(Debug, Clone, PartialEq)]
pub struct Constraint {
    /// Two or three operands.
    pub operands: Vec<Expr>,
    /// One or two comparisons, between consecutive operands.
    pub cmps: Vec<Cmp>,
    /// The whole constraint.
    pub span: Span,
}

/// `x' = expr` or `x+ = expr` inside a polynomial dynamics block.
#[derive(Debug, Clone, PartialEq)]
pub struct Derivative {
    /// The state being defined.
    pub state: Ident,
    /// Whether it is written `x'` (a derivative) or `x+` (the next state).
    pub mark: NextMark,
    /// Where the mark is.
    pub mark_span: Span,
    /// Its right-hand side.
    pub rhs: Expr,
}

/// How a polynomial state equation names its left side.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NextMark {
    /// `x'`: the time derivative, for continuous time.
    Prime,
    /// `x+`: the next state, for discrete time.
    Plus,
}

/// Whether dynamics are given in continuous or discrete time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TimeKind {
    /// `ẋ = A x + B u + c`
    Continuous,
    /// `x⁺ = A x + B u + c`
    Discrete,
}

/// A top-level block of `key = value` entries.
#[derive(Debug, Clone, PartialEq)]
pub struct AssignBlock {
    /// The keyword that opened the block.
    pub keyword: Span,
    /// The entries in order.
    pub entries: Vec<Assign>,
    /// The whole block.
    pub span: Span,
}

/// A top-level block of constraints.
#[derive(Debug, Clone, PartialEq)]
pub struct ConstraintBlock {
    /// The keyword that opened the block.
    pub keyword: Span,
    /// The constraints in order.
    pub constraints: Vec<Constraint>,
    /// The whole block.
    pub span: Span,
}

/// One top-level item of a spec.
#[derive(Debug, Clone, PartialEq)]
pub enum Item {
    /// `system NAME`
    System {
        /// The keyword.
        keyword: Span,
        /// The system's name.
        name: Ident,
    },
    /// `states a, b, c`
    States {
        /// The keyword.
        keyword: Span,
        /// The state names in order.
        names: Vec<Ident>,
    },
    /// `inputs u, v`
    Inputs {
        /// The keyword.
        keyword: Span,
        /// The input names in order.
        names: Vec<Ident>,
    },
    /// `const NAME = expr`
    Const {
        /// The constant's name.
        name: Ident,
        /// Its defining expression.
        value: Expr,
    },
    /// `dynamics continuous|discrete { A = …, B = …, c = … }`
    Dynamics {
        /// Continuous or discrete time.
        time: TimeKind,
        /// The entries.
        block: AssignBlock,
    },
    /// `dynamics polynomial continuous { x' = … }` or
    /// `dynamics polynomial discrete { x+ = … }`.
    PolyDynamics {
        /// The keyword.
        keyword: Span,
        /// Continuous or discrete time.
        time: TimeKind,
        /// The entries.
        derivatives: Vec<Derivative>,
        /// The whole block.
        span: Span,
    },
    /// `discretization { method = zoh, dt = … }`
    Discretization(AssignBlock),
    /// `safe_set { g(x) >= 0 … }`
    SafeSet(ConstraintBlock),
    /// `input_constraints { -1 <= u <= 1 … }`
    InputConstraints(ConstraintBlock),
    /// `disturbance { -0.001 <= x <= 0.001 … }`: the bound on the additive
    /// disturbance of the discrete-time model.
    Disturbance(ConstraintBlock),
    /// `fixed_points { name = [..] … }`
    FixedPoints(AssignBlock),
    /// `mpc { horizon = …, … }`
    Mpc(AssignBlock),
    /// `scenario NAME { x0 = …, steps = … }`
    Scenario {
        /// The scenario's name.
        name: Ident,
        /// The entries.
        block: AssignBlock,
    },
}

/// A whole parsed spec.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Spec {
    /// The items in source order.
    pub items: Vec<Item>,
}
