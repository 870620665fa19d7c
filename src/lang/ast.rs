//! The syntax tree of a `.imp` file, as the parser builds it.
//!
//! Every node carries the [`Span`] of the source text it came from, so that
//! the compiler can point at the culprit of a type error or of an unbounded
//! Lipschitz bound. Operator chains are kept flat (`a + b - c` is one
//! [`ExprKind::Sum`] with two tail terms), so that a file of millions of terms
//! builds a shallow tree: nothing downstream recurses deeper than the
//! bracket nesting, which the parser limits to [`MAX_NESTING`].

use super::Span;

/// Deepest nesting of `(`, `[` and call parentheses the parser accepts.
pub const MAX_NESTING: usize = 256;

/// A whole `.imp` file: its statements in source order.
#[derive(Clone, Debug, PartialEq)]
pub struct Program {
    /// Statements in source order.
    pub stmts: Vec<Stmt>,
}

/// A name as written in the source.
#[derive(Clone, Debug, PartialEq)]
pub struct Ident {
    /// The name.
    pub name: String,
    /// Where it is written.
    pub span: Span,
}

/// One statement with its span (the whole statement, up to its `;` or `}`).
#[derive(Clone, Debug, PartialEq)]
pub struct Stmt {
    /// What the statement says.
    pub kind: StmtKind,
    /// The whole statement.
    pub span: Span,
}

/// The statements of LANGUAGE.md.
#[derive(Clone, Debug, PartialEq)]
pub enum StmtKind {
    /// `bounds LO .. HI;` (two vec3 expressions).
    Bounds {
        /// Lower corner.
        lo: Expr,
        /// Upper corner.
        hi: Expr,
    },
    /// `let NAME = EXPR;`
    Let {
        /// The name defined.
        name: Ident,
        /// Its value.
        value: Expr,
    },
    /// `fn NAME(PARAMS) = EXPR;`
    Fn {
        /// The function's name.
        name: Ident,
        /// Parameter names, in order.
        params: Vec<Ident>,
        /// The body, which may use the parameters, earlier names and x, y, z, p.
        body: Expr,
    },
    /// `blobs NAME { kernel K; blob C radius R [strength S]; ... }`
    Blobs {
        /// The name of the function it defines.
        name: Ident,
        /// The `kernel` line, if any (default wyvill).
        kernel: Option<Ident>,
        /// The blobs, in order.
        blobs: Vec<BlobDef>,
    },
    /// `surface EXPR;`
    Surface(Expr),
    /// `lipschitz EXPR;`
    Lipschitz(Expr),
    /// `camera eye E [target T] [fov F] [up U] [ortho H];` (each part at most once, any order)
    Camera {
        /// `eye` vec3.
        eye: Option<Expr>,
        /// `target` vec3.
        target: Option<Expr>,
        /// `fov` scalar, vertical, degrees.
        fov: Option<Expr>,
        /// `up` vec3: the direction that is up in the image (default +y).
        up: Option<Expr>,
        /// `ortho` scalar: an orthographic view of this half height.
        ortho: Option<Expr>,
    },
    /// `light POS [INTENSITY];`
    Light {
        /// Position (vec3).
        position: Expr,
        /// Intensity (scalar), default 1.
        intensity: Option<Expr>,
    },
    /// `color RGB [back RGB];`: each a vec3, constant or a function of `p`.
    Color {
        /// The front's colour: where f grows toward the eye (outside).
        front: Expr,
        /// The back's colour, if it differs.
        back: Option<Expr>,
    },
    /// `background RGB;`
    Background(Expr),
    /// `seed N;`
    Seed(Expr),
    /// `shadows hard;` or `shadows soft [SPREAD];`
    Shadows {
        /// Soft (`soft`) rather than hard.
        soft: bool,
        /// The lights' angular radius in degrees, for soft shadows.
        spread: Option<Expr>,
    },
    /// `occlusion [REACH];`
    Occlusion(Option<Expr>),
    /// `part NAME = EXPR [color FRONT [back BACK]] [specular K];`: a part of
    /// the surface, also a scalar named `NAME` from here on.
    Part {
        /// The part's name.
        name: Ident,
        /// Its field.
        value: Expr,
        /// Its front's colour, if given.
        front: Option<Expr>,
        /// Its back's colour, if given.
        back: Option<Expr>,
        /// Its highlight's strength, if given.
        specular: Option<Expr>,
    },
    /// `param NAME = DEFAULT [in [LOW, HIGH]];`: a number the command line
    /// may set (`--param NAME=VALUE`).
    Param {
        /// The name defined.
        name: Ident,
        /// Its value unless the command line gives one.
        default: Expr,
        /// The values it may take, if limited.
        range: Option<(Expr, Expr)>,
    },
}

