//! A small arithmetic expression language for GUM measurement models Y = f(X1, ..., XN)
//! (JCGM 100:2008 4.1.1), so that a budget can state its model and have the sensitivity coefficients
//! c_i = df/dx_i (5.1.3) computed by central finite differences instead of by hand.
//!
//! Grammar (usual precedence; `^` and `**` are right-associative and bind tighter than unary minus, so
//! `-x^2` is `-(x^2)`):
//!
//! ```text
//! expr    := term (('+' | '-') term)*
//! term    := unary (('*' | '/') unary)*
//! unary   := ('-' | '+') unary | power
//! power   := primary (('^' | '**') unary)?
//! primary := number | name | name '(' expr (',' expr)* ')' | '(' expr ')'
//! ```
//!
//! Names are input names (letters, digits, `_`, not starting with a digit) or the constant `pi` (an
//! input called `pi` takes precedence). Functions: sin, cos, tan, asin, acos, atan, sinh, cosh, tanh,
//! exp, ln, log10, sqrt, abs (one argument); atan2(y, x), pow(x, y) (two arguments).

use super::AnalysisError;

/// A parsed model expression; variables are referred to by their index in the name list it was parsed
/// against.
#[derive(Debug, Clone, PartialEq)]
pub struct Expr {
    text: String,
    root: Node,
    used: Vec<bool>,
}

#[derive(Debug, Clone, PartialEq)]
enum Node {
    Number(f64),
    Var(usize),
    Neg(Box<Node>),
    Binary(Op, Box<Node>, Box<Node>),
    Call(Func, Vec<Node>),
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Op {
    Add,
    Sub,
    Mul,
    Div,
    Pow,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Func {
    Sin,
    Cos,
    Tan,
    Asin,
    Acos,
    Atan,
    Sinh,
    Cosh,
    Tanh,
    Exp,
    Ln,
    Log10,
    Sqrt,
    Abs,
    Atan2,
    Pow,
}

impl Func {
    fn from_name(name: &str) -> Option<(Func, usize)> {
        Some(match name {
            "sin" => (Func::Sin, 1),
            "cos" => (Func::Cos, 1),
            "tan" => (Func::Tan, 1),
            "asin" => (Func::Asin, 1),
            "acos" => (Func::Acos, 1),
            "atan" => (Func::Atan, 1),
            "sinh" => (Func::Sinh, 1),
            "cosh" => (Func::Cosh, 1),
            "tanh" => (Func::Tanh, 1),
            "exp" => (Func::Exp, 1),
            "ln" => (Func::Ln, 1),
            "log10" => (Func::Log10, 1),
            "sqrt" => (Func::Sqrt, 1),
            "abs" => (Func::Abs, 1),
            "atan2" => (Func::Atan2, 2),
            "pow" => (Func::Pow, 2),
            _ => return None,
        })
    }
}

struct Parser<'a> {
    text: &'a str,
    bytes: &'a [u8],
    pos: usize,
    names: &'a [&'a str],
    used: Vec<bool>,
}

impl Expr {
    /// Parses `text` with the variables `names` (the budget's input names). Errors name the position
    /// and the problem: an unknown name (listing the known ones), an unknown function, a wrong number
    /// of arguments, unbalanced parentheses, trailing text.
    pub fn parse(text: &str, names: &[&str]) -> Result<Expr, AnalysisError> {
        let mut p = Parser {
            text,
            bytes: text.as_bytes(),
            pos: 0,
            names,
            used: vec![false; names.len()],
        };
        let root = p.expr()?;
        p.skip_ws();
        if p.pos < p.bytes.len() {
            return Err(p.error(format!(
                "unexpected {:?} at character {}",
                p.rest_char(),
                p.pos + 1
            )));
        }
        Ok(Expr {
            text: text.to_string(),
            root,
            used: p.used,
        })
    }

    /// The expression text as given.
    pub fn text(&self) -> &str {
        &self.text
    }

