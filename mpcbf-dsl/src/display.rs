//! Numbers formatted for people, the one way every summary, table and
//! generated doc comment prints a float (`mpcbf_codegen::display` re-exports
//! it); JSON keeps every bit.

/// Formats a float compactly: up to 6 significant digits, no trailing zeros.
pub fn num(x: f64) -> String {
    if x == 0.0 {
        return "0".into();
    }
    let a = x.abs();
    if !(1e-4..1e6).contains(&a) {
        return format!("{x:.3e}");
    }
    let digits = (6 - 1 - libm::log10(a).floor() as i32).max(0) as usize;
    let s = format!("{x:.digits$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// Formats a vector as `(a, b, c)`, each entry as [`num`] does.
pub fn vec(v: &[f64]) -> String {
    format!(
        "({})",
        v.iter().map(|x| num(*x)).collect::<Vec<_>>().join(", ")
    )
}