/// One `blob` line of a `blobs` block.
#[derive(Clone, Debug, PartialEq)]
pub struct BlobDef {
    /// Centre (vec3).
    pub center: Expr,
    /// Radius of influence (scalar).
    pub radius: Expr,
    /// Strength (scalar), default 1.
    pub strength: Option<Expr>,
    /// The whole `blob ...;` line.
    pub span: Span,
}

/// An expression with its span.
#[derive(Clone, Debug, PartialEq)]
pub struct Expr {
    /// What it computes.
    pub kind: ExprKind,
    /// Its source text.
    pub span: Span,
}

/// `+` or `-` in a sum.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AddOp {
    /// `+`
    Add,
    /// `-`
    Sub,
}

/// `*` or `/` in a product.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MulOp {
    /// `*`
    Mul,
    /// `/`
    Div,
}

/// Expression forms. Chains are flat, see the module docs.
#[derive(Clone, Debug, PartialEq)]
pub enum ExprKind {
    /// A number literal.
    Num(f64),
    /// A name: a `let`, a parameter, `x y z p pi tau`.
    Name(String),
    /// `[a, b, c]`
    Vector(Box<[Expr; 3]>),
    /// `[a, b]`: a 2-vector (a point of a profile).
    Vector2(Box<[Expr; 2]>),
    /// `first op1 t1 op2 t2 ...`, evaluated left to right.
    Sum(Box<Expr>, Vec<(AddOp, Expr)>),
    /// `first op1 f1 op2 f2 ...`, evaluated left to right.
    Product(Box<Expr>, Vec<(MulOp, Expr)>),
    /// `-e` (one node per minus sign would nest; `count` minus signs).
    Neg {
        /// How many `-` signs precede the operand.
        count: usize,
        /// The operand.
        operand: Box<Expr>,
    },
    /// `base ^ e1 ^ e2 ...`, right-associative: `base ^ (e1 ^ (e2 ...))`.
    Pow(Box<Expr>, Vec<Expr>),
    /// `e.x`, `e.y`, `e.z` (possibly chained, which is a type error later).
    Component(Box<Expr>, Vec<Ident>),
    /// `name(args...)`
    Call {
        /// Function name.
        name: Ident,
        /// Arguments.
        args: Vec<Expr>,
    },
}

impl Expr {
    /// Pushes the expressions directly inside this one onto `out` (for
    /// walks over a tree without recursion).
    pub fn push_operands<'e>(&'e self, out: &mut Vec<&'e Expr>) {
        match &self.kind {
            ExprKind::Num(_) | ExprKind::Name(_) => {}
            ExprKind::Vector(v) => out.extend(v.iter()),
            ExprKind::Vector2(v) => out.extend(v.iter()),
            ExprKind::Sum(first, rest) => {
                out.push(first);
                out.extend(rest.iter().map(|(_, t)| t));
            }
            ExprKind::Product(first, rest) => {
                out.push(first);
                out.extend(rest.iter().map(|(_, t)| t));
            }
            ExprKind::Neg { operand, .. } => out.push(operand),
            ExprKind::Pow(base, exponents) => {
                out.push(base);
                out.extend(exponents);
            }
            ExprKind::Component(inner, _) => out.push(inner),
            ExprKind::Call { args, .. } => out.extend(args),
        }
    }
}