    /// Whether the variable with index `i` (in the name list given to [`Expr::parse`]) appears.
    pub fn uses(&self, i: usize) -> bool {
        self.used.get(i).copied().unwrap_or(false)
    }

    /// Evaluates the expression at the values `x` (indexed like the name list). Errors when the result
    /// is not finite (e.g. division by zero, sqrt of a negative number, ln of zero).
    pub fn eval(&self, x: &[f64]) -> Result<f64, AnalysisError> {
        let v = eval(&self.root, x);
        if v.is_finite() {
            Ok(v)
        } else {
            Err(AnalysisError::Expression {
                expression: self.text.clone(),
                message: format!(
                    "evaluates to {v} at the given values (division by zero or a function outside \
                     its domain?); check the model and the input estimates"
                ),
            })
        }
    }

    /// The partial derivative df/dx_i at `x` by central differences with Richardson extrapolation
    /// (error O(h^4)), step h given by the caller.
    pub fn derivative(&self, x: &[f64], i: usize, h: f64) -> Result<f64, AnalysisError> {
        let mut y = x.to_vec();
        let mut central = |step: f64| -> Result<f64, AnalysisError> {
            y[i] = x[i] + step;
            let fp = self.eval(&y)?;
            y[i] = x[i] - step;
            let fm = self.eval(&y)?;
            y[i] = x[i];
            Ok((fp - fm) / (2.0 * step))
        };
        let d1 = central(h)?;
        let d2 = central(0.5 * h)?;
        Ok((4.0 * d2 - d1) / 3.0)
    }
}

fn eval(n: &Node, x: &[f64]) -> f64 {
    match n {
        Node::Number(v) => *v,
        Node::Var(i) => x.get(*i).copied().unwrap_or(f64::NAN),
        Node::Neg(a) => -eval(a, x),
        Node::Binary(op, a, b) => {
            let (a, b) = (eval(a, x), eval(b, x));
            match op {
                Op::Add => a + b,
                Op::Sub => a - b,
                Op::Mul => a * b,
                Op::Div => a / b,
                Op::Pow => a.powf(b),
            }
        }
        Node::Call(f, args) => {
            let a = args.first().map_or(f64::NAN, |n| eval(n, x));
            let b = args.get(1).map_or(f64::NAN, |n| eval(n, x));
            match f {
                Func::Sin => a.sin(),
                Func::Cos => a.cos(),
                Func::Tan => a.tan(),
                Func::Asin => a.asin(),
                Func::Acos => a.acos(),
                Func::Atan => a.atan(),
                Func::Sinh => a.sinh(),
                Func::Cosh => a.cosh(),
                Func::Tanh => a.tanh(),
                Func::Exp => a.exp(),
                Func::Ln => a.ln(),
                Func::Log10 => a.log10(),
                Func::Sqrt => a.sqrt(),
                Func::Abs => a.abs(),
                Func::Atan2 => a.atan2(b),
                Func::Pow => a.powf(b),
            }
        }
    }
}

impl Parser<'_> {
    fn error(&self, message: String) -> AnalysisError {
        AnalysisError::Expression {
            expression: self.text.to_string(),
            message,
        }
    }

    fn rest_char(&self) -> char {
        self.text[self.pos..].chars().next().unwrap_or(' ')
    }

    fn skip_ws(&mut self) {
        while self.pos < self.bytes.len() && self.bytes[self.pos].is_ascii_whitespace() {
            self.pos += 1;
        }
    }

    fn peek(&mut self) -> Option<u8> {
        self.skip_ws();
        self.bytes.get(self.pos).copied()
    }

    fn expr(&mut self) -> Result<Node, AnalysisError> {
        let mut left = self.term()?;
        while let Some(c @ (b'+' | b'-')) = self.peek() {
            self.pos += 1;
            let right = self.term()?;
            let op = if c == b'+' { Op::Add } else { Op::Sub };
            left = Node::Binary(op, Box::new(left), Box::new(right));
        }
        Ok(left)
    }

    fn term(&mut self) -> Result<Node, AnalysisError> {
        let mut left = self.unary()?;
        loop {
            match self.peek() {
                Some(b'*') if self.bytes.get(self.pos + 1) != Some(&b'*') => {
                    self.pos += 1;
                    let right = self.unary()?;
                    left = Node::Binary(Op::Mul, Box::new(left), Box::new(right));
                }
                Some(b'/') => {
                    self.pos += 1;
                    let right = self.unary()?;
                    left = Node::Binary(Op::Div, Box::new(left), Box::new(right));
                }
                _ => return Ok(left),
            }
        }
    }

    fn unary(&mut self) -> Result<Node, AnalysisError> {
        match self.peek() {
            Some(b'-') => {
                self.pos += 1;
                Ok(Node::Neg(Box::new(self.unary()?)))
            }
            Some(b'+') => {
                self.pos += 1;
                self.unary()
            }
            _ => self.power(),
        }
    }

    fn power(&mut self) -> Result<Node, AnalysisError> {
        let base = self.primary()?;
        match self.peek() {
            Some(b'^') => self.pos += 1,
            Some(b'*') if self.bytes.get(self.pos + 1) == Some(&b'*') => self.pos += 2,
            _ => return Ok(base),
        }
        let exponent = self.unary()?;
        Ok(Node::Binary(Op::Pow, Box::new(base), Box::new(exponent)))
    }

    fn primary(&mut self) -> Result<Node, AnalysisError> {
        let start = match self.peek() {
            None => return Err(self.error("ends where a number, name or '(' was expected".into())),
            Some(_) => self.pos,
        };
        let c = self.bytes[start];
        if c == b'(' {
            self.pos += 1;
            let inner = self.expr()?;
            return match self.peek() {
                Some(b')') => {
                    self.pos += 1;
                    Ok(inner)
                }
                _ => Err(self.error(format!("the '(' at character {} is not closed", start + 1))),
            };
        }
        if c.is_ascii_digit() || c == b'.' {
            return self.number(start);
        }
        if c.is_ascii_alphabetic() || c == b'_' {
            let mut end = start;
            while end < self.bytes.len()
                && (self.bytes[end].is_ascii_alphanumeric() || self.bytes[end] == b'_')
            {
                end += 1;
            }
            let name = &self.text[start..end];
            self.pos = end;
            if self.peek() == Some(b'(') {
                return self.call(name, start);
            }
            if let Some(i) = self.names.iter().position(|n| *n == name) {
                self.used[i] = true;
                return Ok(Node::Var(i));
            }
            if name == "pi" {
                return Ok(Node::Number(std::f64::consts::PI));
            }
            return Err(self.error(format!(
                "unknown name {name:?} at character {}; the inputs are {}",
                start + 1,
                self.names.join(", ")
            )));
        }
        Err(self.error(format!(
            "unexpected {:?} at character {}",
            self.rest_char(),
            start + 1
        )))
    }

    fn number(&mut self, start: usize) -> Result<Node, AnalysisError> {
        let b = self.bytes;
        let mut end = start;
        while end < b.len() && (b[end].is_ascii_digit() || b[end] == b'.') {
            end += 1;
        }
        if end < b.len() && (b[end] == b'e' || b[end] == b'E') {
            let mut e = end + 1;
            if e < b.len() && (b[e] == b'+' || b[e] == b'-') {
                e += 1;
            }
            if e < b.len() && b[e].is_ascii_digit() {
                while e < b.len() && b[e].is_ascii_digit() {
                    e += 1;
                }
                end = e;
            }
        }
        let s = &self.text[start..end];
        self.pos = end;
        s.parse::<f64>()
            .map(Node::Number)
            .map_err(|_| self.error(format!("{s:?} at character {} is not a number", start + 1)))
    }

    fn call(&mut self, name: &str, start: usize) -> Result<Node, AnalysisError> {
        let Some((func, arity)) = Func::from_name(name) else {
            return Err(self.error(format!(
                "unknown function {name:?} at character {}; known: sin cos tan asin acos atan sinh \
                 cosh tanh exp ln log10 sqrt abs atan2 pow",
                start + 1
            )));
        };
        self.pos += 1; // '('
        let mut args = vec![self.expr()?];
        while self.peek() == Some(b',') {
            self.pos += 1;
            args.push(self.expr()?);
        }
        if self.peek() != Some(b')') {
            return Err(self.error(format!(
                "the call of {name} at character {} is not closed with ')'",
                start + 1
            )));
        }
        self.pos += 1;
        if args.len() != arity {
            return Err(self.error(format!(
                "{name} takes {arity} argument(s), got {} (at character {})",
                args.len(),
                start + 1
            )));
        }
        Ok(Node::Call(func, args))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ev(s: &str, names: &[&str], x: &[f64]) -> f64 {
        Expr::parse(s, names).unwrap().eval(x).unwrap()
    }

    #[test]
    fn precedence_and_associativity() {
        assert_eq!(ev("1 + 2 * 3", &[], &[]), 7.0);
        assert_eq!(ev("(1 + 2) * 3", &[], &[]), 9.0);
        assert_eq!(ev("2 ^ 3 ^ 2", &[], &[]), 512.0);
        assert_eq!(ev("2 ** 3", &[], &[]), 8.0);
        assert_eq!(ev("-2 ^ 2", &[], &[]), -4.0);
        assert_eq!(ev("2 ^ -1", &[], &[]), 0.5);
        assert_eq!(ev("8 / 4 / 2", &[], &[]), 1.0);
        assert_eq!(ev("10 - 4 - 3", &[], &[]), 3.0);
        assert_eq!(ev("1.5e3 + .5", &[], &[]), 1500.5);
    }

    #[test]
    fn variables_functions_and_constants() {
        let names = ["V", "I", "phi"];
        let x = [4.999, 19.661e-3, 1.04446];
        let r = ev("V * cos(phi) / I", &names, &x);
        assert!((r - 4.999 * 1.04446f64.cos() / 19.661e-3).abs() < 1e-12);
        assert!((ev("atan2(1, 1) * 4", &[], &[]) - std::f64::consts::PI).abs() < 1e-15);
        assert!((ev("pi", &[], &[]) - std::f64::consts::PI).abs() < 1e-15);
        assert_eq!(ev("pow(sqrt(16), abs(-2))", &[], &[]), 16.0);
        let e = Expr::parse("V / I", &names).unwrap();
        assert!(e.uses(0) && e.uses(1) && !e.uses(2));
    }

    #[test]
    fn derivative_is_accurate() {
        let names = ["x", "y"];
        let e = Expr::parse("x^3 * sin(y)", &names).unwrap();
        let x = [1.3, 0.7];
        let d = e.derivative(&x, 0, 1e-3).unwrap();
        assert!((d - 3.0 * 1.69 * 0.7f64.sin()).abs() < 1e-10, "{d}");
        let d = e.derivative(&x, 1, 1e-3).unwrap();
        assert!((d - 1.3f64.powi(3) * 0.7f64.cos()).abs() < 1e-10, "{d}");
    }

    #[test]
    fn errors_name_the_problem() {
        let msg = |s: &str| Expr::parse(s, &["a", "b"]).unwrap_err().to_string();
        assert!(msg("a + c").contains("unknown name \"c\" at character 5; the inputs are a, b"));
        assert!(msg("foo(a)").contains("unknown function \"foo\""));
        assert!(msg("(a + b").contains("not closed"));
        assert!(msg("a + ").contains("ends where"));
        assert!(msg("a b").contains("unexpected 'b' at character 3"));
        assert!(msg("atan2(a)").contains("takes 2 argument(s), got 1"));
        let e = Expr::parse("a / b", &["a", "b"]).unwrap();
        assert!(e
            .eval(&[1.0, 0.0])
            .unwrap_err()
            .to_string()
            .contains("evaluates to inf"));
    }
}
